//! The estimator contract: what every thermal estimator implements, so that the
//! in-process pipeline, the bench's estimator process, the campaign and the benchmark
//! host any of them (the paper's four particle filters and the baselines alike).

use crate::{EnergyRate, NavState, Particle, ThermalEstimate};

/// A thermal estimator: fed the `EnergyRate` of every plant tick with the `NavState` it
/// was computed from, it returns a [`ThermalEstimate`] whenever it has updated.
///
/// Implementations are plain, seeded, deterministic structs (no IPC, files or clocks;
/// the update's wall time in [`ThermalEstimate::update_time_us`] is the one exception).
/// Bad input (NaN, Inf, out of range) is counted in
/// [`rejected_measurements`](Self::rejected_measurements) and never reaches the state.
pub trait ThermalEstimator: Send + std::fmt::Debug {
    /// Folds one measurement in; the estimate when an update was made.
    fn handle(&mut self, energy: &EnergyRate, nav: &NavState) -> Option<ThermalEstimate>;
    /// Measurements refused so far.
    fn rejected_measurements(&self) -> u64;
    /// Particles held (0 for an estimator without particles).
    fn particle_count(&self) -> usize {
        0
    }
    /// Up to `max` particles of the current belief into `out` (cleared first; left
    /// empty by an estimator without particles).
    fn cloud(&self, _max: usize, out: &mut Vec<Particle>) {
        out.clear();
    }
    /// Told, right after a restart on the lift trigger, the trigger's filtered netto
    /// climb rate (m/s); an estimator that starts from it (ArduSoar) keeps it.
    fn on_lift_trigger(&mut self, _filtered_netto_mps: f64) {}
}
