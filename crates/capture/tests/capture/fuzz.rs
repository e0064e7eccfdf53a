//! Property tests: the reader never panics on arbitrary input, and never returns more than
//! the input could hold.

use crate::common::{Order, Pcap, Pcapng, addr, ethernet, ipv4_udp, sll};
use capture::{CaptureReader, read_capture};
use proptest::prelude::*;

/// Reads `bytes` both ways; checks the result is self-consistent.
fn read_all(bytes: &[u8]) {
    if let Ok(cap) = read_capture(bytes) {
        let payload: usize = cap.datagrams.iter().map(|d| d.payload.len()).sum();
        assert!(payload <= bytes.len());
        assert_eq!(cap.stats.udp_datagrams, cap.datagrams.len() as u64);
        assert!(cap.stats.packet_records >= cap.stats.udp_datagrams);
        if let Some(t) = cap.truncated {
            assert!(t.offset <= bytes.len() as u64);
            assert_eq!(t.file_len, bytes.len() as u64);
        }
    }
    if let Ok(reader) = CaptureReader::new(bytes) {
        let n = reader.take(bytes.len() + 1).count();
        assert!(n <= bytes.len() / 8 + 1);
    }
}

/// A valid capture with a bit of everything, to mutate.
fn seed_files() -> Vec<Vec<u8>> {
    let p = ipv4_udp(addr("1.2.3.4:5"), addr("6.7.8.9:10"), 1, b"<Rob/>");
    let mut ng = Pcapng::new();
    ng.shb(Order::Le, &[(1, b"comment")])
        .idb(1, 0, &[(9, &[9])])
        .idb(113, 0, &[(9, &[0x8a]), (14, &Order::Le.i64(5))])
        .epb(0, 1, &ethernet(0x0800, Some(5), &p))
        .epb(1, 2, &sll(772, 0x0800, &p))
        .spb(&ethernet(0x0800, None, &p))
        .shb(Order::Be, &[])
        .idb(101, 0, &[])
        .epb(0, 3, &p);
    let mut pcap = Pcap::new(Order::Be, true, 101);
    pcap.record(1, 2, &p).record(3, 4, &p);
    vec![ng.bytes, pcap.bytes]
}

proptest! {
    // 512 cases by default (fast); PROPTEST_CASES=N for a longer run.
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(512),
        ..ProptestConfig::default()
    })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        read_all(&bytes);
    }

    #[test]
    fn arbitrary_bytes_after_a_valid_magic_never_panic(
        which in 0usize..6,
        tail in proptest::collection::vec(any::<u8>(), 0..512),
    ) {
        let magics: [&[u8]; 6] = [
            &[0x0a, 0x0d, 0x0d, 0x0a],
            &[0x0a, 0x0d, 0x0d, 0x0a, 0x1c, 0, 0, 0, 0x4d, 0x3c, 0x2b, 0x1a, 1, 0, 0, 0],
            &[0x0a, 0x0d, 0x0d, 0x0a, 0, 0, 0, 0x1c, 0x1a, 0x2b, 0x3c, 0x4d, 0, 1, 0, 0],
            &[0xd4, 0xc3, 0xb2, 0xa1, 2, 0, 4, 0],
            &[0xa1, 0xb2, 0x3c, 0x4d, 0, 2, 0, 4],
            &[0x4d, 0x3c, 0xb2, 0xa1],
        ];
        let mut bytes = magics[which].to_vec();
        bytes.extend_from_slice(&tail);
        read_all(&bytes);
    }

    #[test]
    fn mutated_valid_files_never_panic(
        which in 0usize..2,
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in any::<prop::sample::Index>(),
    ) {
        let mut bytes = seed_files().swap_remove(which);
        for (at, v) in edits {
            let i = at.index(bytes.len());
            bytes[i] = v;
        }
        read_all(&bytes);
        let c = cut.index(bytes.len());
        read_all(&bytes[..c]);
    }
}
