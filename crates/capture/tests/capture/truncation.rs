//! Captures cut at every byte offset: no panic, no error, the datagrams are a prefix of the
//! full file's (so their count grows with the cut), and the cut is reported where it is.

use crate::common::{Order, Pcap, Pcapng, addr, bytes, ethernet, ipv4_udp, ipv6_udp, sll2};
use capture::{Datagram, PcapngHeader, PcapngWriter, TruncationInfo, read_capture};

fn frame(i: u64) -> Vec<u8> {
    ipv4_udp(
        addr("10.1.1.1:50000"),
        addr("10.1.1.2:49152"),
        i as u16,
        &bytes(i, 17 + i as usize),
    )
}

/// Checks every cut of `file`, whose complete blocks/records start at `starts` (in order,
/// the first being the start of the first packet-or-header unit after which a cut can land
/// on a boundary) and end at `file.len()`.
fn check_every_cut(file: &[u8], boundaries: &[usize]) {
    let full = read_capture(file).unwrap();
    assert_eq!(full.truncated, None);
    let mut last_count = 0;
    for cut in 0..=file.len() {
        let prefix = &file[..cut];
        let cap = match read_capture(prefix) {
            Ok(c) => c,
            Err(e) => {
                assert!(cut < 4, "cut {cut}: {e}");
                continue;
            }
        };
        let n = cap.datagrams.len();
        assert!(n >= last_count, "cut {cut}: {n} < {last_count}");
        last_count = n;
        assert_eq!(
            cap.datagrams[..],
            full.datagrams[..n],
            "cut {cut}: not a prefix"
        );
        let on_boundary = boundaries.contains(&cut);
        match cap.truncated {
            None => assert!(on_boundary, "cut {cut} not reported"),
            Some(TruncationInfo {
                offset,
                file_len,
                datagrams,
                packet_records,
                ..
            }) => {
                assert!(
                    !on_boundary,
                    "cut {cut} on a boundary reported as truncated"
                );
                assert_eq!(file_len, cut as u64);
                assert_eq!(datagrams, n as u64);
                assert_eq!(packet_records, cap.stats.packet_records);
                // the cut unit starts at the last boundary before the cut
                let start = boundaries.iter().rev().find(|&&b| b < cut).copied();
                assert_eq!(Some(offset as usize), start.or(Some(0)), "cut {cut}");
            }
        }
    }
    assert_eq!(last_count, full.datagrams.len());
}

#[test]
fn pcapng_with_sections_and_skipped_blocks_cut_everywhere() {
    let mut ng = Pcapng::new();
    ng.shb(Order::Le, &[(1, b"first")])
        .idb(101, 0, &[(9, &[9])])
        .epb(0, 1, &frame(1))
        .block(0x0000_0bad, &[7; 12])
        .epb(0, 2, &ipv6_udp(b"skipped"))
        .epb(0, 3, &frame(2))
        .shb(Order::Be, &[])
        .idb(276, 0, &[])
        .epb(0, 4, &sll2(772, 0x0800, &frame(3)))
        .spb(&sll2(1, 0x0800, &frame(4)))
        .epb(0, 5, &frame(5)[..3]);
    let mut boundaries = ng.block_starts.clone();
    boundaries.push(ng.bytes.len());
    // Every block start is a boundary (a cut exactly there loses nothing that has begun),
    // except offset 0, where the first SHB itself is missing.
    boundaries.retain(|&b| b != 0);
    check_every_cut(&ng.bytes, &boundaries);
    assert_eq!(read_capture(&ng.bytes).unwrap().datagrams.len(), 4);
}

#[test]
fn classic_pcap_cut_everywhere_both_orders() {
    for order in [Order::Le, Order::Be] {
        let mut p = Pcap::new(order, true, 1);
        let mut boundaries = vec![24];
        for i in 0..4 {
            p.record(i, i * 7, &ethernet(0x0800, Some(3), &frame(u64::from(i))));
            boundaries.push(p.bytes.len());
        }
        check_every_cut(&p.bytes, &boundaries);
    }
}

fn datagram(i: u64) -> Datagram {
    Datagram {
        timestamp_ns: 1_000_000_000 * i + 17,
        src: addr("10.1.1.1:50000"),
        dst: addr("10.1.1.2:49152"),
        payload: bytes(i, 40 + i as usize),
    }
}

#[test]
fn our_own_pcapng_cut_everywhere() {
    let mut w = PcapngWriter::new(Vec::new(), &PcapngHeader::default()).unwrap();
    let mut boundaries = vec![w.bytes_written() as usize];
    for i in 0..5 {
        w.write_datagram(datagram(i).as_ref()).unwrap();
        boundaries.push(w.bytes_written() as usize);
    }
    let file = w.into_inner();
    // The SHB/IDB pair: a cut between them is a boundary too.
    let shb_len = u32::from_le_bytes(file[4..8].try_into().unwrap()) as usize;
    boundaries.insert(0, shb_len);
    check_every_cut(&file, &boundaries);
}
