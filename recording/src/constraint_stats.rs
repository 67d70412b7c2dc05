//! What `summary.json` says of a run's equality constraints and joint limits, kept one
//! observation of the safety monitor at a time: bounded memory for any duration, the
//! same for a run in progress and for rows read back from `trajectory.csv`.

use arm_model::equality::{KinematicFunction, MAX_EQUALITIES};
use arm_model::links::Kinematics;
use arm_model::monitor::{Observation, SafetyMonitor};
use arm_model::MAX_LINKS;
use serde::{Deserialize, Serialize};

/// What `summary.json` says of a run's equality constraints and joint limits, one
/// observation at a time: each equality's largest and RMS |Z_d - Z| while the task
/// runs, and each joint's smallest margin to its limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstraintStats {
    functions: [Option<KinematicFunction>; MAX_EQUALITIES],
    error_max: [f64; MAX_EQUALITIES],
    error_sq_sum: [f64; MAX_EQUALITIES],
    tracking_rows: u64,
    /// How many joints have limits: the arm's, or none.
    limited: usize,
    margin: [f64; MAX_LINKS],
    /// `[avoidance] enabled`: whether the obstacles were constraints or only measured.
    avoiding: bool,
}

impl Default for ConstraintStats {
    fn default() -> Self {
        ConstraintStats::new(std::iter::empty(), 0)
    }
}

/// One equality constraint's tracking error over a run, as `summary.json` gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EqualityError {
    /// `link 4's absolute angle`, ...
    pub function: String,
    /// Of the errors: `rad` for an angle, `m` for a coordinate.
    pub unit: String,
    pub error_max: f64,
    pub error_rms: f64,
}

impl ConstraintStats {
    /// An empty tally of what `monitor` observes of its equalities and limits.
    pub fn of<const N: usize, const D: usize, K: Kinematics<D, N>>(monitor: &SafetyMonitor<N, D, K>) -> Self {
        ConstraintStats {
            avoiding: monitor.avoiding(),
            ..ConstraintStats::new(monitor.equality_functions(), monitor.limited_joints())
        }
    }

    /// For the equalities `functions` and, if `limited` > 0, that many joints' limits.
    pub fn new(functions: impl Iterator<Item = KinematicFunction>, limited: usize) -> Self {
        let mut all = [None; MAX_EQUALITIES];
        for (slot, f) in all.iter_mut().zip(functions) {
            *slot = Some(f);
        }
        ConstraintStats {
            functions: all,
            error_max: [0.0; MAX_EQUALITIES],
            error_sq_sum: [0.0; MAX_EQUALITIES],
            tracking_rows: 0,
            limited,
            margin: [f64::INFINITY; MAX_LINKS],
            avoiding: true,
        }
    }

    pub fn add(&mut self, tracking: bool, seen: &Observation) {
        if tracking {
            self.tracking_rows += 1;
            for i in 0..MAX_EQUALITIES {
                let e = (seen.z_d[i] - seen.z[i]).abs();
                self.error_max[i] = self.error_max[i].max(e);
                self.error_sq_sum[i] += e * e;
            }
        }
        for (m, s) in self.margin.iter_mut().zip(&seen.limit_margin).take(self.limited) {
            *m = m.min(*s);
        }
    }

    /// The smallest margin of any joint, rad; infinite without limits.
    pub fn min_margin(&self) -> f64 {
        self.margin.iter().fold(f64::INFINITY, |a, b| a.min(*b))
    }

    /// Each equality constraint's errors, in the scenario's order.
    pub fn equalities(&self) -> Vec<EqualityError> {
        let rows = self.tracking_rows.max(1) as f64;
        (0..MAX_EQUALITIES)
            .filter_map(|i| {
                let f = self.functions[i]?;
                let unit = if matches!(f, KinematicFunction::PointCoordinate { .. }) { "m" } else { "rad" };
                Some(EqualityError {
                    function: f.to_string(),
                    unit: unit.into(),
                    error_max: self.error_max[i],
                    error_rms: (self.error_sq_sum[i] / rows).sqrt(),
                })
            })
            .collect()
    }

    /// Whether the obstacles were constraints (`[avoidance] enabled`).
    pub fn avoiding(&self) -> bool {
        self.avoiding
    }

    /// Each joint's smallest margin to its limits, rad (negative: passed); `None`
    /// without limits.
    pub fn margins(&self) -> Option<Vec<f64>> {
        (self.limited > 0).then(|| self.margin[..self.limited].to_vec())
    }
}
