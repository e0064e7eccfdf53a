//! Interoperability with Wireshark's command-line tools (Debian package `tshark`, which
//! brings `editcap`, `text2pcap` and `capinfos`):
//!
//! - tshark reads our pcapng: right datagram count, addresses, ports, lengths, timestamps to
//!   the nanosecond, IPv4 and UDP checksums verified Good, no expert warnings; capinfos shows
//!   our section comment and application.
//! - our reader reads what editcap (classic µs pcap, ns pcap, pcapng) and text2pcap (pcapng
//!   and pcap, for Ethernet+VLAN, Linux SLL and SLL2, raw IP and BSD loopback frames) write;
//!   tshark decodes the same text2pcap files as UDP too, which checks the test's frame
//!   builders against an independent implementation.
//!
//! Without the tools a test prints loudly that it did not run and passes; `FSW_REQUIRE_TOOLS=1`
//! (set by `.ci/run`, which installs tshark) makes a missing tool a failure.

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use crate::common::{Order, addr, bytes, ethernet, ipv4_udp, null, sll, sll2};
use capture::{Datagram, PcapngHeader, PcapngWriter, read_capture, read_capture_file};

const TOOLS: [&str; 4] = ["tshark", "editcap", "text2pcap", "capinfos"];

/// True when the tools are there; false after a loud notice when they are missing (with
/// `FSW_REQUIRE_TOOLS=1`, as `.ci/run` sets it, a missing tool fails the test).
fn tools_available() -> bool {
    test_support::require_tools(
        "tshark interop",
        &TOOLS,
        "apt-get install -y tshark (brings editcap, text2pcap, capinfos)",
    )
}

fn run(cmd: &str, args: &[&str]) -> String {
    let out = Command::new(cmd)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("running {cmd}: {e}"));
    assert!(
        out.status.success(),
        "{cmd} {args:?} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("tool output is UTF-8")
}

fn datagrams(n: u64) -> Vec<Datagram> {
    (0..n)
        .map(|i| {
            let (src, dst) = if i % 2 == 0 {
                (addr("192.168.1.10:50000"), addr("192.168.1.2:49152"))
            } else {
                (addr("192.168.1.2:49152"), addr("192.168.1.10:50000"))
            };
            let len = match i {
                0 => 0,
                1 => 1,
                2 => 8000,
                _ => 200 + (i as usize * 37) % 1300,
            };
            Datagram {
                timestamp_ns: 1_700_000_000_000_000_000 + i * 2_000_123 + i % 1000,
                src,
                dst,
                payload: bytes(i, len),
            }
        })
        .collect()
}

fn write_ours(path: &Path, ds: &[Datagram]) {
    let header = PcapngHeader {
        section_comments: vec!["plan sha256=feedbeef config sha256=c0ffee".to_string()],
        user_application: "fsw-rsi interop test".to_string(),
        interface_name: "rsi".to_string(),
        interface_description: "RSI server 192.168.1.2:49152".to_string(),
    };
    let mut w = PcapngWriter::new(std::fs::File::create(path).unwrap(), &header).unwrap();
    for (i, d) in ds.iter().enumerate() {
        // An event (a stop request) as the comment of a datagram in the middle: tshark and
        // editcap take it as a packet comment; the datagrams decode as before.
        let event = (i == ds.len() / 2).then_some("stop requested");
        w.write_datagram_with_event(d.as_ref(), event).unwrap();
    }
}

fn epoch(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

#[test]
fn tshark_reads_our_pcapng_as_valid_udp() {
    if !tools_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("ours.pcapng");
    let ds = datagrams(300);
    write_ours(&file, &ds);
    let f = file.to_str().unwrap();

    let fields = [
        "frame.time_epoch",
        "ip.src",
        "udp.srcport",
        "ip.dst",
        "udp.dstport",
        "udp.length",
        "ip.ttl",
        "ip.flags.df",
        "ip.id",
        "ip.checksum.status",
        "udp.checksum.status",
    ];
    let mut args = vec![
        "-r",
        f,
        "-o",
        "ip.check_checksum:TRUE",
        "-o",
        "udp.check_checksum:TRUE",
        "-T",
        "fields",
    ];
    for e in &fields {
        args.extend(["-e", e]);
    }
    let out = run("tshark", &args);
    let rows: Vec<Vec<&str>> = out.lines().map(|l| l.split('\t').collect()).collect();
    assert_eq!(rows.len(), ds.len(), "tshark datagram count");
    // The event is the packet comment of the datagram after it.
    let commented = run(
        "tshark",
        &[
            "-r",
            f,
            "-Y",
            "frame.comment",
            "-T",
            "fields",
            "-e",
            "frame.number",
            "-e",
            "frame.comment",
        ],
    );
    assert_eq!(
        commented.trim(),
        format!("{}\tfsw-rsi: stop requested", ds.len() / 2 + 1),
        "tshark shows the event as a comment"
    );
    for (i, (row, d)) in rows.iter().zip(&ds).enumerate() {
        let want = [
            epoch(d.timestamp_ns),
            d.src.ip().to_string(),
            d.src.port().to_string(),
            d.dst.ip().to_string(),
            d.dst.port().to_string(),
            (8 + d.payload.len()).to_string(),
            "64".to_string(),
            "1".to_string(),
            format!("{:#06x}", i),
            "1".to_string(), // Good
            "1".to_string(), // Good
        ];
        assert_eq!(row[..], want[..], "frame {}", i + 1);
    }

    // no malformed-packet or checksum warnings anywhere
    let expert = run(
        "tshark",
        &[
            "-r",
            f,
            "-o",
            "udp.check_checksum:TRUE",
            "-q",
            "-z",
            "expert",
        ],
    );
    assert!(
        !expert.contains("Warning") && !expert.contains("Error"),
        "{expert}"
    );
    // the payload bytes as tshark sees them
    let payloads = run("tshark", &["-r", f, "-T", "fields", "-e", "udp.payload"]);
    for (line, d) in payloads.lines().zip(&ds) {
        let hex: String = d.payload.iter().fold(String::new(), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        });
        assert_eq!(line, hex);
    }

    let info = run("capinfos", &[f]);
    assert!(
        info.contains("Capture comment:     plan sha256=feedbeef config sha256=c0ffee"),
        "{info}"
    );
    assert!(
        info.contains("Capture application: fsw-rsi interop test"),
        "{info}"
    );
    assert!(
        info.contains("Description = RSI server 192.168.1.2:49152"),
        "{info}"
    );
    assert!(info.contains("Time precision = nanoseconds (9)"), "{info}");
    assert!(info.contains("Number of packets:   300"), "{info}");
}

#[test]
fn editcap_conversions_of_our_file_read_back() {
    if !tools_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let ours = dir.path().join("ours.pcapng");
    let ds = datagrams(100);
    write_ours(&ours, &ds);
    for (format, resolution_ns) in [("pcap", 1000), ("nsecpcap", 1), ("pcapng", 1)] {
        let conv = dir.path().join(format!("conv.{format}"));
        run(
            "editcap",
            &["-F", format, ours.to_str().unwrap(), conv.to_str().unwrap()],
        );
        let cap = read_capture_file(&conv).unwrap();
        assert_eq!(cap.truncated, None, "{format}");
        assert_eq!(cap.datagrams.len(), ds.len(), "{format}");
        for (got, want) in cap.datagrams.iter().zip(&ds) {
            // editcap truncates nanoseconds to microseconds for classic pcap
            let ts = want.timestamp_ns / resolution_ns * resolution_ns;
            assert_eq!(got.timestamp_ns, ts, "{format}");
            assert_eq!((got.src, got.dst), (want.src, want.dst), "{format}");
            assert_eq!(got.payload, want.payload, "{format}");
        }
    }
}

/// A text2pcap hexdump of `frames`, each preceded by its time as "SECONDS.NANOS".
fn hexdump(frames: &[(u64, Vec<u8>)]) -> String {
    let mut s = String::new();
    for (ts, f) in frames {
        let _ = writeln!(s, "{}", epoch(*ts));
        for (i, chunk) in f.chunks(16).enumerate() {
            let _ = write!(s, "{:06x} ", i * 16);
            for b in chunk {
                let _ = write!(s, " {b:02x}");
            }
            s.push('\n');
        }
    }
    s
}

#[test]
fn text2pcap_captures_in_each_link_type_are_read_by_tshark_and_by_us() {
    if !tools_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let robot = addr("10.10.0.5:6008");
    let server = addr("10.10.0.1:49152");
    let payload =
        |i: u64| format!("<Rob Type=\"KUKA\"><IPOC>{}</IPOC></Rob>", 1000 + i).into_bytes();
    let ip = |i: u64| ipv4_udp(robot, server, i as u16, &payload(i));
    type Frame = fn(&[u8]) -> Vec<u8>;
    let cases: [(u16, Frame); 6] = [
        (1, |p| ethernet(0x0800, None, p)),
        (1, |p| ethernet(0x0800, Some(100), p)),
        (113, |p| sll(772, 0x0800, p)),
        (276, |p| sll2(1, 0x0800, p)),
        (101, |p| p.to_vec()),
        (0, |p| null(Order::Le, 2, p)),
    ];
    for (k, (linktype, frame)) in cases.iter().enumerate() {
        let frames: Vec<(u64, Vec<u8>)> = (0..5)
            .map(|i| {
                (
                    1_700_000_000_000_000_000 + i * 4_000_000 + 123,
                    frame(&ip(i)),
                )
            })
            .collect();
        let txt = dir.path().join(format!("case{k}.txt"));
        std::fs::write(&txt, hexdump(&frames)).unwrap();
        for format in ["pcapng", "pcap"] {
            let out = dir.path().join(format!("case{k}.{format}"));
            let lt = linktype.to_string();
            run(
                "text2pcap",
                &[
                    "-q",
                    "-F",
                    format,
                    "-l",
                    &lt,
                    "-t",
                    "%s.%f",
                    txt.to_str().unwrap(),
                    out.to_str().unwrap(),
                ],
            );
            let o = out.to_str().unwrap();
            // tshark sees UDP with our payloads (the frame builders are right)
            let seen = run(
                "tshark",
                &[
                    "-r",
                    o,
                    "-Y",
                    "udp",
                    "-T",
                    "fields",
                    "-e",
                    "udp.srcport",
                    "-e",
                    "udp.length",
                ],
            );
            let want_row = format!("6008\t{}", 8 + payload(0).len());
            assert_eq!(
                seen.lines().count(),
                5,
                "linktype {linktype} {format}: {seen}"
            );
            assert_eq!(seen.lines().next(), Some(want_row.as_str()));

            // and we read the same
            let bytes = std::fs::read(&out).unwrap();
            let cap = read_capture(&bytes).unwrap();
            assert_eq!(cap.truncated, None);
            assert_eq!(cap.sections[0].interfaces[0].linktype, *linktype);
            let got: Vec<(u64, Vec<u8>)> = cap
                .datagrams
                .iter()
                .map(|d| (d.timestamp_ns, d.payload.clone()))
                .collect();
            let res = if format == "pcap" { 1000 } else { 1 };
            let want: Vec<(u64, Vec<u8>)> = frames
                .iter()
                .enumerate()
                .map(|(i, (ts, _))| (ts / res * res, payload(i as u64)))
                .collect();
            assert_eq!(got, want, "linktype {linktype} {format}");
            assert!(
                cap.datagrams
                    .iter()
                    .all(|d| d.src == robot && d.dst == server)
            );
        }
    }
}
