//! `run.mcap`: every channel of a run ([`crate::channels`]) in MCAP, the format ROS 2
//! records in and Foxglove opens, written beside `trajectory.csv` as the run goes
//! (docs/architecture.md, "Records, replay, live view"). Chunked and indexed; a chunk is
//! closed at every flush of the CSV, so a run whose supervisor was killed reads back up
//! to its last flush.
//!
//! It is written on the supervisor's own thread: encoding and writing a cycle costs
//! about half a microsecond, less than handing it to another thread on two cores.

use crate::channels::{control_state_time_and_tracking, time_ns, Encoder, Topic};
use crate::input::AppliedInput;
use crate::results::WriteError;
use crate::trajectory::CycleRecord;
use foxglove::schemas::JointStates;
use foxglove::Decode;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

pub const RUN_MCAP: &str = "run.mcap";

/// Like the CSV writer, a write error does not stop the run: the first one is kept,
/// nothing more is written, and [`RunMcap::finish`] returns it.
pub struct RunMcap {
    out: Option<mcap::Writer<BufWriter<std::fs::File>>>,
    path: PathBuf,
    /// The channel id of each [`Topic`], by its index.
    channels: [u16; Topic::ALL.len()],
    sequence: [u32; Topic::ALL.len()],
    error: Option<WriteError>,
}

fn mcap_error(path: &Path, e: mcap::McapError) -> WriteError {
    WriteError::new(path, std::io::Error::other(e.to_string()))
}

impl RunMcap {
    /// Creates `run.mcap` in `dir` with every channel, and writes the scenario's
    /// metadata and the scene's desired path.
    pub fn create(dir: &Path, encoder: &mut Encoder, info: &[(&str, String)]) -> Result<RunMcap, WriteError> {
        let path = dir.join(RUN_MCAP);
        let file = std::fs::File::create(&path).map_err(|e| WriteError::new(&path, e))?;
        let err = |e| mcap_error(&path, e);
        let mut out = mcap::WriteOptions::new()
            .compression(None)
            // CRCs of many small writes were a third of the cost of a message; a reader
            // takes 0 as "not computed".
            .calculate_chunk_crcs(false)
            .calculate_data_section_crc(false)
            // Chunk indexes (in the summary) are what a viewer seeks by; an index entry
            // per message per channel would add 16 bytes to each 60-150 byte message.
            .emit_message_indexes(false)
            .profile("")
            .library(concat!("ccs-supervisor ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(err)?;
        let mut channels = [0u16; Topic::ALL.len()];
        for topic in Topic::ALL {
            let schema_id = match topic.schema() {
                Some(s) => out.add_schema(&s.name, &s.encoding, &s.data).map_err(err)?,
                None => 0,
            };
            channels[topic.index()] = out
                .add_channel(schema_id, topic.name(), &topic.message_encoding(), &BTreeMap::new())
                .map_err(err)?;
        }
        let metadata = info.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
        out.write_metadata(&mcap::records::Metadata { name: "run".into(), metadata }).map_err(err)?;
        let mut m = RunMcap { out: Some(out), path, channels, sequence: [0; Topic::ALL.len()], error: None };
        encoder.start(&mut |topic, ns, bytes| m.write(topic, ns, bytes));
        // The channels reach the file at once: a run killed early still reads back.
        m.flush();
        Ok(m)
    }

    /// One message.
    pub fn write(&mut self, topic: Topic, log_time: u64, bytes: &[u8]) {
        let i = topic.index();
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[i],
            sequence: self.sequence[i],
            log_time,
            publish_time: log_time,
        };
        self.sequence[i] = self.sequence[i].wrapping_add(1);
        if let Some(Err(e)) = self.out.as_mut().map(|o| o.write_to_known_channel(&header, bytes)) {
            self.fail(e);
        }
    }

    /// Closes the current chunk and writes it out: everything so far reads back.
    pub fn flush(&mut self) {
        if let Some(Err(e)) = self.out.as_mut().map(|o| o.flush()) {
            self.fail(e);
        }
    }

    fn fail(&mut self, e: mcap::McapError) {
        self.error.get_or_insert(mcap_error(&self.path, e));
        // Nothing more is written; the summary cannot be trusted either.
        if let Some(mut out) = self.out.take() {
            let _ = out.finish();
        }
    }

    /// Writes the run's last decision and its summary, then the index and footer.
    pub fn finish(
        mut self,
        encoder: &mut Encoder,
        t_s: f64,
        outcome: &str,
        summary_json: &str,
    ) -> Option<WriteError> {
        encoder.end(t_s, outcome, summary_json, &mut |topic, ns, bytes| self.write(topic, ns, bytes));
        if let Some(Err(e)) = self.out.as_mut().map(|o| o.finish()) {
            self.error.get_or_insert(mcap_error(&self.path, e));
        }
        self.error
    }
}

/// Reads the cycles of a `run.mcap`, in order, for replay: each `/joint_states`
/// message with the `/control_state` message of its cycle, which carries the exact sim time
/// and whether the task was tracking. The rest of each [`CycleRecord`] (end-effector,
/// clearance) is left at zero. A file cut short, as a killed supervisor leaves it,
/// reads up to its last complete chunk: `Ok(true)` says the end was missing.
///
/// The file is untrusted input. The mcap crate's reader (0.26) can panic on a damaged
/// chunk (a record longer than its chunk overflows a subtraction; found by the bounded
/// fuzz test in `tests/mcap.rs`): such a panic is caught and is an error like any other.
pub fn read_cycles(bytes: &[u8], links: usize, mut each: impl FnMut(&CycleRecord)) -> Result<bool, String> {
    read_run(bytes, links, |item| {
        if let Recorded::Cycle(r) = item {
            each(r);
        }
    })
}

/// What [`read_run`] hands over, in the file's order.
#[derive(Debug)]
pub enum Recorded<'a> {
    Cycle(&'a CycleRecord),
    /// An accepted outside obstacle input (`/obstacle_input`): it comes before the row
    /// of the first cycle whose set holds it.
    Input(AppliedInput),
}

/// [`read_cycles`], with the outside obstacle inputs between the cycles.
pub fn read_run(bytes: &[u8], links: usize, mut each: impl FnMut(Recorded<'_>)) -> Result<bool, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read_run_unguarded(bytes, links, &mut each)))
        .unwrap_or_else(|_| Err("damaged: the MCAP reader gave up on it".into()))
}

fn read_run_unguarded(
    bytes: &[u8],
    links: usize,
    each: &mut impl FnMut(Recorded<'_>),
) -> Result<bool, String> {
    let stream = mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
        .map_err(|e| e.to_string())?;
    let mut pending: Option<(u64, CycleRecord)> = None;
    let mut cycles = 0u64;
    for m in stream {
        let Ok(m) = m else { return Ok(true) };
        match m.channel.topic.as_str() {
            "/joint_states" => {
                let js = JointStates::decode(&m.data[..])
                    .map_err(|e| format!("cycle {cycles}: /joint_states does not decode: {e}"))?;
                if js.joints.len() != links {
                    return Err(format!("cycle {cycles}: {} joints in a {links}-link run", js.joints.len()));
                }
                // Only time and joints are read back (a replay recomputes the rest): the
                // dimensions do not matter.
                let mut r = CycleRecord::empty(links, 2);
                for (i, j) in js.joints.iter().enumerate() {
                    let missing =
                        || format!("cycle {cycles}: joint {} has no position, velocity or effort", i + 1);
                    r.theta[i] = j.position.ok_or_else(missing)?;
                    r.theta_dot[i] = j.velocity.ok_or_else(missing)?;
                    r.tau[i] = j.effort.ok_or_else(missing)?;
                }
                pending = Some((m.log_time, r));
            }
            "/control_state" => {
                let Some((at, mut r)) = pending.take().filter(|(at, _)| *at == m.log_time) else {
                    return Err(format!("cycle {cycles}: a /control_state message without its joint state"));
                };
                let (t, tracking) = control_state_time_and_tracking(&m.data)
                    .ok_or_else(|| format!("cycle {cycles}: /control_state does not decode"))?;
                if time_ns(t) != at {
                    return Err(format!("cycle {cycles}: /control_state says t = {t} s, stamped {at} ns"));
                }
                r.t = t;
                r.tracking = tracking;
                each(Recorded::Cycle(&r));
                cycles += 1;
            }
            "/obstacle_input" => {
                let input = serde_json::from_slice(&m.data)
                    .map_err(|e| format!("after cycle {cycles}: /obstacle_input does not decode: {e}"))?;
                each(Recorded::Input(input));
            }
            _ => {}
        }
    }
    Ok(false)
}
