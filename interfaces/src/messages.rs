//! Payload types of every topic. Each starts with the same [`Header`].

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The most thermals a scenario (and so [`PlantTruth`]) can hold.
pub const MAX_THERMALS: usize = 4;

/// Number of states of a thermal hypothesis: `[xT, yT, uT, vT, zi, w*]`.
pub const THERMAL_STATES: usize = 6;

/// Common header of every payload.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.Header.v1")]
#[repr(C)]
pub struct Header {
    /// Simulation time of the data, ns since scenario start.
    pub sim_time_ns: u64,
    /// Plant tick the data belongs to (0-based).
    pub tick: u64,
    /// The publisher's own sequence number on this topic, 0-based, +1 per message;
    /// a gap is a lost message.
    pub seq: u64,
}

impl Header {
    /// Sim time in seconds.
    pub fn sim_time_s(&self) -> f64 {
        self.sim_time_ns as f64 * 1e-9
    }
}

/// Gives access to the [`Header`] of any payload.
pub trait HasHeader {
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! impl_has_header {
    ($($t:ty),*) => {$(
        impl HasHeader for $t {
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        }
    )*};
}

/// True state of one thermal, as the simulated world holds it.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.ThermalTruth.v1")]
#[repr(C)]
pub struct ThermalTruth {
    /// Centre north, m.
    pub x_m: f64,
    /// Centre east, m.
    pub y_m: f64,
    /// Drift velocity north, m/s.
    pub u_mps: f64,
    /// Drift velocity east, m/s.
    pub v_mps: f64,
    /// Mixing-layer thickness, m.
    pub zi_m: f64,
    /// Convective velocity scale, m/s.
    pub wstar_mps: f64,
    /// Gauss–Markov strength gain applied to the updraft (1 = nominal).
    pub strength_gain: f64,
    /// Radius gain applied to r2 (1 = nominal).
    pub radius_gain: f64,
    /// Outer radius r2 at the aircraft's height, m.
    pub r2_m: f64,
    /// Centre updraft wc at the aircraft's height, m/s (positive up).
    pub wc_mps: f64,
}

/// The plant's true state, every plant tick (ground truth; never used by the estimator).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.PlantTruth.v2")]
#[repr(C)]
pub struct PlantTruth {
    pub header: Header,
    /// Aircraft position, NED, m.
    pub position_ned_m: [f64; 3],
    /// Aircraft ground velocity, NED, m/s.
    pub velocity_ned_mps: [f64; 3],
    /// Air-relative speed Va, m/s.
    pub airspeed_mps: f64,
    /// Air-relative flight-path angle γa, rad, positive climbing through the air mass.
    pub gamma_air_rad: f64,
    /// Angle of attack α = θ − γa, rad.
    pub alpha_rad: f64,
    /// Bank angle φ, rad, positive right wing down.
    pub roll_rad: f64,
    /// Pitch angle θ, rad.
    pub pitch_rad: f64,
    /// Heading ψ (air-relative course), rad from north, clockwise.
    pub yaw_rad: f64,
    /// Body rates p, q, r, rad/s.
    pub body_rates_radps: [f64; 3],
    /// Specific force along body x (the accelerometer's x reading), m/s².
    pub body_x_accel_mps2: f64,
    /// True airspeed rate dVa/dt, m/s².
    pub airspeed_rate_mps2: f64,
    /// Propulsion power P, W.
    pub power_w: f64,
    /// Aerodynamic drag D, N.
    pub drag_n: f64,
    /// Aircraft mass m, kg.
    pub mass_kg: f64,
    /// Total energy E = −m g z + ½ m Va², J.
    pub total_energy_j: f64,
    /// Air velocity at the aircraft, NED, m/s: the constant wind, the thermal field's
    /// updraft w and the turbulent gust together (the total vertical air speed, up, is
    /// `-wind_ned_mps[2]`).
    pub wind_ned_mps: [f64; 3],
    /// The turbulent gust part of `wind_ned_mps`, NED, m/s (zeros without turbulence;
    /// the thermal field's updraft alone is `-(wind_ned_mps[2] - gust_ned_mps[2])`).
    pub gust_ned_mps: [f64; 3],
    /// Gradient of the updraft at the aircraft: [dw/dx, dw/dy, dw/dh], 1/s.
    pub updraft_gradient_per_s: [f64; 3],
    /// The observation model h(x, y, p) evaluated on the true state, W: what an ideal
    /// Ėa measurement would read.
    pub expected_energy_rate_w: f64,
    /// Index of the thermal nearest to the aircraft.
    pub nearest_thermal: u32,
    /// Number of valid entries in `thermals`.
    pub thermal_count: u32,
    /// True thermals; entries at `thermal_count..` are zero.
    pub thermals: [ThermalTruth; MAX_THERMALS],
}

/// The autopilot's pose estimate: the paper's 12-vector
/// `[x, y, z, ẋ, ẏ, ż, φ, θ, ψ, p, q, r]`.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.NavState.v1")]
#[repr(C)]
pub struct NavState {
    pub header: Header,
    /// Position, NED, m.
    pub position_ned_m: [f64; 3],
    /// Ground velocity, NED, m/s.
    pub velocity_ned_mps: [f64; 3],
    /// Euler angles [roll φ, pitch θ, yaw ψ], rad.
    pub euler_rad: [f64; 3],
    /// Body rates [p, q, r], rad/s.
    pub body_rates_radps: [f64; 3],
}

/// Air data and propulsion as the flight computer sees them.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.AirData.v1")]
#[repr(C)]
pub struct AirData {
    pub header: Header,
    /// Air-relative speed Va, m/s.
    pub airspeed_mps: f64,
    /// Angle of attack α, rad.
    pub alpha_rad: f64,
    /// Accelerometer reading along body x, m/s².
    pub body_x_accel_mps2: f64,
    /// Propulsion power P, W.
    pub power_w: f64,
    /// Drag D from the on-board drag model, N.
    pub drag_n: f64,
}

/// The measurement: the air-mass energy rate Ėa and its parts (MODEL.md,
/// "Aircraft energy"): `Ėa = m Va dVa/dt − m g ż − P + Va D`.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.EnergyRate.v1")]
#[repr(C)]
pub struct EnergyRate {
    pub header: Header,
    /// Ėa, W.
    pub energy_rate_w: f64,
    /// m Va dVa/dt, W.
    pub kinetic_w: f64,
    /// −m g ż, W.
    pub potential_w: f64,
    /// Propulsion power P, W.
    pub power_w: f64,
    /// Va D, W.
    pub drag_power_w: f64,
    /// Airspeed used, m/s.
    pub airspeed_mps: f64,
    /// Netto climb rate Ėa / (m g), m/s: the air mass's vertical speed.
    pub netto_mps: f64,
    /// Sim time of the inputs this was computed from, ns (differs from
    /// `header.sim_time_ns` when the sensors are late).
    pub source_time_ns: u64,
    /// Inputs rejected so far (NaN, stale, out of range).
    pub rejected_inputs: u64,
}

/// Estimator kinds, as carried in [`ThermalEstimate::estimator`]: the codes of
/// [`crate::EstimatorKind`].
pub mod estimator_code {
    use crate::EstimatorKind;
    pub const PF: u32 = EstimatorKind::Pf.code();
    pub const APF: u32 = EstimatorKind::Apf.code();
    pub const RPF: u32 = EstimatorKind::Rpf.code();
    pub const RAPF: u32 = EstimatorKind::Rapf.code();
    /// ArduSoar-style soaring EKF baseline.
    pub const EKF: u32 = EstimatorKind::Ekf.code();
    /// XCSoar-style lift-weighted centroid baseline.
    pub const CENTROID: u32 = EstimatorKind::Centroid.code();
    /// Strongest-lift-of-the-last-minute baseline.
    pub const PEAK: u32 = EstimatorKind::Peak.code();
    /// ArduSoar as ArduPilot wires it.
    pub const ARDUSOAR: u32 = EstimatorKind::Ardusoar.code();
}

/// The estimator's belief after an update.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.ThermalEstimate.v1")]
#[repr(C)]
pub struct ThermalEstimate {
    pub header: Header,
    /// Estimator kind: the code of its [`crate::EstimatorKind`].
    pub estimator: u32,
    /// Number of particles (0 for non-particle estimators).
    pub particle_count: u32,
    /// Weighted mean of `[xT_m, yT_m, uT_mps, vT_mps, zi_m, wstar_mps]`.
    pub state_mean: [f64; 6],
    /// Weighted covariance of the same 6 states, row-major.
    pub state_cov: [[f64; 6]; 6],
    /// Outer radius r2 of the estimated thermal at the aircraft's height, m.
    pub r2_m: f64,
    /// Centre updraft wc of the estimated thermal at the aircraft's height, m/s.
    pub wc_mps: f64,
    /// Strength m g wc, W.
    pub strength_w: f64,
    /// Strength as a climb rate, m/s (= wc).
    pub strength_mps: f64,
    /// Ėa predicted at the aircraft by the weighted particles, W.
    pub predicted_energy_rate_w: f64,
    /// The Ėa measurement of the update, W.
    pub measured_energy_rate_w: f64,
    /// Effective sample size 1/Σw², before resampling.
    pub effective_sample_size: f64,
    /// Fraction of particles replaced by newly generated ones in this update.
    pub injected_fraction: f64,
    /// Trust in the estimate, 0..1 (see the estimator's docs).
    pub trust: f64,
    /// Whether the estimator considers itself locked on a thermal.
    pub locked: bool,
    /// Wall time the update took, µs (not deterministic; excluded from comparisons).
    pub update_time_us: f64,
    /// Measurements folded into this update.
    pub measurements_used: u32,
    /// Measurements rejected so far (NaN, Inf, out of range).
    pub rejected_measurements: u64,
    /// Times the weights collapsed (all zero/underflow) and were recovered.
    pub weight_recoveries: u64,
    /// Times the covariance was not positive definite and the fallback was used.
    pub covariance_fallbacks: u64,
}

/// One particle, an element of the particle-cloud slice topic.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.Particle.v1")]
#[repr(C)]
pub struct Particle {
    pub x_m: f64,
    pub y_m: f64,
    pub u_mps: f64,
    pub v_mps: f64,
    pub zi_m: f64,
    pub wstar_mps: f64,
    /// Normalised weight.
    pub weight: f64,
}

/// Header of a particle-cloud message (the iceoryx2 user header of the slice topic).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.ParticleCloudHeader.v1")]
#[repr(C)]
pub struct ParticleCloudHeader {
    pub header: Header,
    /// Particles in the filter (the cloud may be decimated).
    pub total_particles: u32,
    /// Particles in this message.
    pub count: u32,
}

/// Guidance modes, as carried in [`GuidanceCommand::mode`].
pub mod guidance_code {
    pub const RANDOM_PASSES: u32 = 0;
    pub const CENTRING: u32 = 1;
    /// The soaring state machine (`guidance.mode = "soar"`); its state is
    /// [`super::GuidanceCommand::state`].
    pub const SOAR: u32 = 2;
}

/// States of the soaring state machine, as carried in [`super::GuidanceCommand::state`].
pub mod soar_state {
    /// Not the soaring state machine (the paper's modes).
    pub const NONE: u32 = 0;
    /// Cruising a search pattern over the region under motor.
    pub const SEARCH: u32 = 1;
    /// Lift above the trigger threshold, not yet for the trigger's time.
    pub const DETECT: u32 = 2;
    /// Passes through a grid on the estimate until its trust is high.
    pub const IDENTIFY: u32 = 3;
    /// Orbiting the estimate.
    pub const CENTRE: u32 = 4;
    /// Flying away from the thermal just left, back to search after.
    pub const LEAVE: u32 = 5;
    /// The state's name (`"?"` for an unknown code).
    pub fn name(code: u32) -> &'static str {
        match code {
            NONE => "none",
            SEARCH => "search",
            DETECT => "detect",
            IDENTIFY => "identify",
            CENTRE => "centre",
            LEAVE => "leave",
            _ => "?",
        }
    }
}

/// Why the soaring state machine made its last transition, as carried in
/// [`super::GuidanceCommand::reason`].
pub mod soar_reason {
    /// No transition yet (or not the soaring state machine).
    pub const NONE: u32 = 0;
    /// The flight started: search.
    pub const START: u32 = 1;
    /// The filtered netto rose above the trigger threshold: detect.
    pub const LIFT_RISING: u32 = 2;
    /// The netto fell back below the threshold before the trigger's time: search.
    pub const LIFT_LOST: u32 = 3;
    /// The lift trigger fired (threshold held for its time): identify.
    pub const LIFT_TRIGGER: u32 = 4;
    /// The estimate's trust reached `guidance.trust_enter`: centre.
    pub const TRUST_REACHED: u32 = 5;
    /// Trust below `guidance.trust_exit` for `soar.exit_low_trust_s`: leave.
    pub const TRUST_LOST: u32 = 6;
    /// The climb rate over `soar.exit_climb_window_s` fell below `soar.exit_climb_mps`.
    pub const WEAK_CLIMB: u32 = 7;
    /// The height reached `soar.ceiling_m`.
    pub const CEILING: u32 = 8;
    /// Centring lasted `soar.centre_time_limit_s`.
    pub const TIME_LIMIT: u32 = 9;
    /// Identify lasted `soar.identify_timeout_s` without trust.
    pub const IDENTIFY_TIMEOUT: u32 = 10;
    /// No estimate for `soar.estimator_timeout_s`: back to search (the fallback).
    pub const ESTIMATOR_SILENT: u32 = 11;
    /// The thermal left is far enough behind: search.
    pub const CLEAR_OF_THERMAL: u32 = 12;
    /// The thermal drifted to the region's margin (`soar.region_margin_m`): leave.
    pub const REGION_EDGE: u32 = 13;
    /// ArduSoar's rules: the estimate's climb at the loiter radius, less the turn's
    /// sink, fell below `soar.trigger_mps` (ArduPilot's "thermal weak").
    pub const THERMAL_WEAK: u32 = 14;
    /// ArduSoar's rules: below the height the loiter began at, or the smoothed climb
    /// below zero (ArduPilot's "not climbing").
    pub const ALT_LOST: u32 = 15;
    /// The reason's name (`"?"` for an unknown code).
    pub fn name(code: u32) -> &'static str {
        match code {
            NONE => "none",
            START => "start",
            LIFT_RISING => "lift-rising",
            LIFT_LOST => "lift-lost",
            LIFT_TRIGGER => "lift-trigger",
            TRUST_REACHED => "trust-reached",
            TRUST_LOST => "trust-lost",
            WEAK_CLIMB => "weak-climb",
            CEILING => "ceiling",
            TIME_LIMIT => "time-limit",
            IDENTIFY_TIMEOUT => "identify-timeout",
            ESTIMATOR_SILENT => "estimator-silent",
            CLEAR_OF_THERMAL => "clear-of-thermal",
            REGION_EDGE => "region-edge",
            THERMAL_WEAK => "thermal-weak",
            ALT_LOST => "alt-lost",
            _ => "?",
        }
    }
}

/// What guidance asks of the autopilot.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.GuidanceCommand.v2")]
#[repr(C)]
pub struct GuidanceCommand {
    pub header: Header,
    /// Active mode, see [`guidance_code`] (0 random passes, 1 centring).
    pub mode: u32,
    /// Commanded bank angle φ, rad, positive right.
    pub bank_cmd_rad: f64,
    /// Commanded airspeed, m/s.
    pub airspeed_cmd_mps: f64,
    /// Current waypoint or orbit centre, north/east, m.
    pub target_ne_m: [f64; 2],
    /// Orbit radius in centring, m (0 otherwise).
    pub orbit_radius_m: f64,
    /// State of the soaring state machine, see [`soar_state`] (0 in the paper's modes).
    pub state: u32,
    /// Why the state machine made its last transition, see [`soar_reason`].
    pub reason: u32,
    /// Sim time of the last transition, ns.
    pub state_since_ns: u64,
    /// Thermals remembered (left, and not revisited yet).
    pub remembered_thermals: u32,
    /// Whether guidance has fallen back because the estimator is silent (no estimate
    /// for `guidance.soar.estimator_timeout_s`); its `Health` is then degraded.
    pub estimator_silent: bool,
}

/// Component identities, as carried in [`Health::component`].
pub mod component_code {
    pub const SIM_PLANT: u32 = 0;
    pub const SENSOR_BRIDGE: u32 = 1;
    pub const ENERGY_ESTIMATOR: u32 = 2;
    pub const THERMAL_ESTIMATOR: u32 = 3;
    pub const SOARING_GUIDANCE: u32 = 4;
    pub const FLIGHT_RECORDER: u32 = 5;
    /// The MAVLink bridge process (its Health and acks carry the codes of the roles it
    /// stands in for: sensor-bridge, and sim-plant with a live autopilot).
    pub const MAVLINK_BRIDGE: u32 = 6;
    /// A logged flight replayed in place of the plant and the sensor bridge (its Health
    /// and acks carry the codes of those roles).
    pub const LOG_REPLAY: u32 = 7;
}

/// A component's health, once per second of sim time.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.Health.v2")]
#[repr(C)]
pub struct Health {
    pub header: Header,
    /// Which component, see [`component_code`].
    pub component: u32,
    /// 0 starting, 1 running, 2 degraded, 3 stopping.
    pub state: u32,
    /// Ticks handled so far.
    pub ticks_handled: u64,
    /// Inputs rejected (invalid values).
    pub rejected_inputs: u64,
    /// Inputs that arrived after their deadline (realtime clock).
    pub late_inputs: u64,
    /// Inputs that never arrived by their deadline.
    pub missing_inputs: u64,
    /// Of the rejected inputs, those refused for their time stamp.
    #[serde(default)]
    pub clock_refusals: u64,
    /// Of the rejected inputs, those refused as implausible (a jump, a position the
    /// velocity does not explain).
    #[serde(default)]
    pub implausible_inputs: u64,
    /// Faults this component injected (`[faults]`): sensor messages altered or
    /// dropped, hangs, estimator restarts.
    #[serde(default)]
    pub faults_injected: u64,
    /// Times the estimator started afresh (after a gap or an injected restart).
    #[serde(default)]
    pub restarts: u64,
}

impl_has_header!(
    PlantTruth,
    NavState,
    AirData,
    EnergyRate,
    ThermalEstimate,
    ParticleCloudHeader,
    GuidanceCommand,
    Health
);

/// Bits of [`TickAck::flags`].
pub mod ack_flags {
    /// The plant's last word: every component has handled the last tick (or the run
    /// was stopped); everyone may now exit. Its `header.tick` is one past the last tick.
    pub const FINAL: u32 = 1;
    /// A restarted process's first word (`faults.kind = "restart"`): its ack of the
    /// last tick its crashed predecessor was down for (so an ack like any other); it
    /// handles the ticks after it. The plant starts the next tick only once it came.
    pub const REJOIN: u32 = 2;
    /// Values of [`super::TickAck::end_reason`] in the final ack.
    pub const END_STOPPED: u32 = 0;
    pub const END_DURATION_REACHED: u32 = 1;
    pub const END_GROUND_CONTACT: u32 = 2;
    pub const END_LEFT_REGION: u32 = 3;
}

/// Lockstep control (topics [`crate::topics::tick_ack_topic`]): a component's
/// acknowledgement that it has handled one plant tick, published after everything it
/// published for that tick. Not recorded to MCAP: it is the bench's clock, not data.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("updraft.TickAck.v1")]
#[repr(C)]
pub struct TickAck {
    /// Sim time and number of the tick handled; `seq` is this ack stream's own.
    pub header: Header,
    /// Which component, see [`component_code`].
    pub component: u32,
    /// See [`ack_flags`].
    pub flags: u32,
    /// Messages published while handling the tick, per topic, so a consumer takes
    /// exactly those.
    pub published: crate::TopicCounts,
    /// Wall-clock time of the acknowledgement, ns since the Unix epoch (not
    /// deterministic; for latency figures only).
    pub wall_time_ns: u64,
    /// Plant, realtime clock: how late the tick started against its wall-clock
    /// schedule, ns (0 in lockstep).
    pub start_lateness_ns: u64,
    /// Plant, realtime clock: 1 if every component had handled the tick the plant
    /// needed (k − d) when tick k started and the start was less than 1 ms late.
    pub on_time: u32,
    /// The plant's final ack: why the run ended, see [`ack_flags`] `END_*`.
    pub end_reason: u32,
}

impl_has_header!(TickAck);

impl TickAck {
    /// The plant's final ack (its stream's last word): the run ended at tick `tick`
    /// (sim time `sim_time_ns`) for `end_reason` ([`ack_flags`] `END_*`).
    pub fn final_ack(sim_time_ns: u64, tick: u64, end_reason: u32) -> Self {
        Self {
            header: Header {
                sim_time_ns,
                tick,
                seq: 0,
            },
            flags: ack_flags::FINAL,
            end_reason,
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_are_versioned_and_distinct() {
        let names = unsafe {
            [
                <PlantTruth as ZeroCopySend>::type_name(),
                <NavState as ZeroCopySend>::type_name(),
                <AirData as ZeroCopySend>::type_name(),
                <EnergyRate as ZeroCopySend>::type_name(),
                <ThermalEstimate as ZeroCopySend>::type_name(),
                <Particle as ZeroCopySend>::type_name(),
                <ParticleCloudHeader as ZeroCopySend>::type_name(),
                <GuidanceCommand as ZeroCopySend>::type_name(),
                <Health as ZeroCopySend>::type_name(),
            ]
        };
        for (i, n) in names.iter().enumerate() {
            assert!(n.starts_with("updraft.") && n.contains(".v"), "{n}");
            for m in &names[i + 1..] {
                assert_ne!(n, m);
            }
        }
    }

    #[test]
    fn payloads_round_trip_through_json() {
        let mut t = PlantTruth::default();
        t.header.seq = 7;
        t.thermals[1].zi_m = 1401.0;
        let j = serde_json::to_string(&t).unwrap();
        let back: PlantTruth = serde_json::from_str(&j).unwrap();
        assert_eq!(t, back);
        let mut e = ThermalEstimate::default();
        e.state_cov[5][4] = 2.5;
        e.locked = true;
        let back: ThermalEstimate =
            serde_json::from_str(&serde_json::to_string(&e).unwrap()).unwrap();
        assert_eq!(e, back);
    }

    #[test]
    fn schemas_name_every_field() {
        let s = serde_json::to_value(schemars::schema_for!(ThermalEstimate)).unwrap();
        let props = s["properties"].as_object().unwrap();
        for key in ["header", "state_mean", "state_cov", "trust", "locked"] {
            assert!(props.contains_key(key), "{key} missing from schema");
        }
    }
}
