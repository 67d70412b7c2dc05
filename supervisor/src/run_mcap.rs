//! `run.mcap`: every channel of a run ([`crate::channels`]) in MCAP, the format ROS 2
//! records in and Foxglove opens, written beside `trajectory.csv` as the run goes (SPEC
//! section 11). Chunked and indexed; a chunk is closed at every flush of the CSV, so a
//! run whose supervisor was killed reads back up to its last flush.
//!
//! It is written on the supervisor's own thread: encoding and writing a cycle costs
//! about half a microsecond, less than handing it to another thread on two cores.

use crate::channels::{Encoder, Level, Topic};
use crate::results::WriteError;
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
        let level = if outcome.starts_with("completed") { Level::Info } else { Level::Warning };
        encoder.command(t_s, level, outcome, &mut |topic, ns, bytes| self.write(topic, ns, bytes));
        encoder.summary(t_s, summary_json, &mut |topic, ns, bytes| self.write(topic, ns, bytes));
        if let Some(Err(e)) = self.out.as_mut().map(|o| o.finish()) {
            self.error.get_or_insert(mcap_error(&self.path, e));
        }
        self.error
    }
}
