//! Per-cycle cost of the server's work: parse the real 540-byte KR C5 telegram, evaluate the
//! plan inside the envelope, write the <Sen> reply (target: at most 2 µs median).

use criterion::{Criterion, criterion_group, criterion_main};
use rsi_proto::engine::EngineConfig;
use rsi_proto::protocol::EthernetConfig;
use rsi_proto::session::{CoreConfig, RsiCore};
use std::hint::black_box;

const TELEGRAM: &[u8] =
    include_bytes!("../../../testdata/rsi-configs/kuka-rsi_MathiasBalling/kr10_monitor_first.xml");

/// The real telegram with its IPOC replaced (same length: 7 digits) and RIst X moved onto the
/// paper's seam.
fn variants(n: usize) -> Vec<Vec<u8>> {
    let text = std::str::from_utf8(TELEGRAM).unwrap();
    (0..n)
        .map(|k| {
            text.replace(
                "<IPOC>3312758</IPOC>",
                &format!("<IPOC>{}</IPOC>", 3_312_758 + 4 * k),
            )
            .replace(
                "X=\"392.5202\"",
                &format!("X=\"{:.4}\"", 1500.0 - 0.05 * k as f64),
            )
            .into_bytes()
        })
        .collect()
}

fn cycle(c: &mut Criterion) {
    let plan = plan::paper_plan();
    let mut core = RsiCore::new(
        EthernetConfig::default_imfree(),
        plan::PlanEvaluator::new(&plan),
        EngineConfig::from_plan(&plan),
        CoreConfig::default(),
    )
    .unwrap();
    let telegrams = variants(10_000);
    let mut out = Vec::with_capacity(4096);
    let mut k = 0usize;
    let peer: std::net::SocketAddr = "192.168.1.10:49001".parse().unwrap();
    c.bench_function("parse + evaluate + write (540-byte telegram)", |b| {
        b.iter(|| {
            let t = &telegrams[k % telegrams.len()];
            k += 1;
            let now = rsi_proto::Timestamp::from_nanos(4_000_000 * k as u64);
            black_box(core.handle(now, peer, black_box(t), &mut out));
        })
    });
}

criterion_group!(benches, cycle);
criterion_main!(benches);
