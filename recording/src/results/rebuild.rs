//! `summary.json` rebuilt for a run whose supervisor died, from its `run.json` and the
//! rows of its `trajectory.csv` (`supervisor report DIR`), for either kind of arm.

use super::{ArmModel, ReadError, RunInfo, RunStats, Summary, WriteError, SCENARIO_TOML};
use crate::constraint_stats::ConstraintStats;
use crate::trajectory::{read_trajectory, CsvScan, TRAJECTORY_CSV};
use arm_model::links::Kinematics;
use arm_model::monitor::SafetyMonitor;
use arm_model::scenario::Scenario;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::{is_spatial, SpatialScenario};
use arm_model::{with_links, Joints};
use std::path::Path;

/// Reads `trajectory.csv` of `dir` into a [`RunStats`].
pub fn stats_of_csv(dir: &Path) -> Result<(RunStats, CsvScan), ReadError> {
    let path = dir.join(TRAJECTORY_CSV);
    let file = std::fs::File::open(&path).map_err(|e| ReadError::at(&path, e.to_string()))?;
    let mut stats = RunStats::default();
    let scan = read_trajectory(std::io::BufReader::new(file), |r| stats.add(r))
        .map_err(|e| ReadError::at(&path, e))?;
    Ok((stats, scan))
}

/// The [`ConstraintStats`] of a run's `trajectory.csv`, through the safety monitor of
/// its scenario, as the run's recorder kept them.
fn constraint_stats_of_csv<const N: usize, const D: usize, K: Kinematics<D, N>>(
    mut monitor: SafetyMonitor<N, D, K>,
    dir: &Path,
) -> Result<ConstraintStats, ReadError> {
    let mut stats = ConstraintStats::of(&monitor);
    let path = dir.join(TRAJECTORY_CSV);
    let file = std::fs::File::open(&path).map_err(|e| ReadError::at(&path, e.to_string()))?;
    read_trajectory(std::io::BufReader::new(file), |r| {
        let (q, qd) =
            (Joints::<N>::from_column_slice(r.theta()), Joints::<N>::from_column_slice(r.theta_dot()));
        stats.add(r.tracking, &monitor.observe(r.t, &q, &qd, &[]));
    })
    .map_err(|e| ReadError::at(&path, e))?;
    Ok(stats)
}

/// What [`rebuild_summary`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Rebuilt {
    pub summary: Summary,
    pub csv: CsvScan,
}

/// Writes the `summary.json` of a run whose supervisor died, from its `run.json` and
/// the rows of its `trajectory.csv`: for either kind of arm.
pub fn rebuild_summary(dir: &Path) -> Result<Rebuilt, RebuildError> {
    let info = RunInfo::read(dir)?;
    let (mut stats, csv) = stats_of_csv(dir)?;
    // The equality errors and limit margins are the rows' angles seen through the
    // run's own scenario, as its supervisor saw them; a copy that cannot be read leaves
    // them out, not the rest.
    let copy = dir.join(SCENARIO_TOML);
    let (arm, constraints) = if is_spatial(&copy.to_string_lossy()) {
        match SpatialScenario::load(&copy) {
            Ok(s) => {
                let constraints =
                    with_links!(s.joints(), N => SafetyMonitor::<N, 3, SpatialArm<N>>::of_spatial(&s)
                    .map(|monitor| constraint_stats_of_csv(monitor, dir)))
                    .flatten();
                (Some(ArmModel::of(&s)), constraints)
            }
            Err(_) => (None, None),
        }
    } else {
        let constraints = Scenario::load(&copy).ok().and_then(|s| {
            with_links!(s.links(), N => constraint_stats_of_csv(SafetyMonitor::<N>::of_scenario(&s), dir))
        });
        (None, constraints)
    };
    if let Some(constraints) = constraints {
        stats.constraints = constraints?;
    }
    let summary = Summary::supervisor_died(&info, &stats, arm.as_ref());
    summary.write(dir)?;
    Ok(Rebuilt { summary, csv })
}

#[derive(Debug, thiserror::Error)]
pub enum RebuildError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Write(#[from] WriteError),
}
