//! The glider's sink polar: its sink rate at an airspeed and a bank angle, for the
//! netto of a replayed flight (`netto = total-energy climb + polar sink`).
//!
//! Two sources:
//! - a **named polar** of a common glider ([`GLIDERS`]): three (speed, sink) points at
//!   the reference (dry) mass. Source of every point: the WinPilot polar table as
//!   shipped in XCSoar (`src/Polar/PolarStore.cpp`, entries "ASG-29E (18m)", "LS-8
//!   (15m)", "Discus 2b", "ASK-21 (PIL)", "Std Cirrus"), which take them from the
//!   manufacturers' flight manuals. Fitted by least squares to the parabolic drag
//!   polar's sink `w(V) = A V³ + B n² / V` (parasitic and induced drag, `n` the load
//!   factor): the same physics as the simulator's airframe, and, unlike the
//!   parabola-in-V of glide computers, right in a turn (more induced drag at a given
//!   speed). The fit passes within 0.06 m/s of every point;
//! - the **scenario's airframe** (`[aircraft]` keys: mass, wing area, `cd0`,
//!   `induced_drag_k`, air density), the parabolic drag polar of
//!   [`updraft_models::airframe::Airframe`] (for a UAV's own log).
//!
//! In a turn at bank φ the load factor is `n = 1 / cos φ` (bank at most
//! [`MAX_BANK_RAD`]).

use updraft_models::airframe::Airframe;

/// A glider's polar: three points at its reference mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GliderPolar {
    /// Its name on the command line (`--polar`).
    pub name: &'static str,
    /// Words of an IGC `HFGTY` glider type that select it (lower case, no spaces or
    /// dashes).
    pub matches: &'static [&'static str],
    /// Reference mass of the points, kg.
    pub reference_mass_kg: f64,
    /// (airspeed km/h, sink m/s positive down) at the reference mass.
    pub points: [(f64, f64); 3],
}

/// The named polars (see the module docs for the source).
pub const GLIDERS: &[GliderPolar] = &[
    GliderPolar {
        name: "asg29e-18m",
        matches: &["asg29"],
        reference_mass_kg: 400.0,
        points: [(90.0, 0.499), (95.5, 0.510), (196.4, 2.12)],
    },
    GliderPolar {
        name: "ls8-15m",
        matches: &["ls8"],
        reference_mass_kg: 325.0,
        points: [(70.0, 0.51), (115.0, 0.85), (173.0, 2.00)],
    },
    GliderPolar {
        name: "discus2b",
        matches: &["discus2"],
        reference_mass_kg: 312.0,
        points: [(105.0, 0.66), (150.0, 1.05), (200.0, 2.0)],
    },
    GliderPolar {
        name: "ask21",
        matches: &["ask21"],
        reference_mass_kg: 468.0,
        points: [(74.1, 0.67), (101.9, 0.90), (166.7, 2.68)],
    },
    GliderPolar {
        name: "std-cirrus",
        matches: &["stdcirrus", "standardcirrus"],
        reference_mass_kg: 337.0,
        points: [(93.23, 0.74), (149.17, 1.71), (205.1, 4.2)],
    },
];

/// The named polar used when the IGC file's glider type matches none: a 15 m
/// standard-class glider, the commonest class.
pub const DEFAULT_GLIDER: &str = "ls8-15m";

/// Bank angles are clamped to this in the load factor, rad (60°, n = 2).
pub const MAX_BANK_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// A sink polar.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Polar {
    /// A named glider polar: `sink(V, n) = a V³ + b n² / V`, V in m/s.
    Glider { name: &'static str, a: f64, b: f64 },
    /// The scenario's airframe.
    Airframe(Airframe),
}

impl GliderPolar {
    /// The named polar `name`.
    pub fn by_name(name: &str) -> Option<&'static GliderPolar> {
        GLIDERS.iter().find(|g| g.name == name)
    }

    /// The named polar whose words appear in an IGC glider type.
    pub fn for_glider_type(glider_type: &str) -> Option<&'static GliderPolar> {
        let t: String = glider_type
            .chars()
            .filter(|c| c.is_ascii_alphanumeric())
            .map(|c| c.to_ascii_lowercase())
            .collect();
        GLIDERS
            .iter()
            .find(|g| g.matches.iter().any(|m| t.contains(m)))
    }

    /// The least-squares fit of `a V³ + b / V` to the three points (V in m/s).
    pub fn polar(&self) -> Polar {
        let (mut sxx, mut syy, mut sxy, mut sxw, mut syw) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (v_kmh, w) in self.points {
            let v = v_kmh / 3.6;
            let (x, y) = (v * v * v, 1.0 / v);
            sxx += x * x;
            syy += y * y;
            sxy += x * y;
            sxw += x * w;
            syw += y * w;
        }
        let d = sxx * syy - sxy * sxy;
        Polar::Glider {
            name: self.name,
            a: (sxw * syy - syw * sxy) / d,
            b: (syw * sxx - sxw * sxy) / d,
        }
    }
}

impl Polar {
    /// Its name: the glider's, or `scenario` for the airframe.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Glider { name, .. } => name,
            Self::Airframe(_) => "scenario",
        }
    }

    /// Sink rate, m/s positive down, at true airspeed `va_mps` and bank `bank_rad`
    /// (clamped to ±[`MAX_BANK_RAD`]); never negative.
    pub fn sink_mps(&self, va_mps: f64, bank_rad: f64) -> f64 {
        let bank = bank_rad.abs().min(MAX_BANK_RAD);
        let va = va_mps.abs();
        let s = match self {
            Self::Glider { a, b, .. } => {
                let n = 1.0 / bank.cos();
                let v = va.max(1.0);
                a * v * v * v + b * n * n / v
            }
            Self::Airframe(af) => af.sink_rate_mps(va, bank),
        };
        s.max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_fit_passes_near_its_points_with_a_minimum_sink_in_range() {
        for g in GLIDERS {
            let p = g.polar();
            for (v, w) in g.points {
                let e = p.sink_mps(v / 3.6, 0.0) - w;
                assert!(e.abs() < 0.06, "{}: {e} m/s at {v} km/h", g.name);
            }
            let Polar::Glider { a, b, .. } = p else {
                unreachable!()
            };
            assert!(a > 0.0 && b > 0.0, "{}", g.name);
            // Minimum sink where d/dV (a V³ + b / V) = 0.
            let vmin = (b / (3.0 * a)).powf(0.25) * 3.6;
            assert!(
                (65.0..95.0).contains(&vmin),
                "{}: min sink at {vmin} km/h",
                g.name
            );
        }
    }

    #[test]
    fn banking_adds_induced_sink_by_the_square_of_the_load_factor() {
        let p = GliderPolar::by_name("asg29e-18m").unwrap().polar();
        let Polar::Glider { b, .. } = p else {
            unreachable!()
        };
        let v = 25.0;
        // At 45° (n = √2) the induced part doubles: + b / V.
        let extra = p.sink_mps(v, 45f64.to_radians()) - p.sink_mps(v, 0.0);
        assert!((extra - b / v).abs() < 1e-9, "{extra}");
        // ≈ 0.3 m/s more for a 18 m glider circling at 90 km/h.
        assert!((0.25..0.35).contains(&extra), "{extra}");
        // Beyond 60° the bank is clamped.
        assert_eq!(p.sink_mps(v, 1.3), p.sink_mps(v, MAX_BANK_RAD));
    }

    #[test]
    fn glider_types_select_their_polar() {
        let by = |t| GliderPolar::for_glider_type(t).map(|g| g.name);
        assert_eq!(by("ASG 29E"), Some("asg29e-18m"));
        assert_eq!(by("LS-8 neo"), Some("ls8-15m"));
        assert_eq!(by("some_glider"), None);
        assert!(GliderPolar::by_name(DEFAULT_GLIDER).is_some());
    }
}
