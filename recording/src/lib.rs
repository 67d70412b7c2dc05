//! The record of a run, for either kind of arm and every mode: one row per cycle
//! streamed to `trajectory.csv` ([`trajectory`], [`record`]) and `run.mcap`
//! ([`run_mcap`], its channels in [`channels`]), offered to the live view ([`live`]),
//! the latency histograms ([`latency`]) and the results: `run.json`, `summary.json`
//! and how a dead run's summary is rebuilt ([`results`]).
//!
//! Also the vocabulary those files speak, which the supervisor fills in: why a run
//! stopped ([`abort`]), what the host did ([`host`]), what the outside input brought
//! ([`input`]), the timeliness of the torques ([`timeliness`]) and the equality and
//! limit figures ([`constraint_stats`]). Nothing here decides anything about a run.

pub mod abort;
pub mod channels;
pub mod constraint_stats;
pub mod host;
pub mod input;
pub mod latency;
pub mod live;
pub mod record;
pub mod results;
pub mod run_mcap;
pub mod timeliness;
pub mod trajectory;
