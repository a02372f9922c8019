//! The reference function against Allen's check values (`reference/allen2006.csv`).

use updraft_models::updraft::{RegionSink, ThermalGains, allen_reference, allen_reference_w};

struct Row {
    zi_m: f64,
    wstar_mps: f64,
    h_m: f64,
    n_thermals: f64,
    area_m2: f64,
    r_m: f64,
    w_mps: f64,
    r2_m: f64,
    r1_m: f64,
    wc_mps: f64,
    we_mps: f64,
    shape_row: u8,
}

fn rows() -> Vec<Row> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/allen2006.csv");
    let text = std::fs::read_to_string(path).expect("reference CSV");
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "zi_m,wstar_mps,h_m,n_thermals,area_m2,r_m,w_mps,r2_m,r1_m,wc_mps,we_mps,shape_row"
    );
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            assert_eq!(v.len(), 12, "{l}");
            Row {
                zi_m: v[0],
                wstar_mps: v[1],
                h_m: v[2],
                n_thermals: v[3],
                area_m2: v[4],
                r_m: v[5],
                w_mps: v[6],
                r2_m: v[7],
                r1_m: v[8],
                wc_mps: v[9],
                we_mps: v[10],
                shape_row: v[11] as u8,
            }
        })
        .collect()
}

#[test]
fn reproduces_reference_csv() {
    let rows = rows();
    assert_eq!(rows.len(), 117);
    let mut max_err = [0.0f64; 5];
    for row in &rows {
        let sink = (row.area_m2 > 0.0).then_some(RegionSink {
            n_thermals: row.n_thermals,
            area_m2: row.area_m2,
        });
        let s = allen_reference(
            row.r_m,
            row.h_m,
            row.zi_m,
            row.wstar_mps,
            ThermalGains::default(),
            sink,
        );
        let errs = [
            (s.w_mps - row.w_mps).abs(),
            (s.r2_m - row.r2_m).abs(),
            (s.r1_m - row.r1_m).abs(),
            (s.wc_mps - row.wc_mps).abs(),
            (s.we_mps - row.we_mps).abs(),
        ];
        for (m, e) in max_err.iter_mut().zip(errs) {
            *m = m.max(e);
        }
        // The CSV has six decimals: agreement to its rounding (5e-7) plus slack.
        for (name, e) in ["w", "r2", "r1", "wc", "we"].iter().zip(errs) {
            assert!(
                e <= 1e-6,
                "{name} off by {e} at zi {} w* {} h {} N {} A {} r {}: got {s:?}",
                row.zi_m,
                row.wstar_mps,
                row.h_m,
                row.n_thermals,
                row.area_m2,
                row.r_m
            );
        }
        assert_eq!(s.shape_row, row.shape_row, "row at r2 {}", row.r2_m);
        if sink.is_none() {
            assert_eq!(
                allen_reference_w(row.r_m, row.h_m, row.zi_m, row.wstar_mps),
                s.w_mps
            );
        }
    }
    for (name, e) in ["w", "r2", "r1", "wc", "we"].iter().zip(max_err) {
        println!("max abs error vs CSV, {name}: {e:.3e}");
    }
}
