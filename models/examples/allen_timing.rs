//! Rough timing of the updraft models' hot path (not a benchmark suite):
//! `cargo run --release -p updraft-models --example allen_timing`.

use std::hint::black_box;
use std::time::Instant;

use updraft_models::updraft::{
    RegionSink, ThermalGains, UpdraftModel, allen_reference, allen_reference_w, evaluate,
    updraft_gradient,
};

fn main() {
    const N: usize = 4_000_000;
    // Particle-like inputs: distances 0..400 m, heights 100..1300 m, zi and w* spread.
    let inputs: Vec<[f64; 4]> = (0..4096)
        .map(|i| {
            let f = i as f64;
            [
                (f * 0.618_034).fract() * 400.0,
                100.0 + (f * 0.414_214).fract() * 1200.0,
                900.0 + (f * 0.732_051).fract() * 1200.0,
                1.5 + (f * 0.236_068).fract() * 2.5,
            ]
        })
        .collect();
    let sink = Some(RegionSink::new(10.0, 1.0e8).unwrap());
    let time = |name: &str, f: &dyn Fn(&[f64; 4]) -> f64| {
        let start = Instant::now();
        let mut acc = 0.0;
        for i in 0..N {
            acc += f(black_box(&inputs[i & 4095]));
        }
        let ns = start.elapsed().as_secs_f64() * 1e9 / N as f64;
        println!("{name:<36} {ns:6.1} ns/call  (checksum {acc:.3})");
    };
    time("allen_reference_w", &|x| {
        allen_reference_w(x[0], x[1], x[2], x[3])
    });
    time("allen_reference (gains, sink)", &|x| {
        allen_reference(x[0], x[1], x[2], x[3], ThermalGains::UNIT, sink).w_mps
    });
    for model in [UpdraftModel::AllenPrinted, UpdraftModel::Gaussian] {
        time(&format!("evaluate({model}, sink)"), &|x| {
            evaluate(model, x[0], x[1], x[2], x[3], ThermalGains::UNIT, sink).w_mps
        });
    }
    time("updraft_gradient (reference, sink)", &|x| {
        updraft_gradient(
            UpdraftModel::AllenReference,
            x[0],
            0.5 * x[0],
            x[1],
            x[2],
            x[3],
            ThermalGains::UNIT,
            sink,
        )[0]
    });
}
