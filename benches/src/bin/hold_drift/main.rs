//! `hold_drift`: how far the arm drifts while the driver bridges lost torques.
//!
//! `cargo run --release -p benches --bin hold_drift -- [--holds 3,10,20,50]
//! [--scenarios wrap,moving-obstacle,panda-wrap] [--out target/hold-drift.json]`
//!
//! When the controller's torque does not arrive, the driver's watchdog applies the last
//! good one for up to N cycles, then makes a safe stop. Each scenario is run as
//! `--mode in-process` runs it (plant, controller and monitor in one loop), recording
//! every cycle's state and applied torque. From the state of cycle k, a copy of the
//! driver's watchdog is given that cycle's torque and then N missing ones, driving a
//! copy of the plant: the held arm after N held cycles is compared with the controlled
//! arm at the same time (cycle k + 1 + N).
//!
//! - link drift: the largest distance between the same point of the held and the
//!   controlled arm. Over a straight link it is largest at an end, so the joints, the
//!   last link's end and the end-effector cover every point of the links.
//! - end-effector error change: |X - X_d| of the held arm less the controlled arm's.
//! - clearance: the monitor's smallest link-to-obstacle-surface distance, both arms.
//!
//! The table's first columns are at the fastest moment (the cycle of largest joint-rate
//! norm |q'|, which drives every link, not only the end-effector, which some scenarios
//! hold still); the "worst" ones over every start cycle k and every cycle of the hold
//! (the driver may stop at any of them). It prints a Markdown table and writes the same
//! as JSON to `--out`.

use anyhow::{anyhow, ensure, Context, Result};
use arm_model::constraints::{link_obstacle_pairs, min_clearance, Pairs, SoiGrowth};
use arm_model::kinematics::PlanarArm;
use arm_model::links::{Kinematics, LinkSegments};
use arm_model::monitor::SafetyMonitor;
use arm_model::nalgebra::SVector;
use arm_model::obstacle::ObstacleList;
use arm_model::path::Trajectory;
use arm_model::scenario::Scenario;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::{is_spatial, SpatialScenario};
use arm_model::{with_links, Joints, MAX_LINKS};
use clap::Parser;
use ipc_types::{contract, DriverStatus};
use plant::watchdog::{Incoming, Watchdog};
use plant::{ArmDynamics, Dynamics, Simulator, SpatialDynamics};
use serde::Serialize;
use std::path::PathBuf;
use supervisor::in_process::CycleControl;

#[derive(Parser)]
#[command(about = "Drift of the arm while the driver holds the last good torque")]
struct Cli {
    /// Held cycles (1 ms each) to measure.
    #[arg(long, value_delimiter = ',', default_value = "3,10,20,50")]
    holds: Vec<u32>,
    /// Built-in scenarios or scenario files, planar or spatial.
    #[arg(long, value_delimiter = ',', default_value = "wrap,moving-obstacle,panda-wrap")]
    scenarios: Vec<String>,
    /// Where to write the JSON.
    #[arg(long, default_value = "target/hold-drift.json")]
    out: PathBuf,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let mut holds = cli.holds.clone();
    holds.sort_unstable();
    holds.dedup();
    let studies = cli.scenarios.iter().map(|name| study_named(name, &holds)).collect::<Result<Vec<_>>>()?;
    print!("{}", markdown(&studies));
    if let Some(dir) = cli.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let json = serde_json::to_string_pretty(&studies)?;
    std::fs::write(&cli.out, json + "\n").with_context(|| format!("writing {}", cli.out.display()))?;
    eprintln!("wrote {}", cli.out.display());
    Ok(())
}

/// One scenario's results.
#[derive(Debug, Serialize)]
struct Study {
    scenario: String,
    joints: usize,
    /// 2: planar, 3: spatial.
    dimensions: usize,
    /// Cycles recorded while the task tracked.
    cycles: usize,
    /// When the run aborted (c > r), if it did: the record ends there.
    aborted_at_s: Option<f64>,
    fastest: Fastest,
    /// Smallest SOI radius less obstacle radius: the room the avoidance acts in.
    soi_depth_mm: f64,
    /// The controlled run's smallest clearance.
    min_clearance_controlled_mm: f64,
    holds: Vec<HoldRow>,
}

#[derive(Debug, Serialize)]
struct Fastest {
    cycle: usize,
    t_s: f64,
    joint_rate_norm_rad_s: f64,
    end_effector_speed_m_s: f64,
}

#[derive(Debug, Serialize)]
struct HoldRow {
    held_cycles: u32,
    held_ms: f64,
    /// At the fastest moment, after the hold.
    link_drift_mm: f64,
    end_effector_error_change_mm: f64,
    clearance_controlled_mm: f64,
    clearance_held_mm: f64,
    /// Over every start cycle and every cycle of the hold.
    worst: Worst,
}

#[derive(Debug, Serialize, Clone, Copy)]
struct Worst {
    link_drift_mm: f64,
    link_drift_cycle: usize,
    clearance_lost_mm: f64,
    clearance_lost_cycle: usize,
    least_held_clearance_mm: f64,
    least_held_clearance_cycle: usize,
}

impl Worst {
    const NONE: Worst = Worst {
        link_drift_mm: 0.0,
        link_drift_cycle: 0,
        clearance_lost_mm: 0.0,
        clearance_lost_cycle: 0,
        least_held_clearance_mm: f64::INFINITY,
        least_held_clearance_cycle: 0,
    };
}

/// An arm set up as `--mode in-process` sets it up, and a fresh driver watchdog.
struct Arm<const N: usize, const D: usize, K, P, F> {
    plant: Simulator<N, P>,
    control: CycleControl<N, D, K>,
    monitor: SafetyMonitor<N, D, K>,
    driver: Watchdog<N>,
    gravity_compensation: bool,
    desired: Trajectory<D>,
    growth: SoiGrowth,
    period: f64,
    cycles: u64,
    obstacles_at: F,
}

fn planar<const N: usize>(
    s: &Scenario,
) -> Arm<N, 2, PlanarArm<N>, ArmDynamics<N>, impl Fn(f64, &mut ObstacleList<2>) + '_> {
    Arm {
        plant: Simulator::at_rest(ArmDynamics::from_scenario(s), Joints::from_column_slice(&s.arm.theta0)),
        control: CycleControl::new(s),
        monitor: SafetyMonitor::of_scenario(s),
        driver: Watchdog::new(s.arm.torque_limit_nm, s.arm.brake_damping_nms),
        gravity_compensation: false,
        desired: s.desired,
        growth: s.avoidance_growth(),
        period: s.period_s,
        cycles: s.cycles(),
        obstacles_at: |t, out: &mut ObstacleList<2>| s.obstacles_at(t, out),
    }
}

#[allow(clippy::type_complexity)]
fn spatial<const N: usize>(
    s: &SpatialScenario,
) -> Option<Arm<N, 3, SpatialArm<N>, SpatialDynamics<N>, impl Fn(f64, &mut ObstacleList<3>) + '_>> {
    let friction: [f64; N] = s.arm.friction_nms.clone().try_into().ok()?;
    Some(Arm {
        plant: Simulator::at_rest(SpatialDynamics::from_urdf(&s.model, friction, s.gravity())?, s.theta0()),
        control: CycleControl::spatial(s)?,
        monitor: SafetyMonitor::of_spatial(s)?,
        driver: Watchdog::per_joint(s.torque_limits(), s.arm.brake_damping_nms),
        gravity_compensation: s.arm.gravity_compensation,
        desired: s.desired,
        growth: s.avoidance.growth(),
        period: s.period_s,
        cycles: s.cycles(),
        obstacles_at: |t, out: &mut ObstacleList<3>| s.obstacles_at(t, out),
    })
}

fn study_named(name: &str, holds: &[u32]) -> Result<Study> {
    if is_spatial(name) {
        let s = SpatialScenario::resolve(name)?;
        with_links!(s.joints(), N => spatial::<N>(&s).map(|arm| study(&s.name, arm, holds)))
            .flatten()
            .ok_or_else(|| {
                anyhow!("{}: {} joints do not fit its URDF or are not supported", s.name, s.joints())
            })?
    } else {
        let s = Scenario::resolve(name)?;
        with_links!(s.links(), N => study(&s.name, planar::<N>(&s), holds))
            .ok_or_else(|| anyhow!("{}: {} links are not supported", s.name, s.links()))?
    }
}

/// Every tracking cycle's state and the torque the driver applied for it (gravity
/// compensation excluded); `q` and `qd` have one state more, after the last torque.
struct Record<const N: usize> {
    q: Vec<Joints<N>>,
    qd: Vec<Joints<N>>,
    tau: Vec<Joints<N>>,
    aborted_at: Option<f64>,
}

/// What is compared of an arm at one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Seen<const D: usize> {
    /// Each joint, the last link's end, the end-effector.
    points: [SVector<f64, D>; MAX_LINKS + 2],
    /// |X - X_d|.
    error: f64,
    /// Smallest link-to-obstacle-surface distance (infinite without obstacles).
    clearance: f64,
}

impl<const D: usize> Seen<D> {
    fn drift(&self, other: &Seen<D>) -> f64 {
        self.points.iter().zip(&other.points).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max)
    }
}

/// How much nearer the held arm is than the controlled one (zero without obstacles).
fn clearance_lost<const D: usize>(controlled: &Seen<D>, held: &Seen<D>) -> f64 {
    if controlled.clearance.is_finite() && held.clearance.is_finite() {
        controlled.clearance - held.clearance
    } else {
        0.0
    }
}

impl<const N: usize, const D: usize, K, P, F> Arm<N, D, K, P, F>
where
    K: Kinematics<D, N>,
    P: Dynamics<N> + Copy,
    F: Fn(f64, &mut ObstacleList<D>),
{
    fn t(&self, cycle: usize) -> f64 {
        cycle as f64 * self.period
    }

    /// The scenario's run, cycle by cycle as the in-process loop makes it, until its
    /// end or its abort (the holds are of the tracking task).
    fn record(&mut self) -> Result<Record<N>> {
        let planned = usize::try_from(self.cycles)?;
        let mut rec = Record { q: vec![], qd: vec![], tau: vec![], aborted_at: None };
        let mut obstacles = ObstacleList::<D>::new();
        for k in 0..planned {
            let t = self.t(k);
            (self.obstacles_at)(t, &mut obstacles);
            let (q, qd) = (self.plant.q, self.plant.qd);
            if self.monitor.observe(t, &q, &qd, &obstacles).over_redundancy {
                rec.aborted_at = Some(t);
                break;
            }
            let tau = self.control.torque(true, t, &q, &qd, &obstacles);
            rec.q.push(q);
            rec.qd.push(qd);
            rec.tau.push(tau);
            let driven = self.plant.driven(&tau, self.gravity_compensation);
            self.plant.try_step(&driven, self.period).with_context(|| format!("the plant at t = {t} s"))?;
        }
        rec.q.push(self.plant.q);
        rec.qd.push(self.plant.qd);
        Ok(rec)
    }

    fn see(&self, cycle: usize, q: &Joints<N>, qd: &Joints<N>, pairs: &mut Pairs<N, D>) -> Seen<D> {
        let t = self.t(cycle);
        let pose = self.monitor.arm().pose(q);
        let mut points = [SVector::zeros(); MAX_LINKS + 2];
        for (i, p) in points.iter_mut().take(N).enumerate() {
            *p = pose.start(i);
        }
        points[N] = pose.start(N - 1) + pose.length(N - 1) * pose.axis(N - 1);
        points[N + 1] = pose.tip();
        let mut obstacles = ObstacleList::<D>::new();
        (self.obstacles_at)(t, &mut obstacles);
        // The monitor's own measure: the same pairs and minimum.
        link_obstacle_pairs(&pose, qd, &obstacles, self.growth, pairs);
        let clearance = min_clearance(pairs).map_or(f64::INFINITY, |(c, _)| c);
        Seen { points, error: (pose.tip() - self.desired.sample(t).p).norm(), clearance }
    }

    /// Each row's worst over holds from every start cycle before `starts`: the link
    /// drift, the clearance lost and the least clearance held, each with its start.
    fn worst_of_every_start(
        &self,
        rec: &Record<N>,
        controlled: &[Seen<D>],
        starts: usize,
        longest: u32,
        pairs: &mut Pairs<N, D>,
        rows: &mut [HoldRow],
    ) -> Result<()> {
        for k in 0..starts {
            // Worst so far within this hold, shown to each row as its length is reached.
            let mut running = Worst::NONE;
            self.hold(rec, k, longest, pairs, |n, held| {
                let c = &controlled[k + 1 + n as usize];
                running.link_drift_mm = running.link_drift_mm.max(1e3 * held.drift(c));
                running.clearance_lost_mm = running.clearance_lost_mm.max(1e3 * clearance_lost(c, held));
                running.least_held_clearance_mm = running.least_held_clearance_mm.min(1e3 * held.clearance);
                for row in rows.iter_mut().filter(|r| r.held_cycles == n) {
                    let w = &mut row.worst;
                    if running.link_drift_mm > w.link_drift_mm {
                        (w.link_drift_mm, w.link_drift_cycle) = (running.link_drift_mm, k);
                    }
                    if running.clearance_lost_mm > w.clearance_lost_mm {
                        (w.clearance_lost_mm, w.clearance_lost_cycle) = (running.clearance_lost_mm, k);
                    }
                    if running.least_held_clearance_mm < w.least_held_clearance_mm {
                        (w.least_held_clearance_mm, w.least_held_clearance_cycle) =
                            (running.least_held_clearance_mm, k);
                    }
                }
            })?;
        }
        Ok(())
    }

    /// From cycle `k`'s state, the driver gets that cycle's torque and then `held`
    /// missing ones; `each(n, seen)` is shown the held arm after n of them (at cycle
    /// k + 1 + n), n = 0 being the controlled arm's own step.
    fn hold(
        &self,
        rec: &Record<N>,
        k: usize,
        held: u32,
        pairs: &mut Pairs<N, D>,
        mut each: impl FnMut(u32, &Seen<D>),
    ) -> Result<()> {
        ensure!(held <= contract::MAX_MISSED_LIMIT, "at most {} held cycles", contract::MAX_MISSED_LIMIT);
        let mut driver = self.driver;
        driver.start(held);
        let mut sim = Simulator { arm: self.plant.arm, q: rec.q[k], qd: rec.qd[k] };
        let mut incoming = Incoming::Torque(rec.tau[k].as_slice());
        for n in 0..=held {
            let decision = driver.decide(incoming, &sim.qd);
            ensure!(decision.status != DriverStatus::SafeStop, "the watchdog stopped after {n} cycles");
            let driven = sim.driven(&decision.tau, self.gravity_compensation);
            sim.try_step(&driven, self.period).with_context(|| format!("holding from cycle {k}"))?;
            each(n, &self.see(k + 1 + n as usize, &sim.q, &sim.qd, pairs));
            incoming = Incoming::Missing;
        }
        Ok(())
    }
}

fn study<const N: usize, const D: usize, K, P, F>(
    name: &str,
    mut arm: Arm<N, D, K, P, F>,
    holds: &[u32],
) -> Result<Study>
where
    K: Kinematics<D, N>,
    P: Dynamics<N> + Copy,
    F: Fn(f64, &mut ObstacleList<D>),
{
    let longest = holds.last().copied().unwrap_or(0);
    let rec = arm.record()?;
    let mut pairs = Pairs::new();
    let controlled: Vec<Seen<D>> =
        (0..rec.q.len()).map(|j| arm.see(j, &rec.q[j], &rec.qd[j], &mut pairs)).collect();
    // A start cycle needs the controlled arm for the whole of the longest hold.
    let starts = rec.tau.len().checked_sub(longest as usize).filter(|s| *s > 0).ok_or_else(|| {
        anyhow!("{name}: {} cycles recorded, too few for a hold of {longest}", rec.tau.len())
    })?;
    let fastest = (0..starts)
        .max_by(|a, b| rec.qd[*a].norm().total_cmp(&rec.qd[*b].norm()))
        .ok_or_else(|| anyhow!("{name}: no cycle"))?;

    let mut rows: Vec<HoldRow> = holds
        .iter()
        .map(|&n| HoldRow {
            held_cycles: n,
            held_ms: f64::from(n) * arm.period * 1e3,
            link_drift_mm: 0.0,
            end_effector_error_change_mm: 0.0,
            clearance_controlled_mm: 0.0,
            clearance_held_mm: 0.0,
            worst: Worst::NONE,
        })
        .collect();
    arm.hold(&rec, fastest, longest, &mut pairs, |n, held| {
        let c = &controlled[fastest + 1 + n as usize];
        for row in rows.iter_mut().filter(|r| r.held_cycles == n) {
            row.link_drift_mm = 1e3 * held.drift(c);
            row.end_effector_error_change_mm = 1e3 * (held.error - c.error);
            row.clearance_controlled_mm = 1e3 * c.clearance;
            row.clearance_held_mm = 1e3 * held.clearance;
        }
    })?;
    arm.worst_of_every_start(&rec, &controlled, starts, longest, &mut pairs, &mut rows)?;

    let mut obstacles = ObstacleList::<D>::new();
    (arm.obstacles_at)(0.0, &mut obstacles);
    let pose = arm.monitor.arm().pose(&rec.q[fastest]);
    Ok(Study {
        scenario: name.to_string(),
        joints: N,
        dimensions: D,
        cycles: rec.tau.len(),
        aborted_at_s: rec.aborted_at,
        fastest: Fastest {
            cycle: fastest,
            t_s: arm.t(fastest),
            joint_rate_norm_rad_s: rec.qd[fastest].norm(),
            end_effector_speed_m_s: (pose.tip_jacobian() * rec.qd[fastest]).norm(),
        },
        soi_depth_mm: 1e3 * obstacles.iter().map(|o| o.soi - o.radius).fold(f64::INFINITY, f64::min),
        min_clearance_controlled_mm: 1e3
            * controlled.iter().map(|s| s.clearance).fold(f64::INFINITY, f64::min),
        holds: rows,
    })
}

fn markdown(studies: &[Study]) -> String {
    let mut out = String::new();
    for s in studies {
        out += &format!(
            "- {}: fastest at cycle {} (t = {:.3} s, |q'| = {:.3} rad/s, end-effector {:.3} m/s); \
             SOI - radius {:.1} mm; controlled run's least clearance {:.1} mm{}\n",
            s.scenario,
            s.fastest.cycle,
            s.fastest.t_s,
            s.fastest.joint_rate_norm_rad_s,
            s.fastest.end_effector_speed_m_s,
            s.soi_depth_mm,
            s.min_clearance_controlled_mm,
            s.aborted_at_s.map_or(String::new(), |t| format!("; aborted at {t:.3} s"))
        );
    }
    out += "\n| scenario | N | held ms | link drift mm | EE error change mm | clearance ctl / held mm \
            | worst link drift mm (k) | worst clearance lost mm (k) | least held clearance mm (k) |\n";
    out += "|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    for s in studies {
        for r in &s.holds {
            let w = &r.worst;
            out += &format!(
                "| {} | {} | {} | {:.3} | {:+.3} | {:.1} / {:.1} | {:.3} ({}) | {:.3} ({}) | {:.1} ({}) |\n",
                s.scenario,
                r.held_cycles,
                r.held_ms,
                r.link_drift_mm,
                r.end_effector_error_change_mm,
                r.clearance_controlled_mm,
                r.clearance_held_mm,
                w.link_drift_mm,
                w.link_drift_cycle,
                w.clearance_lost_mm,
                w.clearance_lost_cycle,
                w.least_held_clearance_mm,
                w.least_held_clearance_cycle,
            );
        }
    }
    out
}

#[cfg(test)]
mod tests;
