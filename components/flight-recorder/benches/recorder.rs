//! Recorder throughput: one second of sim time of every topic (50 Hz plant, 5 Hz
//! estimator, 1 Hz cloud of 120 particles and health), serialised and written to an
//! in-memory MCAP with zstd chunks. The bench needs ≥ 100× real time, i.e. one sim
//! second recorded in < 10 ms.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use updraft_flight_recorder::synthetic::synthetic_run;

fn bench(c: &mut Criterion) {
    let run = synthetic_run(10.0, 1);
    let n_msgs = (run.truths.len() * 4
        + run.estimates.len()
        + run.clouds.len()
        + run.guidance.len()
        + run.health.len()) as u64;
    let mut g = c.benchmark_group("recorder");
    g.throughput(Throughput::Elements(n_msgs));
    g.sample_size(20);
    g.bench_function("record 10 s of sim, every topic", |b| {
        b.iter(|| {
            let (w, report) = run
                .record(std::io::Cursor::new(Vec::with_capacity(1 << 20)))
                .unwrap();
            black_box((w.into_inner().unwrap().into_inner().len(), report))
        })
    });
    let bytes = run.to_mcap_bytes();
    g.bench_function("read 10 s of sim back", |b| {
        b.iter(|| {
            black_box(
                updraft_flight_recorder::FlightLog::from_bytes(&bytes)
                    .unwrap()
                    .message_count(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
