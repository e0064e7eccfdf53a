//! Hand-built classic pcap and pcapng files: byte orders, resolutions, link types, block
//! kinds, what is skipped and counted, and the typed errors for corrupt content.

use crate::common::{
    Order, Pcap, Pcapng, addr, ethernet, ipv4_packet, ipv4_udp, ipv6_udp, null, sll, sll2, udp,
};
use capture::{
    ByteOrder, CaptureError, CaptureFormat, CaptureReader, Datagram, read_capture,
    read_capture_file,
};

const ROBOT: &str = "192.168.1.10:50000";
const SERVER: &str = "192.168.1.2:49152";

fn rob(ipoc: u32) -> Vec<u8> {
    format!("<Rob Type=\"KUKA\"><IPOC>{ipoc}</IPOC></Rob>").into_bytes()
}

fn packet(ipoc: u32) -> Vec<u8> {
    ipv4_udp(addr(ROBOT), addr(SERVER), ipoc as u16, &rob(ipoc))
}

fn expect(ts: u64, ipoc: u32) -> Datagram {
    Datagram {
        timestamp_ns: ts,
        src: addr(ROBOT),
        dst: addr(SERVER),
        payload: rob(ipoc),
    }
}

#[test]
fn classic_pcap_microsecond_and_nanosecond_both_byte_orders() {
    for order in [Order::Le, Order::Be] {
        for nanosecond in [false, true] {
            let mut p = Pcap::new(order, nanosecond, 101);
            p.record(1_700_000_000, 123_456, &packet(1))
                .record(1_700_000_001, 999_999, &packet(2));
            let cap = read_capture(&p.bytes).unwrap();
            let byte_order = match order {
                Order::Le => ByteOrder::Little,
                Order::Be => ByteOrder::Big,
            };
            assert_eq!(
                cap.format,
                CaptureFormat::Pcap {
                    byte_order,
                    nanosecond
                }
            );
            let scale = if nanosecond { 1 } else { 1000 };
            assert_eq!(
                cap.datagrams,
                [
                    expect(1_700_000_000_000_000_000 + 123_456 * scale, 1),
                    expect(1_700_000_001_000_000_000 + 999_999 * scale, 2),
                ],
                "{order:?} nanosecond={nanosecond}"
            );
            assert_eq!(cap.truncated, None);
            assert_eq!(cap.sections[0].interfaces[0].linktype, 101);
            assert_eq!(
                cap.sections[0].interfaces[0].ts_units_per_sec,
                if nanosecond { 1_000_000_000 } else { 1_000_000 }
            );
        }
    }
}

#[test]
fn pcap_linktype_field_ignores_fcs_bits() {
    // bit 28 set: "FCS length present"; link type is the low 16 bits
    let mut p = Pcap::new(Order::Le, false, 0x1000_0000 | 1);
    p.record(1, 0, &ethernet(0x0800, None, &packet(7)));
    assert_eq!(
        read_capture(&p.bytes).unwrap().datagrams,
        [expect(1_000_000_000, 7)]
    );
}

/// Each link type (with its framing built here) carrying the same datagram, plus the
/// non-UDP traffic that must be skipped and counted.
fn frames_for(linktype: u16) -> Vec<(Vec<u8>, bool)> {
    let ip = packet(5);
    let v6 = ipv6_udp(b"v6");
    match linktype {
        0 => vec![
            (null(Order::Le, 2, &ip), true),
            (null(Order::Be, 2, &ip), true),
            (null(Order::Le, 30, &v6), false),
        ],
        1 => vec![
            (ethernet(0x0800, None, &ip), true),
            (ethernet(0x0800, Some(42), &ip), true),
            (ethernet(0x86dd, None, &v6), false),
            (ethernet(0x0806, None, &[0; 28]), false),
        ],
        101 => vec![(ip.clone(), true), (v6, false)],
        228 => vec![(ip.clone(), true)],
        113 => vec![
            (sll(1, 0x0800, &ip), true),   // ARPHRD_ETHER
            (sll(772, 0x0800, &ip), true), // ARPHRD_LOOPBACK (tcpdump -i any on lo)
            (sll(1, 0x86dd, &v6), false),
            (sll(824, 0x0800, &[0; 16]), false), // netlink
        ],
        276 => vec![
            (sll2(1, 0x0800, &ip), true),
            (sll2(772, 0x0800, &ip), true),
            (sll2(0xfffe, 0x0800, &ip), true), // ARPHRD_NONE (tun)
            (sll2(1, 0x86dd, &v6), false),
        ],
        _ => unreachable!(),
    }
}

#[test]
fn link_types_ethernet_vlan_sll_sll2_raw_ipv4_null() {
    for linktype in [0u16, 1, 101, 113, 228, 276] {
        let frames = frames_for(linktype);
        let want: Vec<Datagram> = frames
            .iter()
            .filter(|(_, udp)| *udp)
            .enumerate()
            .map(|(i, _)| expect(1_000 * (i as u64 + 1), 5))
            .collect();
        // pcapng, microsecond default resolution: ts 1 unit = 1000 ns
        let mut ng = Pcapng::new();
        ng.shb(Order::Le, &[]).idb(linktype, 0, &[]);
        let mut t = 0;
        for (f, is_udp) in &frames {
            if *is_udp {
                t += 1;
            }
            ng.epb(0, t, f);
        }
        let cap = read_capture(&ng.bytes).unwrap();
        let got: Vec<Datagram> = cap.datagrams.clone();
        // timestamps: the k-th UDP frame has ts k µs
        assert_eq!(got, want, "linktype {linktype}");
        assert_eq!(cap.stats.packet_records, frames.len() as u64);
        let skipped = cap.stats.ipv6 + cap.stats.not_ip;
        assert_eq!(
            skipped,
            (frames.len() - want.len()) as u64,
            "linktype {linktype}"
        );
        assert_eq!(cap.stats.malformed, 0, "linktype {linktype}");

        // the same frames in a classic pcap
        let mut p = Pcap::new(Order::Be, false, u32::from(linktype));
        for (f, _) in &frames {
            p.record(0, 0, f);
        }
        let cap = read_capture(&p.bytes).unwrap();
        assert_eq!(cap.datagrams.len(), want.len(), "pcap linktype {linktype}");
        assert!(cap.datagrams.iter().all(|d| d.payload == rob(5)));
    }
}

#[test]
fn ethernet_counts_ipv6_arp_tcp_fragments_and_unsupported_link_types() {
    let s = addr(ROBOT);
    let d = addr(SERVER);
    let tcp = ipv4_packet(s, d, 1, 6, 0x4000, &[0u8; 20]);
    let first_fragment = ipv4_packet(s, d, 2, 17, 0x2000, &udp(s, d, &[1; 16])[..16]);
    let later_fragment = ipv4_packet(s, d, 2, 17, 2, &[0u8; 8]);
    let mut ng = Pcapng::new();
    ng.shb(Order::Le, &[])
        .idb(1, 0, &[])
        .idb(147, 0, &[]) // LINKTYPE_USER0: not decoded
        .epb(0, 1, &ethernet(0x0800, None, &packet(1)))
        .epb(0, 2, &ethernet(0x86dd, None, &ipv6_udp(b"x")))
        .epb(0, 3, &ethernet(0x0806, None, &[0; 28]))
        .epb(0, 4, &ethernet(0x0800, None, &tcp))
        .epb(0, 5, &ethernet(0x0800, None, &first_fragment))
        .epb(0, 6, &ethernet(0x0800, None, &later_fragment))
        .epb(0, 7, &ethernet(0x0800, None, &packet(1)[..30])) // cut by a snaplen
        .epb(1, 8, &packet(1))
        .epb(0, 9, &ethernet(0x0800, None, &packet(2)));
    let cap = read_capture(&ng.bytes).unwrap();
    assert_eq!(cap.datagrams, [expect(1000, 1), expect(9000, 2)]);
    let st = cap.stats;
    assert_eq!(st.packet_records, 9);
    assert_eq!(st.udp_datagrams, 2);
    assert_eq!(st.ipv6, 1);
    assert_eq!(st.not_ip, 1);
    assert_eq!(st.ipv4_not_udp, 1);
    assert_eq!(st.ipv4_fragments, 2);
    assert_eq!(st.malformed, 1);
    assert_eq!(st.unsupported_linktype, 1);
}

#[test]
fn pcapng_big_endian_and_mixed_sections_with_comments() {
    let mut ng = Pcapng::new();
    ng.shb(
        Order::Be,
        &[
            (1, b"big-endian section"),
            (4, b"hand-built\0"),
            (2, b"hw"),
            (3, b"os"),
        ],
    )
    .idb(
        101,
        65535,
        &[(2, b"eth0"), (3, b"uplink"), (9, &[9]), (1, b"ifc")],
    )
    .epb(0, 1_700_000_000_000_000_001, &packet(1))
    .shb(Order::Le, &[(1, b"little-endian section")])
    .idb(1, 0, &[])
    .epb(0, 2, &ethernet(0x0800, None, &packet(2)))
    .shb(Order::Be, &[])
    .idb(113, 0, &[(9, &[3])]) // milliseconds
    .epb(0, 5, &sll(1, 0x0800, &packet(3)));
    let cap = read_capture(&ng.bytes).unwrap();
    assert_eq!(
        cap.datagrams,
        [
            expect(1_700_000_000_000_000_001, 1),
            expect(2_000, 2),
            expect(5_000_000, 3)
        ]
    );
    assert_eq!(cap.sections.len(), 3);
    let s0 = &cap.sections[0];
    assert_eq!(s0.byte_order, ByteOrder::Big);
    assert_eq!(s0.comments, ["big-endian section"]);
    assert_eq!(s0.user_application.as_deref(), Some("hand-built"));
    assert_eq!(s0.hardware.as_deref(), Some("hw"));
    assert_eq!(s0.os.as_deref(), Some("os"));
    let i0 = &s0.interfaces[0];
    assert_eq!((i0.linktype, i0.snaplen), (101, 65535));
    assert_eq!(i0.name.as_deref(), Some("eth0"));
    assert_eq!(i0.description.as_deref(), Some("uplink"));
    assert_eq!(i0.comments, ["ifc"]);
    assert_eq!(cap.sections[1].byte_order, ByteOrder::Little);
    assert_eq!(cap.sections[1].offset, ng.block_starts[3] as u64);
    assert_eq!(cap.sections[2].interfaces[0].ts_units_per_sec, 1000);
}

#[test]
fn interface_ids_are_per_section() {
    let mut ng = Pcapng::new();
    ng.shb(Order::Le, &[])
        .idb(1, 0, &[])
        .idb(101, 0, &[])
        .epb(1, 1, &packet(1))
        .shb(Order::Le, &[])
        .idb(101, 0, &[])
        .epb(1, 2, &packet(2));
    let err = read_capture(&ng.bytes).unwrap_err();
    match err {
        CaptureError::UnknownInterface {
            offset,
            interface_id: 1,
            defined: 1,
            ..
        } => assert_eq!(offset, ng.block_starts[6] as u64),
        e => panic!("unexpected {e:?}"),
    }
    // the streaming reader hands out what came before the error
    let mut r = CaptureReader::new(&ng.bytes).unwrap();
    assert_eq!(r.next().unwrap().unwrap().payload, rob(1));
    assert!(r.next().unwrap().is_err());
    assert!(r.next().is_none());
}

#[test]
fn timestamp_resolutions_offsets_and_simple_and_obsolete_packet_blocks() {
    let mut ng = Pcapng::new();
    ng.shb(Order::Be, &[])
        // 2^-10 s units, tsoffset 1000 s
        .idb(101, 0, &[(9, &[0x8a]), (14, &Order::Be.i64(1000))])
        .epb(0, 1536, &packet(1))
        // 10^-7 s units
        .idb(101, 0, &[(9, &[7])])
        .epb(1, 12_345_678_901, &packet(2))
        .pb(1, 10, &packet(3))
        .spb(&packet(4))
        .block(0x0000_0bad, &[1, 2, 3, 4]) // unknown: skipped
        .block(5, &[0; 16]) // interface statistics: skipped
        .block(0x4000_0bad, &[]); // custom-ish, empty body
    let cap = read_capture(&ng.bytes).unwrap();
    let ts: Vec<u64> = cap.datagrams.iter().map(|d| d.timestamp_ns).collect();
    assert_eq!(ts, [1_001_500_000_000, 1_234_567_890_100, 1_000, 0]);
    let payloads: Vec<Vec<u8>> = cap.datagrams.iter().map(|d| d.payload.clone()).collect();
    assert_eq!(payloads, [rob(1), rob(2), rob(3), rob(4)]);
    assert_eq!(cap.stats.other_blocks, 3);
    assert_eq!(cap.sections[0].interfaces[0].ts_units_per_sec, 1024);
    assert_eq!(cap.sections[0].interfaces[0].ts_offset_s, 1000);
}

#[test]
fn simple_packet_block_respects_snaplen() {
    let mut ng = Pcapng::new();
    ng.shb(Order::Le, &[]).idb(101, 30, &[]).spb(&packet(1));
    let cap = read_capture(&ng.bytes).unwrap();
    assert!(cap.datagrams.is_empty());
    assert_eq!(cap.stats.malformed, 1);
}

/// Overwrites the 4 bytes at `at` with `v` in `order`.
fn patch(bytes: &mut [u8], at: usize, order: Order, v: u32) {
    bytes[at..at + 4].copy_from_slice(&order.u32(v));
}

fn small_ng(order: Order) -> Pcapng {
    let mut ng = Pcapng::new();
    ng.shb(order, &[(1, b"c")])
        .idb(101, 0, &[(9, &[9])])
        .epb(0, 1, &packet(1))
        .epb(0, 2, &packet(2));
    ng
}

#[test]
fn corrupt_block_lengths_are_typed_errors_naming_offset_and_field() {
    for order in [Order::Le, Order::Be] {
        let ng = small_ng(order);
        let epb = ng.block_starts[2];
        let epb_len = ng.block_starts[3] - epb;

        // smaller than the EPB minimum
        let mut b = ng.bytes.clone();
        patch(&mut b, epb + 4, order, 28);
        let e = read_capture(&b).unwrap_err();
        assert!(
            matches!(e, CaptureError::BlockLength { offset, length: 28, .. } if offset == epb as u64),
            "{e:?}"
        );
        assert!(e.to_string().contains("at least 32"), "{e}");
        assert!(e.to_string().contains(&format!("byte offset {epb}")), "{e}");

        // not a multiple of 4
        let mut b = ng.bytes.clone();
        patch(&mut b, epb + 4, order, epb_len as u32 + 2);
        let e = read_capture(&b).unwrap_err();
        assert!(e.to_string().contains("multiple of 4"), "{e}");

        // beyond the 16 MiB cap: an error, not an allocation or a truncation
        let mut b = ng.bytes.clone();
        patch(&mut b, epb + 4, order, 0xffff_fff0);
        let e = read_capture(&b).unwrap_err();
        assert!(e.to_string().contains("at most 16777216"), "{e}");

        // trailing length differs
        let mut b = ng.bytes.clone();
        patch(&mut b, epb + epb_len - 4, order, epb_len as u32 + 4);
        let e = read_capture(&b).unwrap_err();
        assert!(matches!(e, CaptureError::LengthMismatch { .. }), "{e:?}");

        // captured length larger than the block
        let mut b = ng.bytes.clone();
        patch(&mut b, epb + 20, order, epb_len as u32);
        let e = read_capture(&b).unwrap_err();
        assert!(matches!(e, CaptureError::CapturedLength { .. }), "{e:?}");
        assert!(e.to_string().contains("captured length"), "{e}");

        // an option running past the end of the IDB
        let mut b = ng.bytes.clone();
        let idb = ng.block_starts[1];
        b[idb + 16 + 2..idb + 16 + 4].copy_from_slice(&order.u16(200));
        let e = read_capture(&b).unwrap_err();
        assert!(
            matches!(e, CaptureError::BadOption { code: 9, .. }),
            "{e:?}"
        );

        // a length larger than the rest of the file: read as a cut, not an error
        let mut b = ng.bytes.clone();
        patch(&mut b, epb + 4, order, epb_len as u32 + 400);
        let cap = read_capture(&b).unwrap();
        assert!(cap.datagrams.is_empty());
        let t = cap.truncated.unwrap();
        assert_eq!(t.offset, epb as u64);
        assert_eq!(t.declared_len, Some(epb_len as u64 + 400));
    }
}

#[test]
fn bad_headers_are_typed_errors() {
    assert!(matches!(
        read_capture(&[0x0a, 0x0d]),
        Err(CaptureError::TooShort { len: 2 })
    ));
    let e = read_capture(b"GIF89a......").unwrap_err();
    assert!(matches!(e, CaptureError::UnknownFormat { .. }));
    assert!(e.to_string().contains("a1b2c3d4"), "{e}");

    let mut b = small_ng(Order::Le).bytes;
    b[8..12].copy_from_slice(&[1, 2, 3, 4]);
    assert!(matches!(
        read_capture(&b),
        Err(CaptureError::ByteOrderMagic { offset: 0, .. })
    ));

    let mut b = small_ng(Order::Le).bytes;
    b[12..14].copy_from_slice(&2u16.to_le_bytes());
    let e = read_capture(&b).unwrap_err();
    assert!(
        matches!(e, CaptureError::UnsupportedVersion { major: 2, .. }),
        "{e:?}"
    );

    let mut ng = Pcapng::new();
    ng.shb(Order::Le, &[]).idb(101, 0, &[(9, &[20])]);
    assert!(matches!(
        read_capture(&ng.bytes),
        Err(CaptureError::TimestampResolution { value: 20, .. })
    ));

    let mut ng = Pcapng::new();
    ng.shb(Order::Le, &[])
        .idb(101, 0, &[(14, &Order::Le.i64(-10))])
        .epb(0, 1, &packet(1));
    assert!(matches!(
        read_capture(&ng.bytes),
        Err(CaptureError::TimestampRange { .. })
    ));

    let mut p = Pcap::new(Order::Le, false, 101);
    p.record(0, 0, &packet(1));
    let mut b = p.bytes.clone();
    b[24 + 8..24 + 12].copy_from_slice(&(300_000u32).to_le_bytes());
    let e = read_capture(&b).unwrap_err();
    assert!(
        matches!(
            e,
            CaptureError::CapturedLength {
                offset: 24,
                captured: 300_000,
                ..
            }
        ),
        "{e:?}"
    );
    let mut b = p.bytes.clone();
    b[4..6].copy_from_slice(&3u16.to_le_bytes());
    assert!(matches!(
        read_capture(&b),
        Err(CaptureError::UnsupportedVersion { major: 3, .. })
    ));
}

#[test]
fn read_capture_file_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.pcapng");
    let e = read_capture_file(&missing).unwrap_err();
    assert!(e.to_string().contains("missing.pcapng"), "{e}");
    let bad = dir.path().join("bad.pcap");
    std::fs::write(&bad, b"not a capture").unwrap();
    let e = read_capture_file(&bad).unwrap_err();
    assert!(e.to_string().contains("bad.pcap"), "{e}");
    assert!(e.to_string().contains("not a pcap or pcapng"), "{e}");
    let good = dir.path().join("good.pcapng");
    std::fs::write(&good, small_ng(Order::Be).bytes).unwrap();
    assert_eq!(read_capture_file(&good).unwrap().datagrams.len(), 2);
}
