//! The in-process speed target: a default 600 s flight (RAPF, 600 particles) in
//! ≤ 150 ms on one core. Also the chain without the filter's cost (1 particle) and
//! the summary alone, to see where the time goes.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use updraft_interfaces::Scenario;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("pipeline");
    g.sample_size(10);
    let default = Scenario::default();
    g.bench_function("run_default_600s_rapf600", |b| {
        b.iter(|| updraft_pipeline::run(black_box(&default)).expect("valid scenario"))
    });
    let mut one = Scenario::default();
    one.filter.particles = 1;
    g.bench_function("run_default_600s_rapf1", |b| {
        b.iter(|| updraft_pipeline::run(black_box(&one)).expect("valid scenario"))
    });
    let rec = updraft_pipeline::run(&default).expect("valid scenario");
    g.bench_function("summary_600s", |b| {
        b.iter(|| black_box(&rec).summary(&default))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
