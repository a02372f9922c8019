//! Prints the estimate against the truth every 5 s for one run (debugging aid):
//! `cargo run --release -p updraft-thermal-rapf --example trace -- [circle|orbit|passes] [seconds]`.

use updraft_interfaces::FilterConfig;
use updraft_thermal_rapf::ThermalFilter;
use updraft_thermal_rapf::synthetic::{SyntheticConfig, SyntheticStream};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let syn = if a.get(1).is_some_and(|s| s == "orbit") {
        SyntheticConfig::stationary_orbit()
    } else if a.get(1).map(|s| s == "circle").unwrap_or(true) {
        SyntheticConfig::stationary_circle()
    } else {
        SyntheticConfig::default()
    };
    let secs: f64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(120.0);
    let cfg = FilterConfig::default();
    let mut f = ThermalFilter::new(&cfg, syn.mass_kg, 11);
    let mut s = SyntheticStream::new(syn);
    for k in 0..(secs * 50.0) as u64 {
        let x = s.sample();
        if let Some(e) = f.handle(&x.energy, &x.nav)
            && k % 250 == 0
        {
            let m = e.state_mean;
            println!(
                "t {:5.0} ac ({:6.1},{:6.1},{:5.1}) z {:6.1} pred {:6.1} est ({:6.1},{:6.1}) uv ({:5.2},{:5.2}) zi {:6.0} w* {:4.2} r2 {:5.1}/{:5.1} wc {:4.2}/{:4.2} sd {:5.1} ess {:5.0} inj {:.2} trust {:.2}",
                e.header.sim_time_s(),
                x.nav.position_ned_m[0],
                x.nav.position_ned_m[1],
                -x.nav.position_ned_m[2],
                e.measured_energy_rate_w,
                e.predicted_energy_rate_w,
                m[0],
                m[1],
                m[2],
                m[3],
                m[4],
                m[5],
                e.r2_m,
                x.r2_m,
                e.wc_mps,
                x.wc_mps,
                (e.state_cov[0][0] + e.state_cov[1][1]).sqrt(),
                e.effective_sample_size,
                e.injected_fraction,
                e.trust
            );
        }
    }
}
