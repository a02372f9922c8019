//! The scenario: everything a run is built from, as one TOML file.
//!
//! Every field has a default (the embedded default scenario follows the paper's
//! simulation), unknown keys are refused, and [`Scenario::validate`] names each
//! offending field with its allowed range, e.g.
//! `thermal_field.thermals[0].zi_m must be > 0, got -3`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

use crate::files::clip_message;

use crate::messages::MAX_THERMALS;

/// Updraft model used for the truth (`thermal_field.truth_model`) or by the
/// estimator's observation model (`filter.observation_model`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum UpdraftModel {
    /// Allen's MATLAB reference function (NASA TM), which produced his check case.
    #[default]
    AllenReference,
    /// The equations as printed in the AIAA paper and the source paper.
    AllenPrinted,
    /// A Gaussian bell `wc exp(-(r/R)²)`, the shape ArduPilot's soaring EKF assumes.
    Gaussian,
}

impl UpdraftModel {
    pub const ALL: [UpdraftModel; 3] = [Self::AllenReference, Self::AllenPrinted, Self::Gaussian];

    pub fn name(self) -> &'static str {
        match self {
            Self::AllenReference => "allen-reference",
            Self::AllenPrinted => "allen-printed",
            Self::Gaussian => "gaussian",
        }
    }
}

impl fmt::Display for UpdraftModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for UpdraftModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                format!("unknown updraft model {s:?}: expected allen-reference, allen-printed or gaussian")
            })
    }
}

/// The whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// A name for logs and reports. Default `paper-default`.
    pub name: String,
    /// Seed of every random process of the run (each component derives its own
    /// stream). Default 1.
    pub seed: u64,
    /// Length of the run, s of sim time. Default 600.
    pub duration_s: f64,
    /// Start of the steady-state window over which errors are reported, s. Default 120.
    pub steady_state_start_s: f64,
    /// Rates and the command latency.
    pub clock: ClockConfig,
    /// The airframe and its low-level control loops.
    pub aircraft: AircraftConfig,
    /// The true thermal field.
    pub thermal_field: ThermalFieldConfig,
    /// Sensor noise.
    pub sensors: SensorConfig,
    /// The estimator.
    pub filter: FilterConfig,
    /// Soaring guidance.
    pub guidance: GuidanceConfig,
    /// Fault injection (off by default).
    pub faults: crate::faults::FaultConfig,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "paper-default".into(),
            seed: 1,
            duration_s: 600.0,
            steady_state_start_s: 120.0,
            clock: ClockConfig::default(),
            aircraft: AircraftConfig::default(),
            thermal_field: ThermalFieldConfig::default(),
            sensors: SensorConfig::default(),
            filter: FilterConfig::default(),
            guidance: GuidanceConfig::default(),
            faults: crate::faults::FaultConfig::default(),
        }
    }
}

/// Rates and the command latency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ClockConfig {
    /// Plant (and sensor, energy) rate, Hz. Default 50.
    pub plant_hz: f64,
    /// Command latency d ≥ 1, plant ticks: guidance output of tick k acts at tick k + d.
    /// Default 4 (80 ms at 50 Hz, a companion computer's command path).
    pub command_latency_ticks: u32,
    /// `updraft run --clock realtime` fails when fewer than this fraction of the
    /// plant's ticks started on time. Default 0.5.
    pub min_on_time_fraction: f64,
    /// `updraft run` fails when fewer than this fraction of the ticks have a recorded
    /// truth and command, or a component had its inputs for fewer. Default 0.9.
    pub min_delivered_fraction: f64,
}

impl Default for ClockConfig {
    fn default() -> Self {
        Self {
            plant_hz: 50.0,
            command_latency_ticks: 4,
            min_on_time_fraction: 0.5,
            min_delivered_fraction: 0.9,
        }
    }
}

/// The airframe and its low-level control loops (the default is a small electric
/// motor glider of 2.5 kg).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct AircraftConfig {
    /// Mass, kg. Default 2.5.
    pub mass_kg: f64,
    /// Wing area, m². Default 0.6.
    pub wing_area_m2: f64,
    /// Zero-lift drag coefficient CD0 of the polar CD = CD0 + k CL². Default 0.02.
    pub cd0: f64,
    /// Induced-drag factor k = 1 / (π e AR). Default 0.028.
    pub induced_drag_k: f64,
    /// Maximum lift coefficient (stall). Default 1.2.
    pub cl_max: f64,
    /// Maximum propulsion (shaft-to-air) power, W. Default 250.
    pub max_power_w: f64,
    /// Air density, kg/m³. Default 1.225.
    pub air_density_kgpm3: f64,
    /// Commanded airspeed in cruise and passes, m/s (≥ 1.1 × stall). Default 12.
    pub cruise_airspeed_mps: f64,
    /// Bank limit, deg. Default 45.
    pub max_bank_deg: f64,
    /// Airspeed response time constant, s. Default 1.
    pub airspeed_tau_s: f64,
    /// Bank response time constant, s. Default 0.5.
    pub bank_tau_s: f64,
    /// Height the motor holds, m above ground; above it the aircraft glides (the
    /// controller never brakes, so lift is kept). Default 300.
    pub hold_altitude_m: f64,
    /// Start position north, m. Default -150.
    pub start_north_m: f64,
    /// Start position east, m. Default 0.
    pub start_east_m: f64,
    /// Start height above ground, m. Default 300.
    pub start_altitude_m: f64,
    /// Start heading, deg from north. Default 0.
    pub start_heading_deg: f64,
}

impl Default for AircraftConfig {
    fn default() -> Self {
        Self {
            mass_kg: 2.5,
            wing_area_m2: 0.6,
            cd0: 0.02,
            induced_drag_k: 0.028,
            cl_max: 1.2,
            max_power_w: 250.0,
            air_density_kgpm3: 1.225,
            cruise_airspeed_mps: 12.0,
            max_bank_deg: 45.0,
            airspeed_tau_s: 1.0,
            bank_tau_s: 0.5,
            hold_altitude_m: 300.0,
            start_north_m: -150.0,
            start_east_m: 0.0,
            start_altitude_m: 300.0,
            start_heading_deg: 0.0,
        }
    }
}

impl AircraftConfig {
    /// The 1 g stall speed `√(2 m g / (ρ S CL_max))`, m/s; `None` if it is not finite
    /// (a scenario that fails validation).
    pub fn stall_speed_mps(&self) -> Option<f64> {
        let v = (2.0 * self.mass_kg * crate::physics::G_MPS2
            / (self.air_density_kgpm3 * self.wing_area_m2 * self.cl_max))
            .sqrt();
        v.is_finite().then_some(v)
    }

    /// The slowest airspeed the scenario may command, m/s:
    /// [`crate::physics::STALL_SPEED_MARGIN`] × the stall speed.
    pub fn min_airspeed_mps(&self) -> Option<f64> {
        self.stall_speed_mps()
            .map(|v| crate::physics::STALL_SPEED_MARGIN * v)
    }
}

/// One thermal's initial state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ThermalConfig {
    /// Centre north, m. Default 0.
    pub x_m: f64,
    /// Centre east, m. Default 0.
    pub y_m: f64,
    /// Drift north, m/s. Default 0.8 (the default wind).
    pub u_mps: f64,
    /// Drift east, m/s. Default 0.4 (the default wind).
    pub v_mps: f64,
    /// Mixing-layer thickness zi, m. Default 1401 (Allen's Mojave mean).
    pub zi_m: f64,
    /// Convective velocity scale w*, m/s. Default 2.56 (Allen's Mojave mean).
    pub wstar_mps: f64,
    /// Gain on r2 (before the 10 m floor). Default 1.
    pub radius_gain: f64,
    /// Gain on the updraft strength. Default 1.
    pub strength_gain: f64,
    /// When the thermal appears, s of sim time (its `x_m`, `y_m` are where it is
    /// then; it does not move before). Default 0.
    pub appear_s: f64,
    /// How long it lives from `appear_s`, s: its strength rises over the first
    /// quarter (at most 120 s) and decays over the last; 0 = for ever. Default 0.
    pub lifetime_s: f64,
}

impl Default for ThermalConfig {
    fn default() -> Self {
        Self {
            x_m: 0.0,
            y_m: 0.0,
            u_mps: 0.8,
            v_mps: 0.4,
            zi_m: crate::physics::ZI_MEAN_M,
            wstar_mps: crate::physics::WSTAR_MEAN_MPS,
            radius_gain: 1.0,
            strength_gain: 1.0,
            appear_s: 0.0,
            lifetime_s: 0.0,
        }
    }
}

/// The true thermal field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ThermalFieldConfig {
    /// Updraft model of the truth. Default `allen-reference`.
    pub truth_model: UpdraftModel,
    /// Side of the square region centred on the origin, m; leaving it ends the run, its
    /// area is the sink's A. Default 4000.
    pub region_size_m: f64,
    /// Apply Allen's environmental sink (keeps the regional net flux near zero).
    /// Default true.
    pub sink: bool,
    /// Horizontal wind north, m/s; the air mass moves with it (each thermal's drift is
    /// its own). Default 0.8; wind speed ≤ [`crate::physics::DISRUPTIVE_WIND_MPS`].
    pub wind_north_mps: f64,
    /// Horizontal wind east, m/s. Default 0.4.
    pub wind_east_mps: f64,
    /// Number of thermals N in the region for the sink (0: the number listed).
    /// Default 0.
    pub sink_thermal_count: u32,
    /// Random walk of the drift velocity (direction and speed), m/s per √s. Default 0.02.
    pub drift_noise_mps_per_sqrt_s: f64,
    /// Random walk of zi, m per √s. Default 0.5.
    pub zi_walk_m_per_sqrt_s: f64,
    /// Random walk of w*, m/s per √s. Default 0.002.
    pub wstar_walk_mps_per_sqrt_s: f64,
    /// Standard deviation of the Gauss–Markov strength gain around 1. Default 0.1.
    pub gain_sigma: f64,
    /// Correlation time of the strength gain, s. Default 60.
    pub gain_tau_s: f64,
    /// Turbulence of the air mass (Dryden gusts). Default off.
    pub turbulence: TurbulenceConfig,
    /// Thermals (at most 4). Default: one, [`ThermalConfig::default`].
    pub thermals: Vec<ThermalConfig>,
    /// Draw each run's thermals from the climatology (see [`DrawConfig`]). Default: off
    /// (the section absent).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub draw: Option<DrawConfig>,
    /// What a draw drew (set by the draw's resolution, for reports; the values in
    /// effect are the sections' own). Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drawn: Option<Drawn>,
}

impl Default for ThermalFieldConfig {
    fn default() -> Self {
        Self {
            truth_model: UpdraftModel::AllenReference,
            region_size_m: 4000.0,
            sink: true,
            wind_north_mps: 0.8,
            wind_east_mps: 0.4,
            sink_thermal_count: 0,
            drift_noise_mps_per_sqrt_s: 0.02,
            zi_walk_m_per_sqrt_s: 0.5,
            wstar_walk_mps_per_sqrt_s: 0.002,
            gain_sigma: 0.1,
            gain_tau_s: 60.0,
            turbulence: TurbulenceConfig::default(),
            thermals: vec![ThermalConfig::default()],
            draw: None,
            drawn: None,
        }
    }
}

/// Turbulence of the air mass, `[thermal_field.turbulence]`: Dryden gusts
/// (MIL-F-8785C) north, east and vertical, with the convective boundary layer's
/// intensities and length scales at the aircraft's height, from the nearest thermal's
/// `zi` and `w*` (`updraft_models::turbulence` has the formulas and their sources).
/// Off by default: the paper's air has none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TurbulenceConfig {
    /// Gain on the gust intensities σu = σv = 0.6 w*, σw = w* √(1.8 ζ^(2/3) (1 − 0.8 ζ)²)
    /// (ζ = h/zi), dimensionless, in [0, 3]; 0 = no turbulence (and no random draws).
    /// Default 0.
    pub intensity_scale: f64,
    /// Gain on the gust length scales (horizontal 1.5 zi / 2π, vertical from the
    /// spectral peak at that height), dimensionless, in [0.01, 100]. Default 1.
    pub length_scale_gain: f64,
}

impl Default for TurbulenceConfig {
    fn default() -> Self {
        Self {
            intensity_scale: 0.0,
            length_scale_gain: 1.0,
        }
    }
}

/// `[thermal_field.draw]`: every run draws its own thermals from its seed (stream
/// [`crate::streams::DRAW`]), by `updraft_models::draw::resolve_draw`, which turns
/// the scenario into a concrete one before any component is built. What is drawn:
/// `zi` and `w*` (one mixing layer: every listed thermal gets the same), the flight
/// height (`aircraft.start_altitude_m` = `aircraft.hold_altitude_m`), the drift (one
/// speed and direction for every thermal; the wind equals it: the thermals drift with
/// the air mass), each thermal's radius and strength gains, the strength-gain noise
/// (`thermal_field.gain_sigma`, `gain_tau_s`) and the truth model. Each listed
/// thermal's `x_m`, `y_m` become its position at mid-run: it and the aircraft's start
/// are moved back by half the run's drift, so the track is centred where the file
/// says (the region is enlarged, keeping 500 m of margin, if the track would leave
/// it). Draws outside a scenario's allowed range are redrawn (truncated
/// distributions). Every key is optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct DrawConfig {
    /// Mean of the zi Gamma distribution, m. Default 1401 (Allen's Mojave mean).
    pub zi_mean_m: f64,
    /// Shape of the zi Gamma distribution. Default 8 (the filter prior's).
    pub zi_gamma_shape: f64,
    /// Mean of the w* Gamma distribution, m/s. Default 2.56 (Allen's Mojave mean).
    pub wstar_mean_mps: f64,
    /// Shape of the w* Gamma distribution, truncated to (0, 10]. Default 8 (the
    /// filter prior's).
    pub wstar_gamma_shape: f64,
    /// Lowest flight height, m above ground (zi is truncated to ≥ this /
    /// `height_max_frac_zi`, so the band is never empty). Default 150.
    pub height_min_m: f64,
    /// Highest flight height as a fraction of the drawn zi (and at most 10 000 m).
    /// Default 0.5.
    pub height_max_frac_zi: f64,
    /// Lowest drift (= wind) speed, m/s. Default 0.
    pub drift_min_mps: f64,
    /// Highest drift (= wind) speed, m/s (≤ 6, Allen's drift cap). Default 4.
    pub drift_max_mps: f64,
    /// σ of ln(radius gain): log-normal with median 1, truncated to [0.1, 10].
    /// Default 0.2.
    pub radius_gain_sigma: f64,
    /// σ of ln(strength gain): log-normal with median 1, truncated to (0, 10].
    /// Default 0.2.
    pub strength_gain_sigma: f64,
    /// Lowest `thermal_field.gain_sigma` (the Gauss–Markov gain noise σ). Default 0.05.
    pub gain_sigma_min: f64,
    /// Highest `thermal_field.gain_sigma` (≤ 0.5). Default 0.2.
    pub gain_sigma_max: f64,
    /// Shortest `thermal_field.gain_tau_s`, s. Default 30.
    pub gain_tau_min_s: f64,
    /// Longest `thermal_field.gain_tau_s`, s. Default 120.
    pub gain_tau_max_s: f64,
    /// Truth models drawn from, each equally likely (no repeats). Default all three:
    /// `["allen-reference", "allen-printed", "gaussian"]`.
    pub truth_models: Vec<UpdraftModel>,
    /// Fewest thermals drawn (with `thermals_max`; 0 = the listed thermals, at the
    /// listed places). Default 0.
    pub thermals_min: u32,
    /// Most thermals drawn, ≤ 4: the number is uniform in `[thermals_min,
    /// thermals_max]`, each placed uniformly over the region less 500 m at mid-life
    /// (the first one's mid-life within the run's first half). Default 0.
    pub thermals_max: u32,
    /// Shortest drawn thermal lifetime, s (with `thermals_max`; 0 = for ever). Default 0.
    pub lifetime_min_s: f64,
    /// Longest drawn thermal lifetime, s; each appears uniformly in `[-lifetime / 2,
    /// duration - lifetime / 2]`. Default 0.
    pub lifetime_max_s: f64,
    /// Start the aircraft at a uniform place over the region less 500 m, with a
    /// uniform heading. Default false.
    pub random_start: bool,
}

impl Default for DrawConfig {
    fn default() -> Self {
        Self {
            zi_mean_m: crate::physics::ZI_MEAN_M,
            zi_gamma_shape: 8.0,
            wstar_mean_mps: crate::physics::WSTAR_MEAN_MPS,
            wstar_gamma_shape: 8.0,
            height_min_m: 150.0,
            height_max_frac_zi: 0.5,
            drift_min_mps: 0.0,
            drift_max_mps: 4.0,
            radius_gain_sigma: 0.2,
            strength_gain_sigma: 0.2,
            gain_sigma_min: 0.05,
            gain_sigma_max: 0.2,
            gain_tau_min_s: 30.0,
            gain_tau_max_s: 120.0,
            truth_models: UpdraftModel::ALL.to_vec(),
            thermals_min: 0,
            thermals_max: 0,
            lifetime_min_s: 0.0,
            lifetime_max_s: 0.0,
            random_start: false,
        }
    }
}

impl TurbulenceConfig {
    /// Whether the air is turbulent (`intensity_scale > 0`).
    pub fn enabled(&self) -> bool {
        self.intensity_scale > 0.0
    }
}

/// `thermal_field.drawn`: the values a draw drew (its [`DrawConfig`] resolved for one
/// seed). Reports (`updraft sim`, runs.csv) show them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Drawn {
    /// Mixing-layer thickness zi of every thermal, m.
    pub zi_m: f64,
    /// Convective velocity scale w* of every thermal, m/s.
    pub wstar_mps: f64,
    /// Flight (start and hold) height, m above ground.
    pub height_m: f64,
    /// Drift speed of every thermal, = the wind speed, m/s.
    pub drift_mps: f64,
    /// Direction the thermals drift (and the wind blows) towards, deg from north, in
    /// [0, 360).
    pub drift_dir_deg: f64,
    /// Each thermal's radius gain, in the order listed.
    pub radius_gains: Vec<f64>,
    /// Each thermal's strength gain, in the order listed.
    pub strength_gains: Vec<f64>,
    /// The strength-gain noise σ (`thermal_field.gain_sigma`).
    pub gain_sigma: f64,
    /// Its correlation time (`thermal_field.gain_tau_s`), s.
    pub gain_tau_s: f64,
    /// The truth model.
    pub truth_model: UpdraftModel,
    /// Number of thermals drawn (absent when the listed ones were used).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thermal_count: Option<u32>,
}

/// Sensor noise preset.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SensorPreset {
    /// The paper's set-up: no added noise, no latency, no dropouts.
    #[default]
    Ideal,
    /// Figures of a small UAV's autopilot (see [`SensorFigures::REALISTIC`]).
    Realistic,
}

/// Sensor figures: the preset's, each overridable.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Figures the fields below override, each unset field keeping the preset's.
    /// Default `ideal`.
    pub preset: SensorPreset,
    /// Horizontal position noise (σ), m.
    pub position_sigma_m: Option<f64>,
    /// Vertical position noise (σ), m.
    pub altitude_sigma_m: Option<f64>,
    /// Ground-velocity noise (σ) per horizontal axis, m/s.
    pub velocity_sigma_mps: Option<f64>,
    /// Vertical-speed noise (σ), m/s.
    pub vertical_speed_sigma_mps: Option<f64>,
    /// Airspeed noise (σ), m/s.
    pub airspeed_sigma_mps: Option<f64>,
    /// Body-x accelerometer noise (σ), m/s².
    pub accel_sigma_mps2: Option<f64>,
    /// Attitude noise (σ), deg.
    pub attitude_sigma_deg: Option<f64>,
    /// Propulsion power error (σ) as a fraction of the power.
    pub power_error_frac: Option<f64>,
    /// Drag-model error as a fraction of the drag (a fixed bias for the run).
    pub drag_model_error_frac: Option<f64>,
    /// Latency of every sensor message, plant ticks.
    pub latency_ticks: Option<u32>,
    /// Probability that a sensor message is dropped.
    pub dropout_probability: Option<f64>,
}

/// Resolved sensor figures (preset plus overrides).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SensorFigures {
    pub position_sigma_m: f64,
    pub altitude_sigma_m: f64,
    pub velocity_sigma_mps: f64,
    pub vertical_speed_sigma_mps: f64,
    pub airspeed_sigma_mps: f64,
    pub accel_sigma_mps2: f64,
    pub attitude_sigma_deg: f64,
    pub power_error_frac: f64,
    pub drag_model_error_frac: f64,
    pub latency_ticks: u32,
    pub dropout_probability: f64,
}

impl SensorFigures {
    /// No added noise (the paper).
    pub const IDEAL: Self = Self {
        position_sigma_m: 0.0,
        altitude_sigma_m: 0.0,
        velocity_sigma_mps: 0.0,
        vertical_speed_sigma_mps: 0.0,
        airspeed_sigma_mps: 0.0,
        accel_sigma_mps2: 0.0,
        attitude_sigma_deg: 0.0,
        power_error_frac: 0.0,
        drag_model_error_frac: 0.0,
        latency_ticks: 0,
        dropout_probability: 0.0,
    };
    /// A small UAV autopilot with GNSS, baro and a pitot: GNSS position 1.5 m,
    /// GNSS/baro altitude 0.5 m, velocity 0.1 m/s, fused vertical speed 0.15 m/s,
    /// airspeed 0.3 m/s, accelerometer 0.05 m/s², attitude 0.5°, power 3 %, drag
    /// model 5 % off, 2 ticks (40 ms at 50 Hz) latency, 1 % dropouts.
    pub const REALISTIC: Self = Self {
        position_sigma_m: 1.5,
        altitude_sigma_m: 0.5,
        velocity_sigma_mps: 0.1,
        vertical_speed_sigma_mps: 0.15,
        airspeed_sigma_mps: 0.3,
        accel_sigma_mps2: 0.05,
        attitude_sigma_deg: 0.5,
        power_error_frac: 0.03,
        drag_model_error_frac: 0.05,
        latency_ticks: 2,
        dropout_probability: 0.01,
    };
}

impl SensorConfig {
    /// The preset's figures with this config's overrides applied.
    pub fn figures(&self) -> SensorFigures {
        let p = match self.preset {
            SensorPreset::Ideal => SensorFigures::IDEAL,
            SensorPreset::Realistic => SensorFigures::REALISTIC,
        };
        SensorFigures {
            position_sigma_m: self.position_sigma_m.unwrap_or(p.position_sigma_m),
            altitude_sigma_m: self.altitude_sigma_m.unwrap_or(p.altitude_sigma_m),
            velocity_sigma_mps: self.velocity_sigma_mps.unwrap_or(p.velocity_sigma_mps),
            vertical_speed_sigma_mps: self
                .vertical_speed_sigma_mps
                .unwrap_or(p.vertical_speed_sigma_mps),
            airspeed_sigma_mps: self.airspeed_sigma_mps.unwrap_or(p.airspeed_sigma_mps),
            accel_sigma_mps2: self.accel_sigma_mps2.unwrap_or(p.accel_sigma_mps2),
            attitude_sigma_deg: self.attitude_sigma_deg.unwrap_or(p.attitude_sigma_deg),
            power_error_frac: self.power_error_frac.unwrap_or(p.power_error_frac),
            drag_model_error_frac: self
                .drag_model_error_frac
                .unwrap_or(p.drag_model_error_frac),
            latency_ticks: self.latency_ticks.unwrap_or(p.latency_ticks),
            dropout_probability: self.dropout_probability.unwrap_or(p.dropout_probability),
        }
    }
}

/// The thermal estimators: the paper's four particle filters and the baselines.
///
/// Adding an estimator: implement [`crate::ThermalEstimator`]; add its variant here
/// with the next code (the discriminant, carried in
/// [`ThermalEstimate::estimator`](crate::ThermalEstimate::estimator)), its name in
/// [`name`](Self::name) and its place in [`ALL`](Self::ALL) (a test checks that `ALL`
/// holds every variant, in code order); add its constructor in `updraft_estimators::build`, the one
/// registry. The compiler points at `name` and `build`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
#[repr(u32)]
pub enum EstimatorKind {
    /// Bootstrap particle filter.
    Pf = 0,
    /// Adaptive (augmented MCL) particle filter.
    Apf = 1,
    /// Regularized particle filter.
    Rpf = 2,
    /// Regularized adaptive particle filter: the paper's best.
    #[default]
    Rapf = 3,
    /// ArduSoar-style soaring EKF (Gaussian updraft, 4 states).
    Ekf = 4,
    /// XCSoar-style lift-weighted centroid of the last minute.
    Centroid = 5,
    /// The strongest lift of the last minute, where it was measured: the simplest
    /// estimator, and the template for a new one.
    Peak = 6,
    /// ArduSoar as ArduPilot wires it: the EKF's core, initial strength from the lift
    /// trigger, the centre drifting with the climb-scaled wind.
    Ardusoar = 7,
}

impl EstimatorKind {
    /// Every estimator, in table order.
    pub const ALL: [EstimatorKind; 8] = [
        Self::Pf,
        Self::Apf,
        Self::Rpf,
        Self::Rapf,
        Self::Ekf,
        Self::Centroid,
        Self::Peak,
        Self::Ardusoar,
    ];
    /// The particle filters (the estimators `filter.particles` applies to).
    pub const PARTICLE_FILTERS: [EstimatorKind; 4] = [Self::Pf, Self::Apf, Self::Rpf, Self::Rapf];

    pub fn name(self) -> &'static str {
        match self {
            Self::Pf => "pf",
            Self::Apf => "apf",
            Self::Rpf => "rpf",
            Self::Rapf => "rapf",
            Self::Ekf => "ekf",
            Self::Centroid => "centroid",
            Self::Peak => "peak",
            Self::Ardusoar => "ardusoar",
        }
    }
    /// Code carried in [`crate::ThermalEstimate::estimator`]: the discriminant.
    pub const fn code(self) -> u32 {
        self as u32
    }
    /// The kind whose [`code`](Self::code) this is.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.code() == code)
    }
    /// Whether this is one of the paper's particle filters.
    pub fn is_particle_filter(self) -> bool {
        Self::PARTICLE_FILTERS.contains(&self)
    }
    /// The relative observation noise K1 a particle filter of this kind uses unless
    /// the scenario sets `filter.k1`: 0.1 for RAPF, the paper's 0.5 for PF, APF and
    /// RPF (each kind's best on the default scenario; `docs/RESULTS.md`). The other
    /// estimators do not read it.
    pub fn default_k1(self) -> f64 {
        match self {
            Self::Pf | Self::Apf | Self::Rpf => 0.5,
            Self::Rapf | Self::Ekf | Self::Centroid | Self::Peak | Self::Ardusoar => 0.1,
        }
    }

    /// Whether particles are injected when the likelihood falls (APF, RAPF).
    pub fn is_adaptive(self) -> bool {
        matches!(self, Self::Apf | Self::Rapf)
    }
    /// Whether resampled particles are jittered by the regularization kernel (RPF,
    /// RAPF).
    pub fn is_regularized(self) -> bool {
        matches!(self, Self::Rpf | Self::Rapf)
    }
}

impl fmt::Display for EstimatorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for EstimatorKind {
    type Err = String;
    /// By name, ignoring case and surrounding blanks.
    fn from_str(s: &str) -> Result<Self, String> {
        let lower = s.trim().to_ascii_lowercase();
        Self::ALL
            .into_iter()
            .find(|k| k.name() == lower)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|k| k.name()).collect();
                format!(
                    "unknown estimator {s:?}: expected one of {}",
                    names.join(", ")
                )
            })
    }
}

/// What the observation noise `σ = K1 |·| + K2` of the likelihood scales with.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum NoiseScale {
    /// MODEL.md's reading, `σ = K1 |h| + K2` with `h` each particle's prediction: it
    /// favours weaker predictions (the likelihood peaks at `h ≈ z − K1 σ`).
    Prediction,
    /// `σ = K1 |z| + K2` with `z` the measurement, the same for every particle (no bias);
    /// the default (the paper's `N(0, K1·h + K2)` does not say which `h`).
    #[default]
    Measurement,
}

/// Where a newly generated particle (at the start, at injection) takes its drift.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum DriftPrior {
    /// Uniform in the disc of the drift cap `filter.max_drift_mps` (the paper's).
    #[default]
    Uniform,
    /// Around the wind the aircraft infers on board (ground velocity minus airspeed
    /// along the heading, averaged over about a turn), σ `filter.drift_prior_sigma_mps`
    /// per component: a thermal drifts with the air it rises in.
    Wind,
}

/// What the particle filters' per-update rates (`alpha_slow`, `alpha_fast`, the
/// trust's innovation average) count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum RateBasis {
    /// Updates: each update moves an average by its rate α, however long since the
    /// last (the paper's; with updates every `1 / update_hz` the same as `time`).
    #[default]
    Update,
    /// Time: α is per update period `1 / update_hz`; an update `Δt` after the last
    /// applies `1 − (1 − α)^(Δt · update_hz)`, so the averages keep their time
    /// constants when measurements come every 1–8 s (a logged flight's fixes).
    Time,
}

/// The estimator and every tunable of MODEL.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// The estimator. Default `rapf`.
    pub kind: EstimatorKind,
    /// Number of particles N (particle filters only). Default 600.
    pub particles: u32,
    /// Filter update rate, Hz (the measurement arrives at the plant rate). Default 5.
    pub update_hz: f64,
    /// Observation model h(x, y, p). Default `allen-reference`.
    pub observation_model: UpdraftModel,
    /// Regularization gain G on the optimal bandwidth: h = G · hopt. Default 0.15.
    pub regularization_gain: f64,
    /// Slow average-likelihood filter rate α_slow, per update. Default 0.05.
    pub alpha_slow: f64,
    /// Fast average-likelihood filter rate α_fast, per update. Default 0.5.
    pub alpha_fast: f64,
    /// Drift-velocity change per update δdrift (σ of |ε|), m/s. Default 0.02 (about
    /// twice the truth's default drift noise at 5 Hz; measured in `docs/RESULTS.md`).
    pub drift_sigma_mps: f64,
    /// zi change per update δzi (σ), m. Default 5.
    pub zi_sigma_m: f64,
    /// w* change per update δw* (σ), m/s. Default 0.01 (the paper gives none; its
    /// sensitivity study is in `docs/RESULTS.md`).
    pub wstar_sigma_mps: f64,
    /// Relative part K1 of the observation noise σ = K1 |·| + K2 (see `noise_scale`).
    /// Unset: the kind's own, [`EstimatorKind::default_k1`] (RAPF 0.1, PF/APF/RPF 0.5).
    pub k1: Option<f64>,
    /// Constant part K2 of the observation noise σ = K1 |·| + K2, W. Default 2.
    pub k2_w: f64,
    /// What σ scales with: `measurement` (`σ = K1 |z| + K2`, unbiased) or `prediction`
    /// (`σ = K1 |h| + K2` per particle, MODEL.md's reading). Default `measurement`.
    pub noise_scale: NoiseScale,
    /// Widen σ by √ν̄² while the measurements' mean normalised innovation ν̄² (≈ 10 s)
    /// exceeds 1, so unmodelled air motion widens the likelihood. Default false.
    pub adaptive_noise: bool,
    /// Radius of the disc around the aircraft in which particles are generated, m.
    /// Default 300.
    pub generation_radius_m: f64,
    /// Mean of the zi Gamma prior, m. Default 1401 (Allen's Mojave mean).
    pub zi_mean_m: f64,
    /// Shape of the zi Gamma prior. Default 8.
    pub zi_gamma_shape: f64,
    /// Mean of the w* Gamma prior, m/s. Default 2.56 (Allen's Mojave mean).
    pub wstar_mean_mps: f64,
    /// Shape of the w* Gamma prior. Default 8.
    pub wstar_gamma_shape: f64,
    /// Trust at or above which the estimate counts as locked. Default 0.8.
    pub lock_trust: f64,
    /// A gap between measurements longer than this (a lost telemetry link, a
    /// logger's pause) starts the estimator afresh at the next measurement, s: the
    /// thermal has moved on unseen. Default 30.
    pub reset_gap_s: f64,
    /// Drift speed cap of the particle filters, m/s. Default 6 (the simulator's
    /// thermals drift at most that fast; real ones at up to 10).
    pub max_drift_mps: f64,
    /// Where generated particles take their drift. Default `uniform`.
    pub drift_prior: DriftPrior,
    /// With `drift_prior = "wind"`: σ of each drift component around the wind, m/s.
    /// Default 1.
    pub drift_prior_sigma_mps: f64,
    /// What `alpha_slow`, `alpha_fast` and the trust's innovation average count.
    /// Default `update`.
    pub rate_basis: RateBasis,
    /// RPF/RAPF: keep each `zi`, `w*` move (the regularization jitter's, which carries
    /// the walk) with the Gamma priors' ratio (Metropolis), so where the measurements
    /// are silent the cloud forgets towards the prior instead of diffusing without
    /// bound. PF/APF always walk freely. Default false: it slows some first locks and
    /// costs the soaring loop, and with the lift proposal it no longer lifts the
    /// climatology's lock (`docs/RESULTS.md`).
    pub prior_invariant_walk: bool,
    /// The share of renewed particles (injected, or out of the domain) placed where
    /// the aircraft met lift: a random particle of the cloud (its drift, zi, w*) moved
    /// to a point drawn around the lift-weighted centroid of the last minute's
    /// measurements (the `centroid` estimator's; σ a quarter of its radius), while that
    /// centroid lies within `generation_radius_m` of the aircraft; the rest are drawn
    /// from the priors around the aircraft. Default 0.5; 0 is the paper's.
    pub lift_proposal: f64,
}

impl FilterConfig {
    /// The most particles a filter may have.
    pub const MAX_PARTICLES: u32 = 1_000_000;

    /// K1 in effect: the scenario's, else the kind's own.
    pub fn k1(&self) -> f64 {
        self.k1.unwrap_or(self.kind.default_k1())
    }
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            kind: EstimatorKind::Rapf,
            particles: 600,
            update_hz: 5.0,
            observation_model: UpdraftModel::AllenReference,
            regularization_gain: 0.15,
            alpha_slow: 0.05,
            alpha_fast: 0.5,
            drift_sigma_mps: 0.02,
            zi_sigma_m: 5.0,
            wstar_sigma_mps: 0.01,
            k1: None,
            k2_w: 2.0,
            noise_scale: NoiseScale::Measurement,
            adaptive_noise: false,
            generation_radius_m: 300.0,
            zi_mean_m: crate::physics::ZI_MEAN_M,
            zi_gamma_shape: 8.0,
            wstar_mean_mps: crate::physics::WSTAR_MEAN_MPS,
            wstar_gamma_shape: 8.0,
            lock_trust: 0.8,
            reset_gap_s: 30.0,
            max_drift_mps: crate::physics::MAX_DRIFT_SPEED_MPS,
            drift_prior: DriftPrior::Uniform,
            drift_prior_sigma_mps: 1.0,
            rate_basis: RateBasis::Update,
            prior_invariant_walk: false,
            lift_proposal: 0.5,
        }
    }
}

/// Guidance modes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum GuidanceMode {
    /// The paper's: random waypoints in a grid that moves with the target.
    #[default]
    RandomPasses,
    /// Circle the estimated centre.
    Centring,
    /// Random passes until the estimate's trust is high, centring while it stays high.
    Auto,
    /// The soaring state machine (`[guidance.soar]`): search, detect, identify,
    /// centre, leave; no truth in the loop unless `target = truth` (the oracle).
    Soar,
}

/// Search patterns of the soaring state machine.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SearchPattern {
    /// Parallel legs across the region, `leg_spacing_m` apart, back and forth.
    #[default]
    LawnMower,
    /// A square spiral out from where the search starts, legs growing by
    /// `leg_spacing_m` every second leg.
    ExpandingSquare,
    /// Waypoints drawn uniformly over the region.
    RandomLegs,
}

/// Whose rules the soaring state machine flies from the lift trigger to leaving.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SoarRules {
    /// ArduSoar's when `filter.kind = "ardusoar"`, Updraft's otherwise.
    #[default]
    Auto,
    /// Identify passes until trust reaches `trust_enter`, then centre; leave on low
    /// trust, weak climb, the ceiling, the time limit or the region's edge.
    Updraft,
    /// ArduPilot's soaring mode (`SoaringController`): the trigger is on the climb a
    /// thermalling turn would give (filtered netto less the turn's sink above
    /// `trigger_mps`), no trigger within [`ardusoar::MIN_CRUISE_S`] of leaving; the
    /// loiter starts at once, at [`ardusoar::LOITER_RADIUS_M`]; after
    /// [`ardusoar::MIN_THERMAL_S`] it ends when the estimate's climb at the loiter
    /// radius (`W exp(-(r/R)²)` less the turn's sink) falls below `trigger_mps`, or the
    /// height falls below the loiter's start or the smoothed climb below 0; the
    /// ceiling and the region's edge as Updraft's.
    Ardusoar,
}

impl SoarRules {
    /// Whether ArduSoar's rules apply with the estimator `kind`.
    pub fn is_ardusoar(self, kind: EstimatorKind) -> bool {
        match self {
            Self::Auto => kind == EstimatorKind::Ardusoar,
            Self::Updraft => false,
            Self::Ardusoar => true,
        }
    }
}

/// ArduPilot's soaring-mode constants (`libraries/AP_Soaring`, its parameter defaults).
pub mod ardusoar {
    /// The loiter (thermalling) radius, m: ArduPlane's `WP_LOITER_RAD` default is 60 m;
    /// a small glider's 40 m is taken here. It sets the thermalling turn, ArduSoar's circling time constant and
    /// its climb-potential check.
    pub const LOITER_RADIUS_M: f64 = 40.0;
    /// `SOAR_MIN_THML_S`: the exit checks start this long after the loiter began, s.
    pub const MIN_THERMAL_S: f64 = 20.0;
    /// `SOAR_MIN_CRSE_S`: no trigger this long after a loiter ended, s.
    pub const MIN_CRUISE_S: f64 = 30.0;

    /// One step of ArduSoar's climb-rate filter (`Variometer`'s climb filter): a
    /// first-order low-pass of `climb_mps` at a cutoff of 1 / (3 τ) Hz, τ = 2π r / V the
    /// time of one loiter orbit at airspeed `va_mps`, `dt_s` after the last step.
    pub fn filter_climb(filtered_mps: f64, climb_mps: f64, dt_s: f64, va_mps: f64) -> f64 {
        let tau = std::f64::consts::TAU * LOITER_RADIUS_M / va_mps;
        let rc = 3.0 * tau / std::f64::consts::TAU;
        let a = dt_s / (dt_s + rc);
        filtered_mps + a * (climb_mps - filtered_mps)
    }
}

/// What the random-passes grid moves with.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum GuidanceTarget {
    /// The true thermal centre (the paper's set-up).
    #[default]
    Truth,
    /// The estimated centre (what a real aircraft can do).
    Estimate,
}

/// Soaring guidance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GuidanceConfig {
    /// Guidance mode. Default `random-passes` (the paper's).
    pub mode: GuidanceMode,
    /// What the random-passes grid moves with. Default `truth` (the paper's).
    pub target: GuidanceTarget,
    /// Side of the square waypoint grid, m. Default 100.
    pub grid_size_m: f64,
    /// A waypoint counts as reached within this distance, m. Default 10.
    pub waypoint_radius_m: f64,
    /// Orbit radius for centring, m (0: chosen from r2 and the airframe). Default 0.
    pub orbit_radius_m: f64,
    /// Trust at which `auto` enters centring. Default 0.8.
    pub trust_enter: f64,
    /// Trust below which `auto` leaves centring. Default 0.5.
    pub trust_exit: f64,
    /// The soaring state machine's settings (`mode = "soar"`).
    pub soar: SoarConfig,
}

/// `[guidance.soar]`: the soaring state machine (`guidance.mode = "soar"`). The lift
/// trigger is ArduPilot's soaring mode's: the netto climb rate `Ėa / (m g)`, low-passed,
/// above a threshold for a time. `trust_enter` / `trust_exit` of `[guidance]` open and
/// close centring.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SoarConfig {
    /// Search pattern. Default `lawn-mower`.
    pub pattern: SearchPattern,
    /// Whose trigger and centring rules the machine flies. Default `auto`.
    pub rules: SoarRules,
    /// Spacing of the search legs, m. Default 300.
    pub leg_spacing_m: f64,
    /// Airspeed while searching, m/s (≥ 1.1 × stall); 0 flies the search at
    /// `aircraft.cruise_airspeed_mps`, as every other state. Faster legs sweep more air
    /// and meet more thermals, at the motor's cost (docs/RESULTS.md, "A faster
    /// search"). Default 0.
    pub search_airspeed_mps: f64,
    /// The search and identify waypoints stay this far inside the region's edge, m.
    /// Default 300.
    pub region_margin_m: f64,
    /// Lift trigger threshold on the low-passed netto climb rate, m/s. Default 0.7
    /// (ArduPilot's `SOAR_VSPEED`).
    pub trigger_mps: f64,
    /// Time the filtered netto must stay above the threshold, s. Default 2.
    pub trigger_s: f64,
    /// Time constant of the netto low-pass, s. Default 1.
    pub trigger_tau_s: f64,
    /// Restart the estimator when the trigger fires away from a trusted estimate
    /// (particles generated around the aircraft, the paper's IV.E). Default true.
    pub restart_estimator: bool,
    /// Side of the identify grid at the start, m. Default 100.
    pub identify_grid_m: f64,
    /// Largest side of the identify grid, m. Default 300.
    pub identify_grid_max_m: f64,
    /// The grid widens by ×1.5 every this long while trust stays low, s. Default 30.
    pub identify_widen_s: f64,
    /// Identify gives up after this long without reaching `trust_enter`, s. Default 120.
    pub identify_timeout_s: f64,
    /// Leave when trust stays below `trust_exit` this long, s. Default 10.
    pub exit_low_trust_s: f64,
    /// Leave when the climb rate over `exit_climb_window_s` falls below this, m/s.
    /// Default 0.2.
    pub exit_climb_mps: f64,
    /// Window of that climb rate (checked once centring lasted that long), s.
    /// Default 60.
    pub exit_climb_window_s: f64,
    /// Leave at this height, m above ground. Default 1000.
    pub ceiling_m: f64,
    /// Leave after centring this long, s. Default 900.
    pub centre_time_limit_s: f64,
    /// After leaving, fly until this far from the thermal left, m. Default 400.
    pub leave_distance_m: f64,
    /// A trigger within this distance of a remembered thermal (where its drift has
    /// taken it) is ignored until `revisit_after_s` has passed, m. Default 250.
    pub avoid_radius_m: f64,
    /// A remembered thermal may be revisited after this long, s. Default 300.
    pub revisit_after_s: f64,
    /// No estimate for this long while identifying or centring: back to search and
    /// `Health` degraded, s. Default 3.
    pub estimator_timeout_s: f64,
}

impl Default for SoarConfig {
    fn default() -> Self {
        Self {
            pattern: SearchPattern::LawnMower,
            rules: SoarRules::Auto,
            leg_spacing_m: 300.0,
            search_airspeed_mps: 0.0,
            region_margin_m: 300.0,
            trigger_mps: 0.7,
            trigger_s: 2.0,
            trigger_tau_s: 1.0,
            restart_estimator: true,
            identify_grid_m: 100.0,
            identify_grid_max_m: 300.0,
            identify_widen_s: 30.0,
            identify_timeout_s: 120.0,
            exit_low_trust_s: 10.0,
            exit_climb_mps: 0.2,
            exit_climb_window_s: 60.0,
            ceiling_m: 1000.0,
            centre_time_limit_s: 900.0,
            leave_distance_m: 400.0,
            avoid_radius_m: 250.0,
            revisit_after_s: 300.0,
            estimator_timeout_s: 3.0,
        }
    }
}

impl Default for GuidanceConfig {
    fn default() -> Self {
        Self {
            mode: GuidanceMode::RandomPasses,
            target: GuidanceTarget::Truth,
            grid_size_m: 100.0,
            waypoint_radius_m: 10.0,
            orbit_radius_m: 0.0,
            trust_enter: 0.8,
            trust_exit: 0.5,
            soar: SoarConfig::default(),
        }
    }
}

/// A scenario that could not be read or is invalid.
#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioError {
    /// Not valid TOML, a wrong type or an unknown key (toml's message names it).
    Parse(String),
    /// Values out of range, each naming its field.
    Invalid(Vec<String>),
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Parse(m) => write!(f, "scenario is not valid: {}", clip_message(m)),
            Self::Invalid(v) => {
                write!(f, "scenario is not valid:")?;
                for m in v {
                    write!(f, "\n  - {}", clip_message(m))?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for ScenarioError {}

/// Collects range violations with their field paths.
#[derive(Default)]
struct Checker {
    errors: Vec<String>,
}

impl Checker {
    fn finite(&mut self, path: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.errors
                .push(format!("{path} must be a finite number, got {v}"));
            false
        }
    }
    fn gt(&mut self, path: &str, v: f64, lo: f64) {
        if self.finite(path, v) && v <= lo {
            self.errors.push(format!("{path} must be > {lo}, got {v}"));
        }
    }
    fn ge(&mut self, path: &str, v: f64, lo: f64) {
        if self.finite(path, v) && v < lo {
            self.errors.push(format!("{path} must be >= {lo}, got {v}"));
        }
    }
    fn within(&mut self, path: &str, v: f64, lo: f64, hi: f64) {
        if self.finite(path, v) && !(lo..=hi).contains(&v) {
            self.errors
                .push(format!("{path} must be in [{lo}, {hi}], got {v}"));
        }
    }
    fn fail(&mut self, msg: String) {
        self.errors.push(msg);
    }
    /// An airspeed of `a` at or above its [`AircraftConfig::min_airspeed_mps`]
    /// (`or` names what else the key may be, e.g. `"0 or "`).
    fn above_stall(&mut self, path: &str, v: f64, a: &AircraftConfig, or: &str) {
        if let Some(min) = a.min_airspeed_mps()
            && v < min
        {
            self.errors.push(format!(
                "{path} must be {or}>= {} × the stall speed ({min:.1} m/s), got {v}",
                crate::physics::STALL_SPEED_MARGIN
            ));
        }
    }
}

/// The checks of `[thermal_field.draw]`.
fn validate_draw(c: &mut Checker, d: &DrawConfig) {
    let p = |k: &str| format!("thermal_field.draw.{k}");
    c.within(&p("zi_mean_m"), d.zi_mean_m, 100.0, 10_000.0);
    c.within(&p("zi_gamma_shape"), d.zi_gamma_shape, 0.5, 1.0e4);
    c.within(&p("wstar_mean_mps"), d.wstar_mean_mps, 0.1, 8.0);
    c.within(&p("wstar_gamma_shape"), d.wstar_gamma_shape, 0.5, 1.0e4);
    c.within(&p("height_min_m"), d.height_min_m, 10.0, 5000.0);
    c.within(&p("height_max_frac_zi"), d.height_max_frac_zi, 0.05, 0.9);
    if d.height_min_m.is_finite()
        && d.height_max_frac_zi.is_finite()
        && d.zi_mean_m.is_finite()
        && d.height_min_m > d.height_max_frac_zi * d.zi_mean_m
    {
        c.fail(format!(
            "{} must be <= {} × {} ({:.0} m: the band must hold at the mean zi), got {}",
            p("height_min_m"),
            p("height_max_frac_zi"),
            p("zi_mean_m"),
            d.height_max_frac_zi * d.zi_mean_m,
            d.height_min_m
        ));
    }
    let range = |c: &mut Checker, lo_key: &str, lo: f64, hi_key: &str, hi: f64, max: f64| {
        c.within(&p(lo_key), lo, 0.0, max);
        c.within(&p(hi_key), hi, 0.0, max);
        if lo.is_finite() && hi.is_finite() && lo > hi {
            c.fail(format!(
                "{} must be <= {} ({hi}), got {lo}",
                p(lo_key),
                p(hi_key)
            ));
        }
    };
    range(
        c,
        "drift_min_mps",
        d.drift_min_mps,
        "drift_max_mps",
        d.drift_max_mps,
        6.0,
    );
    c.within(&p("radius_gain_sigma"), d.radius_gain_sigma, 0.0, 1.0);
    c.within(&p("strength_gain_sigma"), d.strength_gain_sigma, 0.0, 1.0);
    range(
        c,
        "gain_sigma_min",
        d.gain_sigma_min,
        "gain_sigma_max",
        d.gain_sigma_max,
        0.5,
    );
    range(
        c,
        "gain_tau_min_s",
        d.gain_tau_min_s,
        "gain_tau_max_s",
        d.gain_tau_max_s,
        1.0e5,
    );
    c.gt(&p("gain_tau_min_s"), d.gain_tau_min_s, 0.0);
    if d.truth_models.is_empty() {
        c.fail(format!(
            "{} must name at least one model",
            p("truth_models")
        ));
    }
    for (i, m) in d.truth_models.iter().enumerate() {
        if d.truth_models[..i].contains(m) {
            c.fail(format!("{} names {m} twice", p("truth_models")));
        }
    }
    if d.thermals_max as usize > MAX_THERMALS {
        c.fail(format!(
            "{} must be <= {MAX_THERMALS}, got {}",
            p("thermals_max"),
            d.thermals_max
        ));
    }
    if d.thermals_min > d.thermals_max || (d.thermals_max > 0 && d.thermals_min == 0) {
        c.fail(format!(
            "{} must be in [1, {}] when thermals_max is set, got {}",
            p("thermals_min"),
            d.thermals_max,
            d.thermals_min
        ));
    }
    range(
        c,
        "lifetime_min_s",
        d.lifetime_min_s,
        "lifetime_max_s",
        d.lifetime_max_s,
        1.0e6,
    );
}

impl Scenario {
    /// The embedded default scenario, as TOML.
    pub fn default_toml() -> String {
        let body =
            toml::to_string_pretty(&Scenario::default()).expect("the default scenario serialises");
        format!(
            "# Updraft scenario: the embedded default, following the paper's simulation\n\
             # (one drifting thermal, random passes in a 100 m grid moving with it,\n\
             # RAPF with 600 particles at 5 Hz, ideal sensors). Every key is optional;\n\
             # filter.k1, unset, is each filter kind's own (RAPF 0.1; PF, APF, RPF 0.5).\n\n{body}"
        )
    }

    /// Parses and validates a scenario from TOML.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Reads, parses and validates a scenario file.
    pub fn from_file(path: &std::path::Path) -> Result<Self, ScenarioError> {
        let text = crate::files::read_file_limited(path, crate::files::MAX_TEXT_INPUT_BYTES)
            .map_err(ScenarioError::Parse)?;
        Self::from_toml(&text)
    }

    /// The scenario as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a scenario serialises")
    }

    /// The scenario with its duration set to `duration_s` (the CLI's `--duration`).
    /// A steady-state window that would start at or after the new end keeps its
    /// fraction of the run instead (the default 120 s of 600 s becomes 24 s of 120 s);
    /// the returned note says so. Validates the result.
    pub fn with_duration(
        &self,
        duration_s: f64,
    ) -> Result<(Scenario, Option<String>), ScenarioError> {
        let mut s = self.clone();
        s.duration_s = duration_s;
        let mut note = None;
        if duration_s.is_finite() && duration_s > 0.0 && s.steady_state_start_s >= duration_s {
            let start = self.steady_state_start_s * duration_s / self.duration_s.max(duration_s);
            note = Some(format!(
                "steady_state_start_s ({} s) is not before the duration {duration_s} s; using {start} s",
                self.steady_state_start_s
            ));
            s.steady_state_start_s = start;
        }
        s.validate()?;
        Ok((s, note))
    }

    /// Plant tick period, s.
    pub fn plant_dt_s(&self) -> f64 {
        1.0 / self.clock.plant_hz
    }

    /// Number of plant ticks in the run.
    pub fn total_ticks(&self) -> u64 {
        (self.duration_s * self.clock.plant_hz).round() as u64
    }

    /// Ticks between a guidance command and the plant tick it acts on, `d ≥ 1`: the
    /// command produced at tick `k` acts at `k + d` (in-process and on the bench).
    pub fn command_latency_ticks(&self) -> u64 {
        u64::from(self.clock.command_latency_ticks.max(1))
    }

    /// The tick whose guidance command acts at tick `k` (`None` before the first one
    /// arrives: the plant keeps its initial command).
    pub fn command_tick_for(&self, k: u64) -> Option<u64> {
        k.checked_sub(self.command_latency_ticks())
    }

    /// Plant ticks per filter update (the filter rate is rounded to a whole divisor).
    pub fn ticks_per_filter_update(&self) -> u64 {
        ((self.clock.plant_hz / self.filter.update_hz).round() as u64).max(1)
    }

    /// Sim time of a tick, ns.
    pub fn tick_time_ns(&self, tick: u64) -> u64 {
        (tick as f64 * 1e9 / self.clock.plant_hz).round() as u64
    }

    /// Checks every value against its allowed range; names each offending field.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let mut c = Checker::default();
        c.gt("duration_s", self.duration_s, 0.0);
        if self.duration_s.is_finite() && self.duration_s > 1.0e6 {
            c.fail(format!(
                "duration_s must be <= 1000000, got {}",
                self.duration_s
            ));
        }
        c.ge("steady_state_start_s", self.steady_state_start_s, 0.0);
        if self.steady_state_start_s >= self.duration_s {
            c.fail(format!(
                "steady_state_start_s must be < duration_s ({}), got {}",
                self.duration_s, self.steady_state_start_s
            ));
        }

        let k = &self.clock;
        c.within("clock.plant_hz", k.plant_hz, 1.0, 1000.0);
        c.within(
            "clock.min_on_time_fraction",
            k.min_on_time_fraction,
            0.0,
            1.0,
        );
        c.within(
            "clock.min_delivered_fraction",
            k.min_delivered_fraction,
            0.0,
            1.0,
        );
        if !(1..=50).contains(&k.command_latency_ticks) {
            c.fail(format!(
                "clock.command_latency_ticks must be in [1, 50], got {}",
                k.command_latency_ticks
            ));
        }

        let a = &self.aircraft;
        c.within("aircraft.mass_kg", a.mass_kg, 0.05, 1000.0);
        c.within("aircraft.wing_area_m2", a.wing_area_m2, 0.01, 50.0);
        c.within("aircraft.cd0", a.cd0, 0.001, 0.5);
        c.within("aircraft.induced_drag_k", a.induced_drag_k, 0.001, 1.0);
        c.within("aircraft.cl_max", a.cl_max, 0.3, 3.0);
        c.within("aircraft.max_power_w", a.max_power_w, 0.0, 100_000.0);
        c.within("aircraft.air_density_kgpm3", a.air_density_kgpm3, 0.3, 1.5);
        c.within(
            "aircraft.cruise_airspeed_mps",
            a.cruise_airspeed_mps,
            3.0,
            80.0,
        );
        c.within("aircraft.max_bank_deg", a.max_bank_deg, 5.0, 70.0);
        c.within("aircraft.airspeed_tau_s", a.airspeed_tau_s, 0.05, 30.0);
        c.within("aircraft.bank_tau_s", a.bank_tau_s, 0.05, 10.0);
        c.within(
            "aircraft.hold_altitude_m",
            a.hold_altitude_m,
            10.0,
            10_000.0,
        );
        c.within(
            "aircraft.start_altitude_m",
            a.start_altitude_m,
            1.0,
            10_000.0,
        );
        c.finite("aircraft.start_north_m", a.start_north_m);
        c.finite("aircraft.start_east_m", a.start_east_m);
        c.finite("aircraft.start_heading_deg", a.start_heading_deg);
        c.above_stall("aircraft.cruise_airspeed_mps", a.cruise_airspeed_mps, a, "");

        let f = &self.thermal_field;
        c.within("thermal_field.region_size_m", f.region_size_m, 200.0, 1.0e6);
        c.finite("thermal_field.wind_north_mps", f.wind_north_mps);
        c.finite("thermal_field.wind_east_mps", f.wind_east_mps);
        let wind = f.wind_north_mps.hypot(f.wind_east_mps);
        if wind > crate::physics::DISRUPTIVE_WIND_MPS {
            c.fail(format!(
                "thermal_field wind speed (wind_north_mps, wind_east_mps) must be <= {} m/s (above it thermals are disrupted), got {wind:.2}",
                crate::physics::DISRUPTIVE_WIND_MPS
            ));
        }
        c.ge(
            "thermal_field.drift_noise_mps_per_sqrt_s",
            f.drift_noise_mps_per_sqrt_s,
            0.0,
        );
        c.ge(
            "thermal_field.zi_walk_m_per_sqrt_s",
            f.zi_walk_m_per_sqrt_s,
            0.0,
        );
        c.ge(
            "thermal_field.wstar_walk_mps_per_sqrt_s",
            f.wstar_walk_mps_per_sqrt_s,
            0.0,
        );
        c.within("thermal_field.gain_sigma", f.gain_sigma, 0.0, 0.5);
        c.gt("thermal_field.gain_tau_s", f.gain_tau_s, 0.0);
        c.within(
            "thermal_field.turbulence.intensity_scale",
            f.turbulence.intensity_scale,
            0.0,
            3.0,
        );
        c.within(
            "thermal_field.turbulence.length_scale_gain",
            f.turbulence.length_scale_gain,
            0.01,
            100.0,
        );
        if f.thermals.len() > MAX_THERMALS {
            c.fail(format!(
                "thermal_field.thermals may hold at most {MAX_THERMALS} thermals, got {}",
                f.thermals.len()
            ));
        }
        let half = f.region_size_m / 2.0;
        for (i, t) in f.thermals.iter().enumerate() {
            let p = |k: &str| format!("thermal_field.thermals[{i}].{k}");
            c.within(&p("x_m"), t.x_m, -half, half);
            c.within(&p("y_m"), t.y_m, -half, half);
            c.finite(&p("u_mps"), t.u_mps);
            c.finite(&p("v_mps"), t.v_mps);
            if t.u_mps.hypot(t.v_mps) > crate::physics::MAX_DRIFT_SPEED_MPS {
                c.fail(format!(
                    "{} must be <= {} m/s (Allen's drift cap), got {:.2}",
                    p("drift speed (u_mps, v_mps)"),
                    crate::physics::MAX_DRIFT_SPEED_MPS,
                    t.u_mps.hypot(t.v_mps)
                ));
            }
            c.gt(&p("zi_m"), t.zi_m, 0.0);
            c.within(&p("wstar_mps"), t.wstar_mps, 0.0, 10.0);
            c.within(&p("radius_gain"), t.radius_gain, 0.1, 10.0);
            c.within(&p("strength_gain"), t.strength_gain, 0.0, 10.0);
            c.within(&p("appear_s"), t.appear_s, -1.0e6, 1.0e6);
            c.within(&p("lifetime_s"), t.lifetime_s, 0.0, 1.0e6);
        }
        if let Some(d) = &f.draw {
            validate_draw(&mut c, d);
        }
        c.within("aircraft.start_north_m", a.start_north_m, -half, half);
        c.within("aircraft.start_east_m", a.start_east_m, -half, half);

        let s = self.sensors.figures();
        c.ge("sensors.position_sigma_m", s.position_sigma_m, 0.0);
        c.ge("sensors.altitude_sigma_m", s.altitude_sigma_m, 0.0);
        c.ge("sensors.velocity_sigma_mps", s.velocity_sigma_mps, 0.0);
        c.ge(
            "sensors.vertical_speed_sigma_mps",
            s.vertical_speed_sigma_mps,
            0.0,
        );
        c.ge("sensors.airspeed_sigma_mps", s.airspeed_sigma_mps, 0.0);
        c.ge("sensors.accel_sigma_mps2", s.accel_sigma_mps2, 0.0);
        c.ge("sensors.attitude_sigma_deg", s.attitude_sigma_deg, 0.0);
        c.within("sensors.power_error_frac", s.power_error_frac, 0.0, 1.0);
        c.within(
            "sensors.drag_model_error_frac",
            s.drag_model_error_frac,
            -0.9,
            0.9,
        );
        if s.latency_ticks > 50 {
            c.fail(format!(
                "sensors.latency_ticks must be <= 50, got {}",
                s.latency_ticks
            ));
        }
        c.within(
            "sensors.dropout_probability",
            s.dropout_probability,
            0.0,
            0.9,
        );

        let p = &self.filter;
        if !(1..=FilterConfig::MAX_PARTICLES).contains(&p.particles) {
            c.fail(format!(
                "filter.particles must be in [1, {}], got {}",
                FilterConfig::MAX_PARTICLES,
                p.particles
            ));
        }
        c.gt("filter.update_hz", p.update_hz, 0.0);
        if p.update_hz.is_finite() && p.update_hz > k.plant_hz {
            c.fail(format!(
                "filter.update_hz must be <= clock.plant_hz ({}), got {}",
                k.plant_hz, p.update_hz
            ));
        }
        c.within(
            "filter.regularization_gain",
            p.regularization_gain,
            0.0,
            10.0,
        );
        c.within("filter.alpha_slow", p.alpha_slow, 0.0, 1.0);
        c.within("filter.alpha_fast", p.alpha_fast, 0.0, 1.0);
        if p.alpha_slow.is_finite() && p.alpha_fast.is_finite() && p.alpha_slow > p.alpha_fast {
            c.fail(format!(
                "filter.alpha_slow must be <= filter.alpha_fast ({}), got {}",
                p.alpha_fast, p.alpha_slow
            ));
        }
        c.ge("filter.drift_sigma_mps", p.drift_sigma_mps, 0.0);
        c.ge("filter.zi_sigma_m", p.zi_sigma_m, 0.0);
        c.ge("filter.wstar_sigma_mps", p.wstar_sigma_mps, 0.0);
        if let Some(k1) = p.k1 {
            c.ge("filter.k1", k1, 0.0);
        }
        c.gt("filter.k2_w", p.k2_w, 0.0);
        c.gt("filter.generation_radius_m", p.generation_radius_m, 0.0);
        c.gt("filter.zi_mean_m", p.zi_mean_m, 0.0);
        c.gt("filter.zi_gamma_shape", p.zi_gamma_shape, 0.0);
        c.gt("filter.wstar_mean_mps", p.wstar_mean_mps, 0.0);
        c.gt("filter.wstar_gamma_shape", p.wstar_gamma_shape, 0.0);
        c.within("filter.lock_trust", p.lock_trust, 0.0, 1.0);
        c.within("filter.lift_proposal", p.lift_proposal, 0.0, 1.0);
        c.gt("filter.reset_gap_s", p.reset_gap_s, 0.0);
        c.within("filter.max_drift_mps", p.max_drift_mps, 0.1, 30.0);
        c.ge("filter.drift_prior_sigma_mps", p.drift_prior_sigma_mps, 0.0);

        let g = &self.guidance;
        c.gt("guidance.grid_size_m", g.grid_size_m, 0.0);
        c.gt("guidance.waypoint_radius_m", g.waypoint_radius_m, 0.0);
        c.ge("guidance.orbit_radius_m", g.orbit_radius_m, 0.0);
        c.within("guidance.trust_enter", g.trust_enter, 0.0, 1.0);
        c.within("guidance.trust_exit", g.trust_exit, 0.0, 1.0);
        if g.trust_exit > g.trust_enter {
            c.fail(format!(
                "guidance.trust_exit must be <= guidance.trust_enter ({}), got {}",
                g.trust_enter, g.trust_exit
            ));
        }
        let o = &g.soar;
        let q = |k: &str| format!("guidance.soar.{k}");
        c.gt(&q("leg_spacing_m"), o.leg_spacing_m, 10.0);
        if o.search_airspeed_mps != 0.0 {
            let key = q("search_airspeed_mps");
            c.within(&key, o.search_airspeed_mps, 3.0, 80.0);
            c.above_stall(&key, o.search_airspeed_mps, &self.aircraft, "0 or ");
        }
        c.ge(&q("region_margin_m"), o.region_margin_m, 0.0);
        if o.region_margin_m.is_finite() && 2.0 * o.region_margin_m >= f.region_size_m {
            c.fail(format!(
                "{} must be < half of thermal_field.region_size_m ({}), got {}",
                q("region_margin_m"),
                f.region_size_m,
                o.region_margin_m
            ));
        }
        c.within(&q("trigger_mps"), o.trigger_mps, 0.0, 20.0);
        c.within(&q("trigger_s"), o.trigger_s, 0.0, 600.0);
        c.within(&q("trigger_tau_s"), o.trigger_tau_s, 0.0, 600.0);
        c.gt(&q("identify_grid_m"), o.identify_grid_m, 0.0);
        if o.identify_grid_max_m < o.identify_grid_m {
            c.fail(format!(
                "{} must be >= {} ({}), got {}",
                q("identify_grid_max_m"),
                q("identify_grid_m"),
                o.identify_grid_m,
                o.identify_grid_max_m
            ));
        }
        c.gt(&q("identify_widen_s"), o.identify_widen_s, 0.0);
        c.gt(&q("identify_timeout_s"), o.identify_timeout_s, 0.0);
        c.ge(&q("exit_low_trust_s"), o.exit_low_trust_s, 0.0);
        c.finite(&q("exit_climb_mps"), o.exit_climb_mps);
        c.gt(&q("exit_climb_window_s"), o.exit_climb_window_s, 0.0);
        c.gt(&q("ceiling_m"), o.ceiling_m, 0.0);
        c.gt(&q("centre_time_limit_s"), o.centre_time_limit_s, 0.0);
        c.gt(&q("leave_distance_m"), o.leave_distance_m, 0.0);
        c.ge(&q("avoid_radius_m"), o.avoid_radius_m, 0.0);
        c.ge(&q("revisit_after_s"), o.revisit_after_s, 0.0);
        c.gt(&q("estimator_timeout_s"), o.estimator_timeout_s, 0.0);
        c.errors.extend(self.faults.errors());
        if let Some(p) = crate::RestartPlan::of(self)
            && self.faults.errors().is_empty()
            && p.crashes() > crate::faults::MAX_RESTARTS
        {
            c.errors.push(format!(
                "faults: {} estimator restarts in this run, at most {} (a longer faults.period_s)",
                p.crashes(),
                crate::faults::MAX_RESTARTS
            ));
        }

        if c.errors.is_empty() {
            Ok(())
        } else {
            Err(ScenarioError::Invalid(c.errors))
        }
    }

    /// Sets one key, addressed by its dotted path (`filter.particles`,
    /// `thermal_field.thermals[0].zi_m`), from a TOML value written as text (`600`,
    /// `"gaussian"`, `true`); then validates. Used by `updraft campaign --vary
    /// KEY=V1,V2,…`, once per value.
    pub fn with_override(&self, key: &str, value: &str) -> Result<Scenario, ScenarioError> {
        let mut root =
            toml::Value::try_from(self).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
            Ok(mut t) => t.remove("v").expect("key v was just written"),
            // A bare word such as `gaussian` is taken as a string.
            Err(_) => toml::Value::String(value.to_string()),
        };
        let mut node = &mut root;
        let parts: Vec<&str> = key.split('.').collect();
        for (i, part) in parts.iter().enumerate() {
            let (name, index) = match part.find('[') {
                Some(b) if part.ends_with(']') => {
                    let idx: usize = part[b + 1..part.len() - 1]
                        .parse()
                        .map_err(|_| ScenarioError::Parse(format!("bad index in key {key:?}")))?;
                    (&part[..b], Some(idx))
                }
                _ => (*part, None),
            };
            let table = node
                .as_table_mut()
                .ok_or_else(|| ScenarioError::Parse(format!("{key:?}: {name} is not a section")))?;
            let is_leaf = i == parts.len() - 1 && index.is_none();
            // A new leaf key is inserted and then refused by `deny_unknown_fields`.
            if !table.contains_key(name) && !is_leaf {
                return Err(ScenarioError::Parse(format!(
                    "unknown scenario key {key:?}"
                )));
            }
            let last = i == parts.len() - 1;
            if last && index.is_none() {
                let v = as_kind_of(table.get(name), parsed, value);
                table.insert(name.to_string(), v);
                break;
            }
            node = table.get_mut(name).expect("checked above");
            if let Some(idx) = index {
                let arr = node.as_array_mut().ok_or_else(|| {
                    ScenarioError::Parse(format!("{key:?}: {name} is not a list"))
                })?;
                let len = arr.len();
                node = arr.get_mut(idx).ok_or_else(|| {
                    ScenarioError::Parse(format!("{key:?}: index {idx} out of range (len {len})"))
                })?;
                if last {
                    *node = as_kind_of(Some(node), parsed, value);
                    break;
                }
            }
        }
        let text = toml::to_string(&root).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        Scenario::from_toml(&text).map_err(|e| match e {
            ScenarioError::Parse(m) => {
                ScenarioError::Parse(format!("setting {key} = {value}: {m}"))
            }
            other => other,
        })
    }
}

/// `parsed` for a key that holds `existing`: the text itself where the key holds a
/// string and the text read as another TOML type (`nan`, `inf`, `true`: names of
/// `faults.kind`, say, not numbers).
fn as_kind_of(existing: Option<&toml::Value>, parsed: toml::Value, text: &str) -> toml::Value {
    match existing {
        Some(toml::Value::String(_)) if !parsed.is_str() => toml::Value::String(text.to_string()),
        _ => parsed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_override_of_a_string_key_takes_a_word_that_reads_as_a_number() {
        let s = Scenario::default();
        for (word, kind) in [
            ("nan", crate::FaultKind::Nan),
            ("inf", crate::FaultKind::Inf),
            ("\"spike\"", crate::FaultKind::Spike),
        ] {
            assert_eq!(
                s.with_override("faults.kind", word).unwrap().faults.kind,
                kind
            );
        }
        // A number key still refuses a word.
        assert!(s.with_override("filter.particles", "nan").is_err());
    }

    #[test]
    fn default_round_trips_and_validates() {
        let text = Scenario::default_toml();
        let s = Scenario::from_toml(&text).unwrap();
        assert_eq!(s, Scenario::default());
        assert_eq!(s.total_ticks(), 30_000);
        assert_eq!(s.ticks_per_filter_update(), 10);
    }

    #[test]
    fn a_short_duration_keeps_the_window_fraction() {
        let (s, note) = Scenario::default().with_duration(120.0).unwrap();
        assert_eq!((s.duration_s, s.steady_state_start_s), (120.0, 24.0));
        assert!(note.unwrap().contains("24 s"));
        let (s, note) = Scenario::default().with_duration(300.0).unwrap();
        assert_eq!((s.steady_state_start_s, note), (120.0, None));
        assert!(Scenario::default().with_duration(-1.0).is_err());
    }

    #[test]
    fn empty_file_is_the_default() {
        assert_eq!(Scenario::from_toml("").unwrap(), Scenario::default());
    }

    #[test]
    fn unknown_key_is_named() {
        let e = Scenario::from_toml("[filter]\nparticels = 600\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("particels"), "{e}");
    }

    #[test]
    fn wrong_type_is_named() {
        let e = Scenario::from_toml("[filter]\nparticles = \"many\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("particles"), "{e}");
        for (i, k) in EstimatorKind::ALL.into_iter().enumerate() {
            assert_eq!(k.code() as usize, i, "ALL holds the kinds in code order");
            assert_eq!(k.name().parse::<EstimatorKind>(), Ok(k));
        }
        let e = Scenario::from_toml("[filter]\nkind = \"kalman\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("kalman"), "{e}");
    }

    #[test]
    fn out_of_range_names_field_and_range() {
        for (toml, want) in [
            (
                "[[thermal_field.thermals]]\nzi_m = -3\n",
                "thermal_field.thermals[0].zi_m must be > 0, got -3",
            ),
            (
                "[filter]\nalpha_fast = 1.5\n",
                "filter.alpha_fast must be in [0, 1], got 1.5",
            ),
            ("duration_s = nan\n", "duration_s must be a finite number"),
            (
                "[filter]\nlift_proposal = 1.5\n",
                "filter.lift_proposal must be in [0, 1], got 1.5",
            ),
            (
                "[aircraft]\ncruise_airspeed_mps = 5\n",
                "aircraft.cruise_airspeed_mps must be >= 1.1 × the stall speed (8.2 m/s), got 5",
            ),
        ] {
            let e = Scenario::from_toml(toml).unwrap_err().to_string();
            assert!(e.contains(want), "{toml}: {e}");
        }
    }

    #[test]
    fn too_many_thermals_refused() {
        let mut s = Scenario::default();
        s.thermal_field.thermals = vec![ThermalConfig::default(); MAX_THERMALS + 1];
        assert!(s.validate().unwrap_err().to_string().contains("at most 4"));
    }

    #[test]
    fn overrides_by_dotted_key() {
        let s = Scenario::default();
        let t = s.with_override("filter.particles", "2000").unwrap();
        assert_eq!(t.filter.particles, 2000);
        let t = s
            .with_override("thermal_field.truth_model", "gaussian")
            .unwrap();
        assert_eq!(t.thermal_field.truth_model, UpdraftModel::Gaussian);
        let t = s
            .with_override("thermal_field.thermals[0].zi_m", "1800")
            .unwrap();
        assert_eq!(t.thermal_field.thermals[0].zi_m, 1800.0);
        let t = s.with_override("sensors.latency_ticks", "3").unwrap();
        assert_eq!(t.sensors.figures().latency_ticks, 3);
        assert!(s.with_override("filter.nope", "1").is_err());
        assert!(s.with_override("filter.particles", "0").is_err());
        assert!(
            s.with_override("thermal_field.thermals[3].zi_m", "1")
                .is_err()
        );
    }

    #[test]
    fn turbulence_is_off_by_default_and_its_keys_are_checked() {
        let s = Scenario::default();
        assert!(!s.thermal_field.turbulence.enabled());
        assert!(Scenario::default_toml().contains("[thermal_field.turbulence]"));
        let t = Scenario::from_toml(
            "[thermal_field.turbulence]\nintensity_scale = 0.5\nlength_scale_gain = 2\n",
        )
        .unwrap();
        assert!(t.thermal_field.turbulence.enabled());
        assert_eq!(t.thermal_field.turbulence.length_scale_gain, 2.0);
        let t = s
            .with_override("thermal_field.turbulence.intensity_scale", "1")
            .unwrap();
        assert_eq!(t.thermal_field.turbulence.intensity_scale, 1.0);
        let e = Scenario::from_toml("[thermal_field.turbulence]\nintensity_scale = -1\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("thermal_field.turbulence.intensity_scale must be in [0, 3], got -1"),
            "{e}"
        );
        let e = Scenario::from_toml("[thermal_field.turbulence]\nlength_scale_gain = 0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("thermal_field.turbulence.length_scale_gain must be in [0.01, 100], got 0"),
            "{e}"
        );
        let e = Scenario::from_toml("[thermal_field.turbulence]\nintensity = 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("intensity"), "{e}");
    }

    #[test]
    fn a_bad_draw_key_is_named() {
        let e = Scenario::from_toml("[thermal_field.draw]\nzi_gama_shape = 8\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("zi_gama_shape"), "{e}");
        let e = Scenario::from_toml("[thermal_field.draw]\ndrift_max_mps = 7\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("thermal_field.draw.drift_max_mps must be in [0, 6], got 7"),
            "{e}"
        );
        let e = Scenario::from_toml("[thermal_field.draw]\ngain_tau_min_s = 200\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("thermal_field.draw.gain_tau_min_s must be <= thermal_field.draw.gain_tau_max_s (120), got 200"),
            "{e}"
        );
        let e = Scenario::from_toml("[thermal_field.draw]\ntruth_models = []\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("thermal_field.draw.truth_models"), "{e}");
        let e = Scenario::from_toml("[thermal_field.draw]\ntruth_models = [\"kalman\"]\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("kalman"), "{e}");
        let s = Scenario::from_toml("[thermal_field.draw]\nwstar_gamma_shape = 4\n").unwrap();
        let d = s.thermal_field.draw.unwrap();
        assert_eq!((d.wstar_gamma_shape, d.zi_gamma_shape), (4.0, 8.0));
        // Without a draw the TOML has no trace of one.
        assert!(!Scenario::default_toml().contains("draw"));
    }

    #[test]
    fn sensor_overrides_apply_over_preset() {
        let mut c = SensorConfig {
            preset: SensorPreset::Realistic,
            ..Default::default()
        };
        assert_eq!(c.figures(), SensorFigures::REALISTIC);
        c.airspeed_sigma_mps = Some(0.0);
        assert_eq!(c.figures().airspeed_sigma_mps, 0.0);
        assert_eq!(c.figures().position_sigma_m, 1.5);
    }

    /// `ALL` against the variants clap derives from the enum itself (the feature is on
    /// whenever the workspace is tested together).
    #[cfg(feature = "clap")]
    #[test]
    fn all_lists_every_estimator_kind() {
        use clap::ValueEnum;
        assert_eq!(EstimatorKind::value_variants(), &EstimatorKind::ALL[..]);
    }
}
