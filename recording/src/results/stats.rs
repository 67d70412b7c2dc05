//! What `summary.json` says of the rows, accumulated one row at a time ([`RunStats`]),
//! and of an aborted run's two phases apart ([`Phases`]).

use crate::constraint_stats::ConstraintStats;
use crate::trajectory::CycleRecord;
use serde::{Deserialize, Serialize};

/// The closest approach of any link to any obstacle surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    pub clearance: f64,
    pub t: f64,
    /// 0-based.
    pub link: usize,
}

impl Closest {
    /// `closest` becomes row `r`'s clearance if that is finite and nearer. Strictly
    /// nearer: on a tie the earliest row stays, as a `min_by` over all rows would.
    fn keep_nearer(closest: &mut Option<Closest>, r: &CycleRecord) {
        if r.min_clearance.is_finite()
            && closest.is_none_or(|c| r.min_clearance.total_cmp(&c.clearance).is_lt())
        {
            *closest = Some(Closest { clearance: r.min_clearance, t: r.t, link: r.min_clearance_link });
        }
    }
}

/// What `summary.json` says about the rows, accumulated one row at a time: bounded
/// memory for any duration, and the same accumulator serves a run in progress and a
/// CSV read back from disk. The definitions are those of docs/architecture.md,
/// "Results of a run": tracking error over the rows where the task ran, the first
/// smallest finite clearance, the largest active count and absolute torque over all rows.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunStats {
    pub cycles: u64,
    /// Time of the last row.
    pub last_t: Option<f64>,
    pub tracking_rows: u64,
    pub tracking_error_max: f64,
    /// Sum of squared tracking errors, in row order.
    pub tracking_error_sq_sum: f64,
    pub closest: Option<Closest>,
    pub max_active: usize,
    pub peak_torque: f64,
    /// The same figures for the rows while the task ran and for the rows after an abort,
    /// while the arm braked (docs/architecture.md, "Results of a run").
    pub tracking_phase: PhaseStats,
    pub braking_phase: PhaseStats,
    /// The largest tracking error in the first second, while the adaptive gains build
    /// up; and the largest, the sum of squares and the count of the rows from then on.
    pub start_error_max: f64,
    pub settled_error_max: f64,
    pub settled_error_sq_sum: f64,
    pub settled_rows: u64,
    /// Equality-constraint errors and joint-limit margins (not columns of the CSV: a
    /// summary rebuilt from it sees the rows' angles through the run's scenario).
    pub constraints: ConstraintStats,
}

impl RunStats {
    pub fn add(&mut self, r: &CycleRecord) {
        self.cycles += 1;
        self.last_t = Some(r.t);
        if r.tracking {
            let e = r.tracking_error();
            self.tracking_rows += 1;
            self.tracking_error_max = self.tracking_error_max.max(e);
            self.tracking_error_sq_sum += e * e;
            if r.t < 1.0 {
                self.start_error_max = self.start_error_max.max(e);
            } else {
                self.settled_error_max = self.settled_error_max.max(e);
                self.settled_error_sq_sum += e * e;
                self.settled_rows += 1;
            }
        }
        Closest::keep_nearer(&mut self.closest, r);
        self.max_active = self.max_active.max(r.active);
        self.peak_torque = r.tau().iter().fold(self.peak_torque, |m, t| m.max(t.abs()));
        if r.tracking { &mut self.tracking_phase } else { &mut self.braking_phase }.add(r);
    }

    pub fn tracking_error_rms(&self) -> f64 {
        rms(self.tracking_error_sq_sum, self.tracking_rows)
    }
}

/// One phase of a run, accumulated a row at a time: its rows, its first row's time, its
/// closest approach, its largest c and its tracking errors.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PhaseStats {
    pub rows: u64,
    pub from_t: Option<f64>,
    pub closest: Option<Closest>,
    pub max_active: usize,
    pub error_max: f64,
    pub error_sq_sum: f64,
}

impl PhaseStats {
    fn add(&mut self, r: &CycleRecord) {
        self.rows += 1;
        self.from_t.get_or_insert(r.t);
        Closest::keep_nearer(&mut self.closest, r);
        self.max_active = self.max_active.max(r.active);
        let e = r.tracking_error();
        self.error_max = self.error_max.max(e);
        self.error_sq_sum += e * e;
    }

    fn summary(&self) -> PhaseSummary {
        PhaseSummary {
            cycles: self.rows,
            from_s: self.from_t.unwrap_or(0.0),
            min_clearance_m: self.closest.map(|c| c.clearance),
            min_clearance_time_s: self.closest.map(|c| c.t),
            min_clearance_link: self.closest.map(|c| c.link + 1),
            max_active_constraints: self.max_active,
            tracking_error_max_m: self.error_max,
            tracking_error_rms_m: rms(self.error_sq_sum, self.rows),
        }
    }
}

/// What an aborted run's `summary.json` says of each phase apart (`phases`): the
/// tracking before the abort and the braking after it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Phases {
    pub tracking: PhaseSummary,
    pub braking: PhaseSummary,
}

/// One phase of an aborted run: its cycles and the time of its first, its closest
/// approach, its largest c and the distance from X to X_d (while braking, X_d moves on
/// as the arm stops).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseSummary {
    pub cycles: u64,
    pub from_s: f64,
    pub min_clearance_m: Option<f64>,
    pub min_clearance_time_s: Option<f64>,
    /// 1-based.
    pub min_clearance_link: Option<usize>,
    pub max_active_constraints: usize,
    pub tracking_error_max_m: f64,
    pub tracking_error_rms_m: f64,
}

impl RunStats {
    /// Both phases apart, if the arm braked after an abort; `None` for a run that
    /// tracked to its end, whose summary is then what it was before phases were told
    /// apart.
    pub fn phases(&self) -> Option<Phases> {
        (self.braking_phase.rows > 0).then(|| Phases {
            tracking: self.tracking_phase.summary(),
            braking: self.braking_phase.summary(),
        })
    }
}

/// The root mean square of `n` values whose squares sum to `squares`; 0 of none.
pub(super) fn rms(squares: f64, n: u64) -> f64 {
    if n == 0 {
        0.0
    } else {
        (squares / n as f64).sqrt()
    }
}
