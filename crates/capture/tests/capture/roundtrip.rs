//! pcapng written by `PcapngWriter`, read back by `read_capture`; and the synthesised
//! IPv4/UDP headers compared byte for byte with ones built independently in the test.

use std::net::{Ipv4Addr, SocketAddrV4};

use crate::common::{bytes, ipv4_packet, udp};
use capture::{
    ByteOrder, CaptureFormat, Datagram, DatagramRef, LINKTYPE_RAW, MAX_UDP_PAYLOAD, PcapngHeader,
    PcapngWriter, WriteError, read_capture,
};

fn datagrams(n: usize) -> Vec<Datagram> {
    (0..n)
        .map(|i| {
            let r = bytes(i as u64 + 1, 16);
            let len = match i {
                0 => 0,
                1 => 1,
                2 => MAX_UDP_PAYLOAD,
                _ => usize::from(u16::from_le_bytes([r[0], r[1]]) % 1500),
            };
            Datagram {
                // nanosecond digits that a µs format would lose; one near the u64 limit
                timestamp_ns: if i == 3 {
                    u64::MAX - 1
                } else {
                    1_700_000_000_123_456_789 + (i as u64) * 4_000_123
                },
                src: SocketAddrV4::new(
                    Ipv4Addr::new(r[2], r[3], r[4], r[5]),
                    u16::from_le_bytes([r[6], r[7]]),
                ),
                dst: SocketAddrV4::new(
                    Ipv4Addr::new(r[8], r[9], r[10], r[11]),
                    u16::from_le_bytes([r[12], r[13]]),
                ),
                payload: bytes(i as u64 + 1000, len),
            }
        })
        .collect()
}

fn header() -> PcapngHeader {
    PcapngHeader {
        section_comments: vec![
            "plan sha256=0123abcd".to_string(),
            "config sha256=4567ef\nsecond line, ünïcode".to_string(),
        ],
        user_application: "fsw-rsi test".to_string(),
        interface_name: "rsi0".to_string(),
        interface_description: "RSI server 10.0.0.2:49152".to_string(),
    }
}

fn write(ds: &[Datagram]) -> Vec<u8> {
    let mut w = PcapngWriter::new(Vec::new(), &header()).unwrap();
    for d in ds {
        w.write_datagram(d.as_ref()).unwrap();
    }
    assert_eq!(w.datagrams_written(), ds.len() as u64);
    assert_eq!(w.bytes_written(), w.get_ref().len() as u64);
    w.into_inner()
}

#[test]
fn round_trip_preserves_every_field() {
    let ds = datagrams(300);
    let file = write(&ds);
    let cap = read_capture(&file).unwrap();
    assert_eq!(cap.format, CaptureFormat::Pcapng);
    assert_eq!(cap.truncated, None);
    assert_eq!(cap.datagrams.len(), ds.len());
    for (got, want) in cap.datagrams.iter().zip(&ds) {
        assert_eq!(got, want);
    }
    assert_eq!(cap.stats.packet_records, 300);
    assert_eq!(cap.stats.udp_datagrams, 300);
    assert_eq!(cap.stats.malformed, 0);

    assert_eq!(cap.sections.len(), 1);
    let s = &cap.sections[0];
    assert_eq!(s.byte_order, ByteOrder::Little);
    assert_eq!(s.comments, header().section_comments);
    assert_eq!(s.user_application.as_deref(), Some("fsw-rsi test"));
    assert_eq!(s.interfaces.len(), 1);
    let i = &s.interfaces[0];
    assert_eq!(i.linktype, LINKTYPE_RAW);
    assert_eq!(i.snaplen, 65535);
    assert_eq!(i.ts_units_per_sec, 1_000_000_000);
    assert_eq!(i.name.as_deref(), Some("rsi0"));
    assert_eq!(i.description.as_deref(), Some("RSI server 10.0.0.2:49152"));
}

/// Walks the EPBs of a little-endian pcapng by hand and returns their packet data.
fn raw_packets(file: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    let mut at = 0;
    while at < file.len() {
        let ty = u32::from_le_bytes(file[at..at + 4].try_into().unwrap());
        let len = u32::from_le_bytes(file[at + 4..at + 8].try_into().unwrap()) as usize;
        assert_eq!(len % 4, 0);
        assert_eq!(&file[at + len - 4..at + len], &(len as u32).to_le_bytes());
        if ty == 6 {
            let caplen = u32::from_le_bytes(file[at + 20..at + 24].try_into().unwrap()) as usize;
            let origlen = u32::from_le_bytes(file[at + 24..at + 28].try_into().unwrap()) as usize;
            assert_eq!(caplen, origlen);
            assert_eq!(len, 32 + caplen.div_ceil(4) * 4, "EPB without options");
            out.push(&file[at + 28..at + 28 + caplen]);
        }
        at += len;
    }
    out
}

#[test]
fn synthesised_headers_match_an_independent_build() {
    let ds = datagrams(50);
    let file = write(&ds);
    let packets = raw_packets(&file);
    assert_eq!(packets.len(), ds.len());
    for (id, (p, d)) in packets.iter().zip(&ds).enumerate() {
        // DF set (0x4000), TTL 64, identification = sequence number, checksums computed by
        // the test's own RFC 1071 code.
        let want = ipv4_packet(
            d.src,
            d.dst,
            id as u16,
            17,
            0x4000,
            &udp(d.src, d.dst, &d.payload),
        );
        assert_eq!(*p, &want[..], "datagram {id}");
        // and the checksums verify to 0 the way a receiver checks them
        assert_eq!(
            crate::common::fold(crate::common::ones_sum(&p[..20], 0)),
            0xffff
        );
    }
}

#[test]
fn identification_continues_across_writers_and_wraps() {
    let d = datagrams(1).remove(0);
    let enc = capture::PcapngEncoder::with_ip_identification(65535);
    let mut w = PcapngWriter::with_encoder(Vec::new(), &header(), enc).unwrap();
    w.write_datagram(d.as_ref()).unwrap();
    w.write_datagram(d.as_ref()).unwrap();
    assert_eq!(w.encoder().next_ip_identification(), 1);
    let file = w.into_inner();
    let ids: Vec<u16> = raw_packets(&file)
        .iter()
        .map(|p| u16::from_be_bytes([p[4], p[5]]))
        .collect();
    assert_eq!(ids, [65535, 0]);
}

#[test]
fn oversized_payload_is_an_error_and_writes_nothing() {
    let mut w = PcapngWriter::new(Vec::new(), &PcapngHeader::default()).unwrap();
    let before = w.get_ref().len();
    let big = vec![0u8; MAX_UDP_PAYLOAD + 1];
    let d = DatagramRef {
        timestamp_ns: 1,
        src: crate::common::addr("10.0.0.1:1"),
        dst: crate::common::addr("10.0.0.2:2"),
        payload: &big,
    };
    let err = w.write_datagram(d).unwrap_err();
    assert!(matches!(
        err,
        WriteError::PayloadTooLarge {
            len: 65508,
            max: 65507
        }
    ));
    assert!(err.to_string().contains("65508"));
    assert_eq!(w.get_ref().len(), before);
    assert_eq!(w.datagrams_written(), 0);
    assert_eq!(w.encoder().next_ip_identification(), 0);
    // the file is still a valid, empty capture
    let cap = read_capture(w.get_ref()).unwrap();
    assert!(cap.datagrams.is_empty());
    assert_eq!(cap.truncated, None);
}

#[test]
fn empty_header_strings_are_left_out() {
    let h = PcapngHeader {
        section_comments: vec![String::new()],
        user_application: String::new(),
        interface_name: String::new(),
        interface_description: String::new(),
    };
    let w = PcapngWriter::new(Vec::new(), &h).unwrap();
    let cap = read_capture(w.get_ref()).unwrap();
    let s = &cap.sections[0];
    assert!(s.comments.is_empty());
    assert_eq!(s.user_application, None);
    assert_eq!(s.interfaces[0].name, None);
    assert_eq!(s.interfaces[0].ts_units_per_sec, 1_000_000_000);
    // SHB 28 + endofopt 4; IDB 20 + tsresol 8 + endofopt 4
    assert_eq!(w.get_ref().len(), 32 + 32);
}
