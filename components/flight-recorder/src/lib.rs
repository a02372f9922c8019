//! The flight log: every topic to MCAP, the reader for it, and its plots.
//!
//! - [`writer`]: the recorder's core, [`FlightLogWriter`] over any `Write + Seek`; one
//!   JSON channel per topic with its JSON schema, sequence accounting, loss counts in
//!   the file. No IPC and no clock: the flight-recorder process wraps it.
//! - [`reader`]: [`FlightLog::open`], tolerant of truncated and foreign files.
//! - [`export`]: a topic as CSV or JSON lines.
//! - [`plot`]: PNG and SVG figures (map, time series, generic line plots) with an
//!   embedded font, no system libraries.
//! - [`synthetic`]: a small synthetic run to test the tools without the simulator.

pub mod export;
pub mod plot;
pub mod reader;
pub mod record;
pub mod synthetic;
pub mod writer;

pub use reader::{ChannelInfo, DecodeError, FlightLog, LogError, RawMessage, Stamped, TopicRead};
pub use record::{ParticleCloud, Recordable, topic_schemas};
pub use writer::{
    FlightLogWriter, LossCounts, LossReport, RecorderError, RunMetadata, SeqVerdict,
    SequenceTracker, WriteOutcome,
};
