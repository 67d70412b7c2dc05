//! A spatial scenario (SPEC section 13) run in one process: the adaptive configuration
//! controller of a spatial arm, the simulated arm with its driver's gravity compensation,
//! and the supervisor's c <= r policy with r = n - 3, as `--mode in-process` runs the
//! planar ones; and what `supervisor start` writes of it.
//!
//! The three-process modes of spatial arms (3-D obstacles on the wire, run.mcap, replay)
//! are still to come; this is the reference they will be checked against.

use crate::record::run_is_over;
use crate::safety::AbortReason;
use arm_model::constraints::{active_count, min_clearance};
use arm_model::links::Kinematics;
use arm_model::obstacle::ObstacleList;
use arm_model::spatial::Vec3;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::{with_links, Joints};
use controller::{braking_torque, ConfigurationController};
use plant::watchdog::{Incoming, Watchdog};
use plant::{Simulator, SpatialDynamics};
use report::spatial_figures::SpatialPicture;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// How a spatial run went.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialOutcome {
    pub completed: bool,
    /// Why and when (sim time, s) the task was aborted.
    pub abort: Option<(AbortReason, f64)>,
    pub cycles: u64,
    /// Largest |X - X_d| in the first second, while the adaptive gains build up.
    pub start_error_max_m: f64,
    /// Largest and RMS |X - X_d| from the first second on.
    pub tracking_error_max_m: f64,
    pub tracking_error_rms_m: f64,
    /// Smallest distance from a capsule's surface to an obstacle's, and its 1-based link.
    pub min_clearance_m: f64,
    pub min_clearance_link: usize,
    pub max_active_constraints: usize,
    pub redundancy: usize,
    /// Largest commanded torque (gravity compensation excluded), N m.
    pub peak_torque_nm: f64,
    /// Smallest distance of any joint to its URDF limits over the run, rad (negative:
    /// a limit was passed; the limits are not yet constraints, issue 14).
    pub min_limit_margin_rad: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum SpatialRunError {
    #[error("{0} joints are not supported (4 to 8)")]
    Joints(usize),
}

/// One cycle of a spatial run, as [`simulate_with`] shows it.
#[derive(Debug, Clone, Copy)]
pub struct SpatialRow<'a> {
    pub t: f64,
    pub q: &'a [f64],
    pub qd: &'a [f64],
    /// The torque applied, the driver's gravity compensation excluded.
    pub tau: &'a [f64],
    pub x: [f64; 3],
    pub x_d: [f64; 3],
    pub active: usize,
    /// Smallest capsule-to-obstacle clearance this cycle (infinite with no obstacle).
    pub min_clearance: f64,
    /// Whether the task is tracking (false once aborted: the arm brakes).
    pub tracking: bool,
}

/// Runs a spatial scenario to its end, or to its abort and the arm braked to rest.
pub fn simulate(s: &SpatialScenario) -> Result<SpatialOutcome, SpatialRunError> {
    simulate_with(s, |_| {})
}

/// [`simulate`], showing every cycle to `on_row`.
pub fn simulate_with(
    s: &SpatialScenario,
    mut on_row: impl FnMut(&SpatialRow),
) -> Result<SpatialOutcome, SpatialRunError> {
    with_links!(s.joints(), N => simulate_n::<N>(s, &mut on_row))
        .flatten()
        .ok_or(SpatialRunError::Joints(s.joints()))
}

fn simulate_n<const N: usize>(
    s: &SpatialScenario,
    on_row: &mut dyn FnMut(&SpatialRow),
) -> Option<SpatialOutcome> {
    let friction: [f64; N] = s.arm.friction_nms.clone().try_into().ok()?;
    let dynamics = SpatialDynamics::<N>::from_urdf(&s.model, friction, s.gravity())?;
    let mut ctl = ConfigurationController::<N, 3, _>::from_spatial_scenario(s)?;
    let mut sim = Simulator::at_rest(dynamics, s.theta0::<N>());
    let mut guard = Watchdog::<N>::new(s.arm.torque_limit_nm, s.arm.brake_damping_nms);
    let (period, planned, r) = (s.period_s, s.cycles(), s.redundancy());
    let mut obstacles = ObstacleList::<3>::new();
    let mut abort: Option<(AbortReason, f64)> = None;
    let mut out = SpatialOutcome {
        completed: false,
        abort: None,
        cycles: 0,
        start_error_max_m: 0.0,
        tracking_error_max_m: 0.0,
        tracking_error_rms_m: 0.0,
        min_clearance_m: f64::INFINITY,
        min_clearance_link: 0,
        max_active_constraints: 0,
        redundancy: r,
        peak_torque_nm: 0.0,
        min_limit_margin_rad: f64::INFINITY,
    };
    let (mut squares, mut counted) = (0.0, 0u64);
    let mut k: u64 = 0;
    loop {
        let t = k as f64 * period;
        if run_is_over(k, planned, t, abort.as_ref().map(|a| a.1), sim.qd.amax()) {
            break;
        }
        s.obstacles_at(t, &mut obstacles);
        let (mut x, mut x_d, mut active, mut clearance) = ([f64::NAN; 3], [f64::NAN; 3], 0, f64::INFINITY);
        let mut command = None;
        if abort.is_none() {
            let step = ctl.step(t, &sim.q, &sim.qd, &obstacles);
            active = active_count(ctl.pairs());
            (x, x_d) = (step.x.into(), step.x_d.into());
            out.max_active_constraints = out.max_active_constraints.max(active);
            if let Some((c, link)) = min_clearance(ctl.pairs()) {
                clearance = c;
                if c < out.min_clearance_m {
                    (out.min_clearance_m, out.min_clearance_link) = (c, link + 1);
                }
            }
            if active > r {
                // As in-process mode: the cycle that finds c > r already brakes.
                abort = Some((AbortReason::TooManyConstraints { active, redundancy: r }, t));
            } else {
                let error = (step.x - step.x_d).norm();
                if t < 1.0 {
                    out.start_error_max_m = out.start_error_max_m.max(error);
                } else {
                    out.tracking_error_max_m = out.tracking_error_max_m.max(error);
                    squares += error * error;
                    counted += 1;
                }
                command = Some(step.tau);
            }
        }
        let tracking = command.is_some();
        let command = command.unwrap_or_else(|| braking_torque(&sim.qd, s.arm.brake_damping_nms));
        let tau = guard.decide(Incoming::Torque(command.as_slice()), &sim.qd).tau;
        out.peak_torque_nm = out.peak_torque_nm.max(tau.amax());
        on_row(&SpatialRow {
            t,
            q: sim.q.as_slice(),
            qd: sim.qd.as_slice(),
            tau: tau.as_slice(),
            x,
            x_d,
            active,
            min_clearance: clearance,
            tracking,
        });
        for (k, [lo, hi]) in s.model.limits.iter().enumerate() {
            out.min_limit_margin_rad = out.min_limit_margin_rad.min((sim.q[k] - lo).min(hi - sim.q[k]));
        }
        // The driver's own gravity compensation, on top of what the controller commands.
        let applied = sim.driven(&tau, s.arm.gravity_compensation);
        if sim.try_step(&applied, period).is_err() {
            abort.get_or_insert((
                AbortReason::DriverSafeStop { peer: "plant", cause: "its dynamics failed" },
                t,
            ));
            break;
        }
        k += 1;
    }
    out.cycles = k;
    out.tracking_error_rms_m = if counted > 0 { (squares / counted as f64).sqrt() } else { 0.0 };
    out.completed = abort.is_none() && k >= planned;
    out.abort = abort;
    Some(out)
}

/// What `supervisor start` writes for a spatial scenario (in-process only so far):
/// `summary.json`, `trajectory.csv` (one row per cycle) and `configurations.svg` (the
/// arm from above and from the side).
pub fn run_to_dir(s: &SpatialScenario, dir: &Path) -> Result<SpatialOutcome, SpatialStartError> {
    let io = |what: &'static str, path: &Path| {
        let path = path.display().to_string();
        move |source| SpatialStartError::Io { what, path, source }
    };
    std::fs::create_dir_all(dir).map_err(io("creating", dir))?;
    let csv_path = dir.join("trajectory.csv");
    let mut csv = BufWriter::new(File::create(&csv_path).map_err(io("creating", &csv_path))?);
    let n = s.joints();
    let mut header = vec!["t".to_string()];
    for name in ["theta", "theta_dot", "tau"] {
        header.extend((1..=n).map(|k| format!("{name}_{k}")));
    }
    header.extend(
        ["x", "y", "z", "x_d", "y_d", "z_d", "active", "min_clearance", "tracking"].map(String::from),
    );
    writeln!(csv, "{}", header.join(",")).map_err(io("writing", &csv_path))?;
    // Some thirty configurations for the picture, and the last.
    let stride = (s.cycles() / 29).max(1);
    let mut drawn: Vec<(f64, Vec<Vec3>)> = Vec::new();
    let mut last: Option<(f64, Vec<f64>)> = None;
    let mut written: std::io::Result<()> = Ok(());
    let mut k = 0u64;
    let outcome = simulate_with(s, |r| {
        if written.is_ok() {
            written = write_row(&mut csv, r);
        }
        if k.is_multiple_of(stride) {
            drawn.push((r.t, joint_points(s, r.q)));
        }
        last = Some((r.t, r.q.to_vec()));
        k += 1;
    })?;
    written.map_err(io("writing", &csv_path))?;
    csv.flush().map_err(io("writing", &csv_path))?;
    if let Some((t, q)) = last {
        if drawn.last().map(|d| d.0) != Some(t) {
            drawn.push((t, joint_points(s, &q)));
        }
    }
    let moving =
        s.sphere.iter().any(|o| !o.centre.is_fixed()) || s.boxes.iter().any(|o| !o.corner.is_fixed());
    let times: Vec<f64> = if moving { drawn.iter().map(|d| d.0).collect() } else { vec![0.0] };
    let obstacles: Vec<ObstacleList<3>> = times
        .iter()
        .map(|&t| {
            let mut list = ObstacleList::new();
            s.obstacles_at(t, &mut list);
            list
        })
        .collect();
    let desired: Vec<Vec3> = (0..=400).map(|i| s.desired.sample(s.duration_s * i as f64 / 400.0).p).collect();
    let every = drawn.get(1).map_or(0.0, |d| d.0 - drawn[0].0);
    let title = format!("{}: the arm every {every:.2} s, light to dark", s.name);
    let picture =
        SpatialPicture { title: &title, configurations: &drawn, obstacles: &obstacles, desired: &desired };
    report::spatial_figures::projections(&picture, &dir.join("configurations.svg"))?;
    let summary_path = dir.join("summary.json");
    std::fs::write(&summary_path, summary_json(s, &outcome)).map_err(io("writing", &summary_path))?;
    Ok(outcome)
}

#[derive(Debug, thiserror::Error)]
pub enum SpatialStartError {
    #[error(transparent)]
    Run(#[from] SpatialRunError),
    #[error("{what} {path}: {source}")]
    Io { what: &'static str, path: String, source: std::io::Error },
    #[error("drawing the pictures: {0}")]
    Pictures(#[from] report::ReportError),
}

fn write_row(csv: &mut impl Write, r: &SpatialRow) -> std::io::Result<()> {
    write!(csv, "{}", r.t)?;
    for v in r.q.iter().chain(r.qd).chain(r.tau).chain(&r.x).chain(&r.x_d) {
        write!(csv, ",{v}")?;
    }
    writeln!(csv, ",{},{},{}", r.active, r.min_clearance, u8::from(r.tracking))
}

/// The joint origins, base to tip, of configuration `q`.
fn joint_points(s: &SpatialScenario, q: &[f64]) -> Vec<Vec3> {
    with_links!(s.joints(), N => {
        s.spatial_arm::<N>().map(|arm| {
            let pose = arm.pose(&Joints::<N>::from_fn(|i, _| q[i]));
            let mut points: Vec<Vec3> = pose.origin.to_vec();
            points.push(pose.tip);
            points
        })
    })
    .flatten()
    .unwrap_or_default()
}

/// summary.json of a spatial run: the planar summary's keys where they mean the same,
/// and what only a spatial run has (the first second's error, the limit margin).
fn summary_json(s: &SpatialScenario, o: &SpatialOutcome) -> String {
    let finite = |v: f64| if v.is_finite() { serde_json::json!(v) } else { serde_json::Value::Null };
    let value = serde_json::json!({
        "scenario": s.name,
        "mode": "in-process",
        "driver": "sim",
        "arm": s.model.name,
        "joints": s.joints(),
        "gravity_compensation": s.arm.gravity_compensation,
        "cycles": o.cycles,
        "sim_time_s": o.cycles as f64 * s.period_s,
        "completed": o.completed,
        "aborted": o.abort.is_some(),
        "abort_reason": o.abort.as_ref().map(|(why, _)| why.to_string()),
        "abort_time_s": o.abort.as_ref().map(|(_, t)| *t),
        "start_error_max_m": o.start_error_max_m,
        "tracking_error_max_after_1s_m": o.tracking_error_max_m,
        "tracking_error_rms_after_1s_m": o.tracking_error_rms_m,
        "min_clearance_m": finite(o.min_clearance_m),
        "min_clearance_link": (o.min_clearance_link > 0).then_some(o.min_clearance_link),
        "max_active_constraints": o.max_active_constraints,
        "redundancy": o.redundancy,
        "peak_torque_nm": o.peak_torque_nm,
        "min_joint_limit_margin_rad": o.min_limit_margin_rad,
        "deadline_misses": 0,
        "overruns": 0,
        "latency_us": null,
    });
    let mut text = serde_json::to_string_pretty(&value).unwrap_or_default();
    text.push('\n');
    text
}
