//! Protocol core per-cycle costs: parse of the real 540-byte `<Rob>` telegram with a SEND
//! layout that matches it, write of the RKorr X..C `<Sen>` reply, and both together; plus
//! baselines in the same run for scale: a plain `quick_xml::Reader` pull over the same
//! telegram (events only; then with its attributes and f64 values, what a straightforward
//! reader does, allocating two buffers per telegram) and a `write!("{:.4}")` reply.
//!
//! Run: `cargo bench -p rsi-server --bench protocol`.

use std::hint::black_box;
use std::io::Write as _;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use rsi_proto::protocol::{EthernetConfig, Root};

const REAL: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../testdata/rsi-configs/kuka-rsi_MathiasBalling/kr10_monitor_first.xml"
));

fn config() -> EthernetConfig {
    EthernetConfig::load(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../testdata/rsi-configs/fsw-rsi/kr10_monitor_ethernet.xml"),
    )
    .expect("the benchmark config parses")
}

const CORRECTION: [f64; 6] = [0.0123, -2.7201, -7.2405, 0.0, 0.1862, -0.2163];

fn bench(c: &mut Criterion) {
    let config = config();
    let (rob, sen) = (config.send_layout(), config.receive_layout());
    let mut received = rob.new_values();
    let mut reply = sen.new_values();
    let slots: Vec<_> = [
        "RKorr.X", "RKorr.Y", "RKorr.Z", "RKorr.A", "RKorr.B", "RKorr.C",
    ]
    .iter()
    .map(|t| sen.slot(t).expect("RKorr slot"))
    .collect();
    for (slot, v) in slots.iter().zip(CORRECTION) {
        reply.set(*slot, v).expect("numeric slot");
    }
    let mut out = Vec::with_capacity(512);

    c.bench_function("parse real 540-byte Rob telegram", |b| {
        b.iter(|| {
            let t = rob
                .parse(black_box(REAL), Root::Rob, &mut received)
                .expect("parses");
            black_box(t.ipoc)
        })
    });

    c.bench_function("write RKorr X..C Sen reply", |b| {
        b.iter(|| {
            sen.write(
                Root::Sen,
                config.sentype(),
                black_box(&reply),
                black_box(3_312_758),
                &mut out,
                4,
            )
            .expect("writes");
            black_box(out.len())
        })
    });

    c.bench_function("parse + write cycle", |b| {
        let x = rob.slot("RIst.X").expect("RIst.X");
        b.iter(|| {
            let t = rob
                .parse(black_box(REAL), Root::Rob, &mut received)
                .expect("parses");
            let px = received.get(x).unwrap_or(0.0);
            reply.set(slots[1], px * 1e-6).expect("numeric slot");
            sen.write(Root::Sen, config.sentype(), &reply, t.ipoc, &mut out, 4)
                .expect("writes");
            black_box(out.len())
        })
    });

    c.bench_function("baseline: quick_xml::Reader pull, events only", |b| {
        b.iter(|| {
            let mut reader = quick_xml::Reader::from_reader(black_box(REAL));
            let mut events = 0u32;
            loop {
                match reader.read_event() {
                    Ok(quick_xml::events::Event::Eof) | Err(_) => break,
                    Ok(_) => events += 1,
                }
            }
            black_box(events)
        })
    });

    c.bench_function(
        "baseline: quick_xml::Reader pull, attributes and f64 values",
        |b| {
            b.iter(|| {
                let mut reader = quick_xml::Reader::from_reader(black_box(REAL));
                let mut sum = 0.0;
                loop {
                    match reader.read_event() {
                        Ok(quick_xml::events::Event::Eof) | Err(_) => break,
                        Ok(
                            quick_xml::events::Event::Empty(e) | quick_xml::events::Event::Start(e),
                        ) => {
                            for a in e.attributes().flatten() {
                                sum += a.value.parse::<f64>().unwrap_or(0.0);
                            }
                        }
                        Ok(_) => {}
                    }
                }
                black_box(sum)
            })
        },
    );

    c.bench_function("baseline: write! {:.4} reply", |b| {
        b.iter(|| {
            out.clear();
            let v = black_box(&CORRECTION);
            let _ = write!(
                out,
                "<Sen Type=\"{}\"><RKorr X=\"{:.4}\" Y=\"{:.4}\" Z=\"{:.4}\" A=\"{:.4}\" B=\"{:.4}\" C=\"{:.4}\"/><IPOC>{}</IPOC></Sen>",
                config.sentype(),
                v[0],
                v[1],
                v[2],
                v[3],
                v[4],
                v[5],
                black_box(3_312_758u64)
            );
            black_box(out.len())
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(4));
    targets = bench
}
criterion_main!(benches);
