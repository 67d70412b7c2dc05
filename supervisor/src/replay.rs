//! `supervisor replay DIR`: a recorded run's joint states, with the obstacle sets of its
//! scenario, fed to this build's controller in process, and its torques compared with
//! the recorded ones cycle by cycle. A lockstep or in-process run of the same build
//! replays bit-identically; a realtime or hardware run, or a changed controller, shows
//! where and by how much they part. This is how a run on a robot is replayed through a
//! changed controller.
//!
//! Each row is taken as the in-process loop takes a cycle ([`CycleControl`]): tracking
//! rows through the adaptive law (its gains adapt row after row, so every row is fed, in
//! order), the rows after an abort through the brake, both through the plant's torque
//! guard, as the recorded torques were.

use crate::in_process::CycleControl;
use crate::obstacle_input::Merge;
use arm_model::links::Kinematics;
use arm_model::obstacle::{ObstacleList, ObstaclePaths};
use arm_model::scenario::{ObstacleInputSpec, Scenario};
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::{AnyScenario, SpatialScenario};
use arm_model::{with_links, Joints};
use recording::input::AppliedInput;
use recording::results::SCENARIO_TOML;
use recording::run_mcap::{read_run, Recorded, RUN_MCAP};
use recording::trajectory::{read_trajectory, CycleRecord, TRAJECTORY_CSV};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{file}: {message}")]
    Read { file: PathBuf, message: String },
    #[error("{file}: {links} links are not supported")]
    Links { file: PathBuf, links: usize },
    #[error("{file}: line {line}: a {got}-link row in a {want}-link run")]
    RowLinks { file: PathBuf, line: u64, got: usize, want: usize },
    #[error("{dir}: the run took obstacles from its input service, which only run.mcap records: replay it --from mcap")]
    InputNeedsMcap { dir: PathBuf },
    #[error("{file}: the obstacle input recorded for cycle {cycle} is not one the run could have taken: {problem}")]
    BadInput { file: PathBuf, cycle: u64, problem: transport::convert::InputError },
}

/// The first cycle whose replayed torque differs from the recorded one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Divergence {
    /// The row, from 0.
    pub cycle: u64,
    pub t: f64,
    /// The first differing joint, from 0.
    pub joint: usize,
    pub recorded: f64,
    pub replayed: f64,
}

/// Which record of the run is replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// `run.mcap` if the run has one, else `trajectory.csv`.
    Auto,
    Mcap,
    Csv,
}

/// What replaying a run found.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    /// The file the states came from.
    pub source: &'static str,
    pub cycles: u64,
    /// `None`: every torque bit for bit as recorded.
    pub first_divergence: Option<Divergence>,
    /// Per joint, the largest |replayed - recorded|, N m.
    pub max_abs_diff: Vec<f64>,
    /// (t, torques) per cycle, recorded and replayed, for the picture.
    pub recorded: Vec<(f64, Vec<f64>)>,
    pub replayed: Vec<(f64, Vec<f64>)>,
    /// A last line the writer had not finished was left out.
    pub truncated_tail: bool,
}

impl Replay {
    pub fn identical(&self) -> bool {
        self.first_divergence.is_none()
    }

    fn new(source: &'static str, joints: usize) -> Replay {
        Replay {
            source,
            cycles: 0,
            first_divergence: None,
            max_abs_diff: vec![0.0; joints],
            recorded: Vec::new(),
            replayed: Vec::new(),
            truncated_tail: false,
        }
    }

    /// The next cycle, at `t`: its torques as recorded and as replayed.
    fn compare(&mut self, t: f64, recorded: &[f64], replayed: &[f64]) {
        for (j, (&a, &b)) in recorded.iter().zip(replayed).enumerate() {
            self.max_abs_diff[j] = self.max_abs_diff[j].max((b - a).abs());
            if self.first_divergence.is_none() && a.to_bits() != b.to_bits() {
                self.first_divergence =
                    Some(Divergence { cycle: self.cycles, t, joint: j, recorded: a, replayed: b });
            }
        }
        self.recorded.push((t, recorded.to_vec()));
        self.replayed.push((t, replayed.to_vec()));
        self.cycles += 1;
    }
}

/// Replays the run recorded in `dir`: its `scenario.toml`, and its `run.mcap` or
/// `trajectory.csv` as `source` says.
pub fn replay(dir: &Path, source: Source) -> Result<Replay, ReplayError> {
    let file = dir.join(SCENARIO_TOML);
    let mcap = match source {
        Source::Auto => dir.join(RUN_MCAP).exists(),
        Source::Mcap => true,
        Source::Csv => false,
    };
    let scenario = match AnyScenario::load(&file)
        .map_err(|e| ReplayError::Read { file: file.clone(), message: e.to_string() })?
    {
        AnyScenario::Planar(s) => s,
        AnyScenario::Spatial(s) => {
            return with_links!(s.joints(), N => replay_spatial::<N>(&s, dir, mcap))
                .unwrap_or_else(|| Err(ReplayError::Links { file, links: s.joints() }));
        }
    };
    with_links!(scenario.links(), N => replay_n::<N>(&scenario, dir, mcap))
        .unwrap_or_else(|| Err(ReplayError::Links { file, links: scenario.links() }))
}

/// What a replay takes of either kind of scenario: the controller, the scenario's own
/// obstacle paths and the outside input it declares.
struct Replayed<const N: usize, const D: usize, K> {
    control: CycleControl<N, D, K>,
    paths: Arc<dyn ObstaclePaths<D>>,
    input: Option<ObstacleInputSpec>,
}

fn replay_n<const N: usize>(scenario: &Scenario, dir: &Path, mcap: bool) -> Result<Replay, ReplayError> {
    let run = Replayed {
        control: CycleControl::<N>::new(scenario),
        paths: Arc::new(scenario.clone()),
        input: scenario.obstacle_input.clone(),
    };
    replay_rows(run, dir, mcap)
}

/// A spatial run (docs/architecture.md, "Spatial arms") through this build's 3-D
/// controller.
fn replay_spatial<const N: usize>(
    s: &SpatialScenario,
    dir: &Path,
    mcap: bool,
) -> Result<Replay, ReplayError> {
    let control = CycleControl::<N, 3, SpatialArm<N>>::spatial(s)
        .ok_or_else(|| ReplayError::Links { file: dir.join(SCENARIO_TOML), links: s.joints() })?;
    replay_rows(Replayed { control, paths: Arc::new(s.clone()), input: s.obstacle_input.clone() }, dir, mcap)
}

/// The rows of `run.mcap` (`mcap`) or `trajectory.csv` of `dir` through `run`'s
/// controller, as in-process mode takes each cycle, the obstacle sets built as the
/// supervisor built them: the scenario's, and each recorded outside input merged from
/// its cycle on. Planar and spatial runs alike.
fn replay_rows<const N: usize, const D: usize, K: Kinematics<D, N>>(
    run: Replayed<N, D, K>,
    dir: &Path,
    mcap: bool,
) -> Result<Replay, ReplayError> {
    if !mcap && run.input.is_some() {
        return Err(ReplayError::InputNeedsMcap { dir: dir.to_path_buf() });
    }
    let name = if mcap { RUN_MCAP } else { TRAJECTORY_CSV };
    let file = dir.join(name);
    let read_err = |message: String| ReplayError::Read { file: file.clone(), message };
    let Replayed { mut control, paths, input } = run;
    let ids = input.as_ref().map_or(&[][..], |i| &i.ids[..]);
    let mut merge = Merge::of_paths(paths, ids);
    let mut bad_input = None;
    let mut sightings = arrayvec::ArrayVec::new();
    let mut obstacles = ObstacleList::<D>::new();
    let mut out = Replay::new(name, N);
    let mut wrong_links = None;
    // `inputs`: the recorded inputs read but not yet merged.
    let each = |r: &CycleRecord, inputs: &mut VecDeque<AppliedInput>| {
        if r.links != N {
            wrong_links.get_or_insert((out.cycles + 2, r.links));
            return;
        }
        let q = Joints::<N>::from_column_slice(r.theta());
        let qd = Joints::<N>::from_column_slice(r.theta_dot());
        while inputs.front().is_some_and(|i| i.from_cycle <= out.cycles) {
            let Some(recorded) = inputs.pop_front() else { break };
            match recorded.sightings(input.as_ref(), &mut sightings) {
                Ok(()) => merge.apply(recorded.t_s, &sightings),
                Err(e) => {
                    bad_input.get_or_insert((recorded.from_cycle, e));
                }
            }
        }
        merge.set_at(r.t, &mut obstacles, |_| {});
        let tau = control.torque(r.tracking, r.t, &q, &qd, &obstacles);
        out.compare(r.t, r.tau(), tau.as_slice());
    };
    let truncated = read_rows(&file, mcap, N, each).map_err(read_err)?;
    if let Some((cycle, problem)) = bad_input {
        return Err(ReplayError::BadInput { file, cycle, problem });
    }
    if let Some((line, got)) = wrong_links {
        return Err(ReplayError::RowLinks { file, line, got, want: N });
    }
    out.truncated_tail = truncated;
    Ok(out)
}

/// The rows of a run's `run.mcap` (`mcap`, with the outside obstacle inputs recorded
/// between them) or `trajectory.csv`, of an arm of `links` joints, each handed to
/// `each` with the inputs read so far; whether a last row was cut short. One reader for
/// both kinds of arm: a replay takes a row's time, joints and whether it tracked.
fn read_rows(
    file: &Path,
    mcap: bool,
    links: usize,
    mut each: impl FnMut(&CycleRecord, &mut VecDeque<AppliedInput>),
) -> Result<bool, String> {
    let mut inputs = VecDeque::new();
    if mcap {
        let bytes = std::fs::read(file).map_err(|e| e.to_string())?;
        read_run(&bytes, links, |item| match item {
            Recorded::Cycle(r) => each(r, &mut inputs),
            Recorded::Input(i) => inputs.push_back(i),
        })
    } else {
        let input = std::fs::File::open(file).map_err(|e| e.to_string())?;
        Ok(read_trajectory(std::io::BufReader::new(input), |r| each(r, &mut inputs))?.truncated_tail)
    }
}

/// A torque difference as a person reads it: 0, 0.746, 3.2e-13.
fn newton_metres(d: f64) -> String {
    if d == 0.0 {
        "0".into()
    } else if d >= 0.001 {
        format!("{d:.3}")
    } else {
        format!("{d:.1e}")
    }
}

/// What a person reads of a replay: one line, and the largest difference per joint.
pub fn describe(r: &Replay) -> String {
    let diffs: Vec<String> = r.max_abs_diff.iter().map(|&d| newton_metres(d)).collect();
    match &r.first_divergence {
        None => format!("{} cycles through this build's controller: every torque bit for bit as recorded", r.cycles),
        Some(d) => format!(
            "{} cycles through this build's controller: the torques part first at cycle {} (t = {:.3} s), joint {}: recorded {} N m, replayed {} N m; the largest difference per joint: [{}] N m",
            r.cycles,
            d.cycle,
            d.t,
            d.joint + 1,
            d.recorded,
            d.replayed,
            diffs.join(", ")
        ),
    }
}
