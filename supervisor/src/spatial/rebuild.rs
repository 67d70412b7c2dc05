//! `supervisor report DIR` of a spatial run: its pictures drawn again, its lost summary
//! rebuilt.

use super::{
    io, summary_json, Pictures, SpatialOutcome, SpatialRow, SpatialRunError, SpatialStartError, SpatialTally,
};
use crate::safety::SafetyMonitor;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::{with_links, Joints};
use std::fs::File;
use std::path::{Path, PathBuf};

/// What `supervisor report DIR` did with a spatial run.
#[derive(Debug)]
pub struct SpatialReport {
    /// The pictures drawn.
    pub written: Vec<PathBuf>,
    /// `summary.json` was missing (the supervisor died) and was rebuilt from the rows
    /// of the file: how many, and whether a last line cut short was left out.
    pub rebuilt: Option<crate::results::CsvScan>,
}

/// `supervisor report DIR` of a spatial run: its pictures drawn again from its
/// `trajectory.csv` and `scenario.toml` (the same as the run drew: the file holds every
/// angle bit for bit), and its `summary.json`, if the supervisor died before writing
/// it, rebuilt from the rows and `run.json` as a planar run's is (`supervisor died`).
pub fn report(dir: &Path) -> Result<SpatialReport, SpatialStartError> {
    let s = SpatialScenario::load(&dir.join(crate::results::SCENARIO_TOML))?;
    with_links!(s.joints(), N => report_n::<N>(&s, dir))
        .unwrap_or(Err(SpatialRunError::Joints(s.joints()).into()))
}

fn report_n<const N: usize>(s: &SpatialScenario, dir: &Path) -> Result<SpatialReport, SpatialStartError> {
    let mut monitor =
        SafetyMonitor::<N, 3, SpatialArm<N>>::of_spatial(s).ok_or(SpatialRunError::Joints(N))?;
    let (mut tally, mut pictures) = (SpatialTally::new(s), Pictures::new(s));
    let path = dir.join(crate::results::TRAJECTORY_CSV);
    let file = File::open(&path).map_err(io("reading", &path))?;
    let mut wrong = None;
    let scan = crate::results::read_trajectory(std::io::BufReader::new(file), |r| {
        if r.links != N || r.dims != 3 {
            wrong.get_or_insert((r.links, r.dims));
            return;
        }
        let (q, qd) =
            (Joints::<N>::from_column_slice(r.theta()), Joints::<N>::from_column_slice(r.theta_dot()));
        // The equality values and limit margins are the angles' alone; what the
        // obstacles made of them (active count, clearance) is in the row.
        let seen = monitor.observe(r.t, &q, &qd, &[]);
        let row = SpatialRow {
            t: r.t,
            q: q.as_slice(),
            qd: qd.as_slice(),
            tau: r.tau(),
            x: r.x,
            x_d: r.x_d,
            active: r.active,
            min_clearance: r.min_clearance,
            min_clearance_link: if r.min_clearance.is_finite() { r.min_clearance_link + 1 } else { 0 },
            tracking: r.tracking,
            points: &[],
            link_clearance: &[],
            obstacles: &[],
            latency: None,
            seen: &seen,
        };
        tally.add(&row);
        pictures.row(&row);
    })
    .map_err(|e| SpatialStartError::Rows(format!("{}: {e}", path.display())))?;
    if let Some((links, dims)) = wrong {
        let what =
            format!("{}: rows of {links} joints in {dims} dimensions in a run of {N} in 3", path.display());
        return Err(SpatialStartError::Rows(what));
    }
    let written = pictures.draw(s, dir)?;
    let summary = dir.join(crate::results::SUMMARY_JSON);
    if summary.exists() {
        return Ok(SpatialReport { written, rebuilt: None });
    }
    let info = crate::results::RunInfo::read(dir)?;
    let outcome = tally.outcome(false, None);
    let json = died_summary_json(s, &outcome, &info);
    std::fs::write(&summary, json).map_err(io("writing", &summary))?;
    Ok(SpatialReport { written, rebuilt: Some(scan) })
}

/// summary.json of a run whose supervisor died: what its rows say, how it ran from
/// `run.json`, aborted for `supervisor died` at its last row, as a planar one's.
fn died_summary_json(s: &SpatialScenario, o: &SpatialOutcome, info: &crate::results::RunInfo) -> String {
    let mut value: serde_json::Value = serde_json::from_str(&summary_json(s, o, None)).unwrap_or_default();
    if let Some(map) = value.as_object_mut() {
        let last_t = (o.cycles > 0).then(|| (o.cycles - 1) as f64 * s.period_s);
        map.insert("mode".into(), info.mode.clone().into());
        map.insert("wait".into(), info.wait.clone().into());
        map.insert("driver".into(), info.driver.clone().into());
        map.insert("run_id".into(), info.run_id.clone().into());
        map.insert("aborted".into(), true.into());
        map.insert("abort_reason".into(), crate::results::SUPERVISOR_DIED.into());
        map.insert("abort_time_s".into(), last_t.into());
        // Not in the rows: a three-process run's timing went with its supervisor.
        for key in ["deadline_misses", "overruns", "latency_us"] {
            map.insert(key.into(), serde_json::Value::Null);
        }
    }
    let mut text = serde_json::to_string_pretty(&value).unwrap_or_default();
    text.push('\n');
    text
}
