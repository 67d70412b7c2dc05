//! The record of a run: one fixed-size row per cycle, kept in a buffer allocated
//! before the run starts, and the rule that says when a run is over. The in-process
//! loop and the three-process supervisor both record through [`Recorder`], so their
//! trajectories are comparable bit for bit.

use crate::safety::{Observation, SafetyMonitor};
use arm_model::kinematics::Pose;
use arm_model::obstacle::Obstacle;
use arm_model::path::SinePath;
use arm_model::scenario::Scenario;
use arm_model::{Joints, MAX_LINKS};

/// After an abort the arm brakes until every joint is slower than this, rad/s...
pub const AT_REST_RAD_S: f64 = 1e-3;
/// ...or for at most this long, s.
pub const MAX_BRAKING_S: f64 = 10.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    pub t: f64,
    pub links: usize,
    pub theta: [f64; MAX_LINKS],
    pub theta_dot: [f64; MAX_LINKS],
    pub tau: [f64; MAX_LINKS],
    pub x: [f64; 2],
    pub x_d: [f64; 2],
    pub active: usize,
    /// Smallest link-to-surface distance this cycle (infinite without obstacles).
    pub min_clearance: f64,
    /// Its 0-based link.
    pub min_clearance_link: usize,
    /// Whether the task was running (false while braking after an abort or fault).
    pub tracking: bool,
}

pub fn padded<const N: usize>(v: &Joints<N>) -> [f64; MAX_LINKS] {
    let mut out = [0.0; MAX_LINKS];
    out[..N].copy_from_slice(v.as_slice());
    out
}

impl CycleRecord {
    pub fn theta(&self) -> &[f64] {
        &self.theta[..self.links]
    }
    pub fn theta_dot(&self) -> &[f64] {
        &self.theta_dot[..self.links]
    }
    pub fn tau(&self) -> &[f64] {
        &self.tau[..self.links]
    }
    pub fn tracking_error(&self) -> f64 {
        (self.x[0] - self.x_d[0]).hypot(self.x[1] - self.x_d[1])
    }
}

/// Observes each cycle with the supervisor's own safety monitor and keeps its row.
#[derive(Debug, Clone)]
pub struct Recorder<const N: usize> {
    lengths: [f64; N],
    desired: SinePath,
    monitor: SafetyMonitor<N>,
    pub records: Vec<CycleRecord>,
}

impl<const N: usize> Recorder<N> {
    pub fn new(scenario: &Scenario) -> Self {
        let capacity = scenario.cycles() as usize + (MAX_BRAKING_S / scenario.period_s) as usize + 1;
        Recorder {
            lengths: scenario.lengths(),
            desired: scenario.desired,
            monitor: SafetyMonitor::new(
                scenario.lengths(),
                scenario.avoidance_growth(),
                scenario.redundancy(),
            ),
            records: Vec::with_capacity(capacity),
        }
    }

    /// The active set and clearance of the state (q, qd) at time t.
    pub fn observe(&mut self, q: &Joints<N>, qd: &Joints<N>, obstacles: &[Obstacle]) -> Observation {
        self.monitor.observe(q, qd, obstacles)
    }

    /// Keeps the row of cycle k: the state at t_k and the torque applied after it.
    pub fn push(
        &mut self,
        t: f64,
        q: &Joints<N>,
        qd: &Joints<N>,
        tau: &Joints<N>,
        seen: &Observation,
        tracking: bool,
    ) {
        let (clearance, link) = seen.min_clearance.unwrap_or((f64::INFINITY, 0));
        self.records.push(CycleRecord {
            t,
            links: N,
            theta: padded(q),
            theta_dot: padded(qd),
            tau: padded(tau),
            x: Pose::new(&self.lengths, q).tip.into(),
            x_d: self.desired.sample(t).p.into(),
            active: seen.active,
            min_clearance: clearance,
            min_clearance_link: link,
            tracking,
        });
    }
}

/// Whether a run is over at time `t` with cycle `k` next: the scenario's cycles are
/// done, or, after an abort at `aborted_at`, the arm is at rest or has braked long
/// enough.
pub fn run_is_over(k: u64, planned: u64, t: f64, aborted_at: Option<f64>, qd_max: f64) -> bool {
    match aborted_at {
        None => k >= planned,
        Some(at) => qd_max < AT_REST_RAD_S || t - at > MAX_BRAKING_S,
    }
}
