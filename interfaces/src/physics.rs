//! Physical constants the scenario's checks and defaults need, defined here (the
//! lowest crate) so that `updraft-models`, which depends on this crate, re-exports them
//! instead of defining its own: one definition, no dependency cycle.

/// Standard gravity `g` (m/s²; the CGPM 1901 conventional value).
pub const G_MPS2: f64 = 9.80665;

/// The slowest airspeed flown, as a multiple of the stall speed: the scenario's
/// airspeeds, the plant's airspeed demand and the polar's optimum speeds keep it.
pub const STALL_SPEED_MARGIN: f64 = 1.1;

/// Wind speed above which thermals are disrupted (m/s; Allen 2006's Mojave desert
/// statistics): a scenario's wind must not exceed it.
pub const DISRUPTIVE_WIND_MPS: f64 = 12.87;

/// Mean convective velocity scale `w*` of Allen's Mojave statistics (m/s; Allen 2006):
/// the default thermal's and the filter prior's.
pub const WSTAR_MEAN_MPS: f64 = 2.56;

/// Mean mixing-layer thickness `zi` of Allen's Mojave statistics (m; Allen 2006): the
/// default thermal's and the filter prior's.
pub const ZI_MEAN_M: f64 = 1401.0;

/// Thermal drift speed cap (m/s; Allen 2006): a thermal moves with the wind up to this.
pub const MAX_DRIFT_SPEED_MPS: f64 = 6.0;
