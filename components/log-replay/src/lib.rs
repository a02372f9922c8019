//! Real flights: an IGC log replayed through the project's estimators, and scored
//! against where the glider circled.
//!
//! - [`igc`]: the parser (bounded, never panics; bad lines are counted by reason);
//! - [`frame`]: the local tangent plane on the WGS-84 ellipsoid, and back;
//! - [`polar`]: named glider polars and the scenario's airframe, with bank;
//! - [`replay`]: the core that turns fixes into `NavState` + `AirData` (the place of
//!   the plant and the sensor bridge), so the energy estimator yields the netto;
//! - [`run`]: the replay through the energy estimator and an estimator in one process,
//!   the MCAP log, its georeference;
//! - [`circling`]: circling phases and turn centres, the flight's own reference;
//! - [`score`]: predictive distances against the next turn and the persistence
//!   baseline, time to lock, reference-thermal CSVs;
//! - [`thermals`]: the thermals an estimator found (episodes of lock);
//! - [`logs`]: what `updraft log summary` and `log export` add for a replayed flight.

pub mod circling;
pub mod frame;
pub mod igc;
pub mod logs;
pub mod polar;
pub mod replay;
pub mod run;
pub mod score;
pub mod thermals;

use circling::TrackPoint;
use updraft_interfaces::NavState;

/// The track of navigation messages (sim time, north, east, height).
pub fn track_of(navs: &[NavState]) -> Vec<TrackPoint> {
    navs.iter()
        .map(|n| TrackPoint {
            t_s: n.header.sim_time_s(),
            north_m: n.position_ned_m[0],
            east_m: n.position_ned_m[1],
            h_m: -n.position_ned_m[2],
        })
        .collect()
}
