//! Pictures of a run (docs/architecture.md, "Results of a run"), drawn from its results
//! directory alone (`scenario.toml`, `trajectory.csv`, `summary.json`, `latency/*.hgrm`),
//! so a finished run can be redrawn at any time: `supervisor report DIR`.
//!
//! - `configurations.svg`: the arm every N cycles, light to dark, obstacles filled, SOIs
//!   dashed, the desired path (the paper's Figures 4a-7a);
//! - `tracking.svg`: the end-effector coordinate, or the path radius for a circular
//!   path, against its desired value (Figures 4b-7b);
//! - `safety.svg`: clearance per link and the active-constraint count over time;
//! - `latency.svg`: percentile distributions of the recorded histograms;
//! - `index.html`: all of them and the summary on one page.

pub mod figures;
pub mod hgrm;
pub mod html;
pub mod run_data;
pub mod spatial_figures;

pub use run_data::RunData;

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{file}: {message}")]
    Input { file: String, message: String },
    #[error(transparent)]
    Scenario(#[from] arm_model::scenario::ScenarioError),
    #[error("drawing {file}: {message}")]
    Draw { file: String, message: String },
    #[error("writing {file}: {source}")]
    Write { file: String, source: std::io::Error },
}

/// Draws every picture of the run in `dir` and its `index.html`; returns the files written.
/// The pictures are independent of each other, so each is drawn on its own thread: a
/// run's end waits for the slowest, not for their sum.
pub fn redraw(dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let run = RunData::load(dir)?;
    let run = &run;
    let drawn: Vec<Result<Option<PathBuf>, ReportError>> = std::thread::scope(|s| {
        let jobs = [
            s.spawn(move || figures::configurations(run, &dir.join("configurations.svg")).map(Some)),
            s.spawn(move || figures::tracking(run, &dir.join("tracking.svg")).map(Some)),
            s.spawn(move || figures::safety(run, &dir.join("safety.svg")).map(Some)),
            s.spawn(move || latency_picture(dir)),
        ];
        jobs.map(|j| j.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))).into()
    });
    let mut written = Vec::new();
    for picture in drawn {
        written.extend(picture?);
    }
    written.push(html::index(&run.scenario.name, &run.scenario.description, &run.summary, &written, dir)?);
    Ok(written)
}

/// `latency.svg` of the run in `dir` from its `latency/*.hgrm`, for either kind of arm;
/// `None` for a run that has none (in-process).
pub fn latency_picture(dir: &Path) -> Result<Option<PathBuf>, ReportError> {
    let latency = hgrm::load_dir(&dir.join("latency"))?;
    if latency.is_empty() {
        return Ok(None);
    }
    figures::latency(&latency, "Latency of the run", &dir.join("latency.svg")).map(Some)
}
