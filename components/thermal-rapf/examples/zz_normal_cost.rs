use rand::{Rng, RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use std::time::Instant;
fn main() {
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let mut buf = vec![0.0f64; 6600];
    for _ in 0..3 {
        let t = Instant::now();
        for _ in 0..1000 {
            for b in buf.iter_mut() { *b = StandardNormal.sample(&mut rng); }
            std::hint::black_box(&buf);
        }
        let zig = t.elapsed().as_secs_f64() * 1e6 / 1000.0;
        let t = Instant::now();
        for _ in 0..1000 {
            for b in buf.iter_mut() { *b = (rng.next_u64() >> 11) as f64; }
            std::hint::black_box(&buf);
        }
        let raw = t.elapsed().as_secs_f64() * 1e6 / 1000.0;
        let t = Instant::now();
        for _ in 0..1000 {
            for b in buf.iter_mut() { *b = rng.random::<f64>(); }
            std::hint::black_box(&buf);
        }
        let uni = t.elapsed().as_secs_f64() * 1e6 / 1000.0;
        println!("6600 draws: ziggurat {zig:.1} us, raw u64 {raw:.1} us, uniform f64 {uni:.1} us");
    }
}
