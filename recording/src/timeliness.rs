//! How timely a three-process run's torques were, from the driver's own states: the
//! longest streak of missed cycles, the worst success rate over 100 cycles (libfranka's
//! `control_command_success_rate`), and how long each peer kept a cycle waiting. Plain
//! bookkeeping fed the states and statuses the supervisor validated; no clock, no
//! allocation (README, "The miss tolerance").

use serde::{Deserialize, Serialize};

/// The window of the success rate, cycles.
pub const RATE_WINDOW: u32 = 100;
/// States whose publication time is kept, to time the controller's longest silence.
const PUBLISHED_RING: usize = 1024;

/// What summary.json says of the run's timeliness.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Timeliness {
    /// The longest run of cycles in a row whose torque did not come in time.
    pub longest_miss_streak: u64,
    /// When that streak began (sim time, s); null if no cycle missed.
    pub longest_miss_streak_time_s: Option<f64>,
    /// The lowest share of the last 100 cycles whose torque came in time.
    pub worst_success_rate_100: f64,
    /// The plant's (driver's) latest wake-up past its cycle's due time, ms, and when.
    pub driver_longest_late_ms: f64,
    pub driver_longest_late_time_s: Option<f64>,
    /// The longest a state waited for the controller's answer, ms (from its publication
    /// to the torque the driver took, or, over states left unanswered, to the next one
    /// answered), and when.
    pub controller_longest_wait_ms: f64,
    pub controller_longest_wait_time_s: Option<f64>,
}

/// The bookkeeping behind [`Timeliness`].
#[derive(Debug, Clone)]
pub struct TimelinessTracker {
    out: Timeliness,
    prev_misses: Option<u64>,
    /// Bit i: cycle k - i missed (the latest [`RATE_WINDOW`] cycles).
    window: u128,
    streak: u64,
    streak_start_s: f64,
    /// (seq, published_ns, sim_time_s) of recent states, by seq modulo the ring.
    published: [(u64, u64, f64); PUBLISHED_RING],
    answered: Option<u64>,
    /// An answer after a silence whose state had not been read yet: (first left, answered).
    pending: Option<(u64, u64)>,
    prev_sim_time_s: f64,
}

impl Default for TimelinessTracker {
    fn default() -> Self {
        TimelinessTracker {
            out: Timeliness { worst_success_rate_100: 1.0, ..Timeliness::default() },
            prev_misses: None,
            window: 0,
            streak: 0,
            streak_start_s: 0.0,
            published: [(u64::MAX, 0, 0.0); PUBLISHED_RING],
            answered: None,
            pending: None,
            prev_sim_time_s: 0.0,
        }
    }
}

impl TimelinessTracker {
    /// A valid, cycling state (each one once, in order). `deadline_misses` is the
    /// driver's running count; the miss it adds in state k is cycle k - 1's (whose
    /// torque did not come). Returns the controller's silence that this state ends, if
    /// its answer was read before it.
    pub fn on_state(
        &mut self,
        seq: u64,
        sim_time_s: f64,
        published_ns: u64,
        s: StateTiming,
    ) -> Option<Silence> {
        self.published[(seq as usize) % PUBLISHED_RING] = (seq, published_ns, sim_time_s);
        let missed = self.prev_misses.is_some_and(|p| s.deadline_misses > p);
        self.prev_misses = Some(s.deadline_misses);
        let prev_t = std::mem::replace(&mut self.prev_sim_time_s, sim_time_s);
        if seq > 0 {
            self.cycle(missed, prev_t);
            // The previous cycle's torque, as the driver took it.
            if s.prev_rtt_ns > 0 {
                self.waited(s.prev_rtt_ns, prev_t);
            }
        }
        let late_ms = s.wake_lateness_ns as f64 / 1e6;
        if late_ms > self.out.driver_longest_late_ms {
            self.out.driver_longest_late_ms = late_ms;
            self.out.driver_longest_late_time_s = Some(sim_time_s);
        }
        match self.pending {
            Some((first, answered)) if answered == seq => {
                self.pending = None;
                self.silence(first, seq)
            }
            _ => None,
        }
    }

    fn cycle(&mut self, missed: bool, t: f64) {
        self.window = (self.window << 1) | u128::from(missed);
        let mask = (1u128 << RATE_WINDOW) - 1;
        let misses = (self.window & mask).count_ones();
        // Whole cycles over the window, so 93 of 100 reads 0.93, not 0.9299999999999999.
        let rate = f64::from(RATE_WINDOW.saturating_sub(misses)) / f64::from(RATE_WINDOW);
        self.out.worst_success_rate_100 = self.out.worst_success_rate_100.min(rate);
        if missed {
            if self.streak == 0 {
                self.streak_start_s = t;
            }
            self.streak += 1;
            if self.streak > self.out.longest_miss_streak {
                self.out.longest_miss_streak = self.streak;
                self.out.longest_miss_streak_time_s = Some(self.streak_start_s);
            }
        } else {
            self.streak = 0;
        }
    }

    fn waited(&mut self, ns: u64, t: f64) {
        let ms = ns as f64 / 1e6;
        if ms > self.out.controller_longest_wait_ms {
            self.out.controller_longest_wait_ms = ms;
            self.out.controller_longest_wait_time_s = Some(t);
        }
    }

    /// The controller answered state `seq`. If it left states unanswered since its last
    /// answer, returns that silence: from the first state it left to the one it answered
    /// (or, if that state is not read yet, [`TimelinessTracker::on_state`] does).
    pub fn on_answer(&mut self, seq: u64) -> Option<Silence> {
        let prev = self.answered.replace(self.answered.map_or(seq, |a| a.max(seq)));
        let first = prev? + 1;
        if seq <= first {
            return None;
        }
        if self.publication(seq).is_none() {
            self.pending = Some((first, seq));
            return None;
        }
        self.silence(first, seq)
    }

    fn silence(&mut self, first: u64, answered: u64) -> Option<Silence> {
        let (from, to) = (self.publication(first)?, self.publication(answered)?);
        let silence = Silence { from_ns: from.0, to_ns: to.0, at_s: from.1, states: answered - first };
        self.waited(silence.to_ns.saturating_sub(silence.from_ns), silence.at_s);
        Some(silence)
    }

    /// When state `seq` was published and its sim time, if it is still in the ring.
    pub fn publication(&self, seq: u64) -> Option<(u64, f64)> {
        let (s, ns, t) = self.published[(seq as usize) % PUBLISHED_RING];
        (s == seq).then_some((ns, t))
    }

    pub fn summary(&self) -> Timeliness {
        self.out
    }

    /// The current streak of missed cycles.
    pub fn streak(&self) -> u64 {
        self.streak
    }
}

/// What a state carries of its cycle's timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateTiming {
    pub deadline_misses: u64,
    pub wake_lateness_ns: u64,
    pub prev_rtt_ns: u64,
    pub period_s: f64,
}

/// States the controller left unanswered: from the first one's publication to the
/// publication of the one it answered next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Silence {
    pub from_ns: u64,
    pub to_ns: u64,
    /// The first unanswered state's sim time, s.
    pub at_s: f64,
    pub states: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: f64 = 0.001;

    fn timing(misses: u64) -> StateTiming {
        StateTiming { deadline_misses: misses, wake_lateness_ns: 0, prev_rtt_ns: 20_000, period_s: P }
    }

    /// Feeds `n` states from `k0`, each missing (or not) its torque as `missed(k)` says.
    fn feed(t: &mut TimelinessTracker, misses: &mut u64, k0: u64, n: u64, missed: impl Fn(u64) -> bool) {
        for k in k0..k0 + n {
            if k > 0 && missed(k - 1) {
                *misses += 1;
            }
            t.on_state(k, k as f64 * P, 1_000_000 * k, timing(*misses));
        }
    }

    #[test]
    fn the_longest_streak_and_the_worst_rate_over_100_cycles() {
        let mut t = TimelinessTracker::default();
        let mut misses = 0;
        // Cycles 200..205 miss (5 in a row), then 250 and 260 (streaks of 1).
        feed(&mut t, &mut misses, 0, 1000, |k| (200..205).contains(&k) || k == 250 || k == 260);
        let s = t.summary();
        assert_eq!(s.longest_miss_streak, 5);
        assert_eq!(s.longest_miss_streak_time_s, Some(200.0 * P), "cycle 200's own time");
        // 250 and 260 fall within 100 cycles of 200..205: 7 misses in the worst window.
        assert!((s.worst_success_rate_100 - 0.93).abs() < 1e-12, "{}", s.worst_success_rate_100);
        assert_eq!(t.streak(), 0);
    }

    #[test]
    fn a_run_without_misses_reads_as_such() {
        let mut t = TimelinessTracker::default();
        feed(&mut t, &mut 0, 0, 300, |_| false);
        let s = t.summary();
        assert_eq!((s.longest_miss_streak, s.longest_miss_streak_time_s), (0, None));
        assert_eq!(s.worst_success_rate_100, 1.0);
        assert!((s.controller_longest_wait_ms - 0.02).abs() < 1e-12);
    }

    #[test]
    fn a_silence_of_the_controller_is_timed_from_the_first_state_it_left() {
        let mut t = TimelinessTracker::default();
        feed(&mut t, &mut 0, 0, 50, |_| false);
        assert_eq!(t.on_answer(10), None, "the first answer sets the mark");
        assert_eq!(t.on_answer(11), None, "the next state: no silence");
        let s = t.on_answer(40).expect("states 12..39 unanswered");
        assert_eq!((s.from_ns, s.to_ns, s.states), (12_000_000, 40_000_000, 28));
        assert!((s.at_s - 0.012).abs() < 1e-12);
        assert!((t.summary().controller_longest_wait_ms - 28.0).abs() < 1e-9);
        // An answer older than the last one (reordered) is no silence.
        assert_eq!(t.on_answer(39), None);
        // An answer read before its state: the state ends the silence.
        assert_eq!(t.on_answer(60), None);
        let s = t.on_state(50, 0.05, 50_000_000, timing(0));
        assert_eq!(s, None, "not yet the answered state");
        for k in 51..60 {
            t.on_state(k, k as f64 * P, k * 1_000_000, timing(0));
        }
        let s = t.on_state(60, 0.06, 60_000_000, timing(0)).expect("state 60 ends it");
        assert_eq!((s.from_ns, s.to_ns, s.states), (41_000_000, 60_000_000, 19));
        // A state that left the ring is not timed.
        feed(&mut t, &mut 0, 61, 2000, |_| false);
        assert_eq!(t.on_answer(2000), None);
    }

    #[test]
    fn the_latest_wake_up_of_the_driver_is_kept_with_its_time() {
        let mut t = TimelinessTracker::default();
        for (k, late) in [(0u64, 10_000u64), (1, 2_500_000), (2, 30_000)] {
            let s = StateTiming { wake_lateness_ns: late, ..timing(0) };
            t.on_state(k, k as f64 * P, k * 1_000_000, s);
        }
        let s = t.summary();
        assert!((s.driver_longest_late_ms - 2.5).abs() < 1e-12);
        assert_eq!(s.driver_longest_late_time_s, Some(0.001));
    }
}
