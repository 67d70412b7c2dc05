//! Latency histograms of a run (docs/architecture.md, "Results of a run"): rtt, compute
//! and wake lateness, in nanoseconds, written as HdrHistogram percentile-distribution
//! text (`.hgrm`).

use crate::results::{Latency, Percentiles};
use hdrhistogram::Histogram;
use std::fmt::Write as _;
use std::path::Path;

/// Largest value recorded, ns (10 s); anything above is clamped to it.
const HIGHEST_NS: u64 = 10_000_000_000;

#[derive(Debug, Clone)]
pub struct Series {
    pub name: &'static str,
    pub hist: Histogram<u64>,
}

impl Series {
    pub fn new(name: &'static str) -> Self {
        let hist = Histogram::new_with_bounds(1, HIGHEST_NS, 3).expect("static bounds are valid");
        Series { name, hist }
    }

    pub fn record(&mut self, ns: u64) {
        self.hist.saturating_record(ns.clamp(1, HIGHEST_NS));
    }

    /// Records a value measured once per `interval_ns` cycle, correcting for
    /// coordinated omission: a value longer than the interval delayed the cycles behind
    /// it, so each of those is counted too (value - interval, value - 2 interval, ...).
    pub fn record_periodic(&mut self, ns: u64, interval_ns: u64) {
        let _ = self.hist.record_correct(ns.clamp(1, HIGHEST_NS), interval_ns);
    }

    /// Adds every value of `other` (same bounds), e.g. a series measured in rounds.
    pub fn merge(&mut self, other: &Series) {
        let _ = self.hist.add(&other.hist);
    }

    pub fn percentiles(&self) -> Percentiles {
        let us = |q: f64| self.hist.value_at_quantile(q) as f64 / 1e3;
        Percentiles {
            p50: us(0.5),
            p90: us(0.9),
            p99: us(0.99),
            p999: us(0.999),
            p9999: us(0.9999),
            max: self.hist.max() as f64 / 1e3,
            count: self.hist.len(),
        }
    }

    /// The percentile distribution in HdrHistogram's text format, values in
    /// microseconds (as `HistogramLogProcessor` prints with a scaling ratio of 1000).
    pub fn hgrm(&self) -> String {
        let h = &self.hist;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{:>12} {:>14} {:>10} {:>14}\n",
            "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
        );
        // The count up to each line, summed as the lines go (recounting the histogram per
        // line took milliseconds at the end of every run).
        let mut total = 0;
        for v in h.iter_quantiles(5) {
            total += v.count_since_last_iteration();
            let q = v.quantile_iterated_to();
            let value = v.value_iterated_to() as f64 / 1e3;
            if q < 1.0 {
                let _ = writeln!(out, "{value:>12.3} {q:>14.12} {total:>10} {:>14.2}", 1.0 / (1.0 - q));
            } else {
                let _ = writeln!(out, "{value:>12.3} {q:>14.12} {total:>10}");
            }
        }
        let _ = writeln!(
            out,
            "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
            h.mean() / 1e3,
            h.stdev() / 1e3
        );
        let _ =
            writeln!(out, "#[Max     = {:>12.3}, Total count    = {:>12}]", h.max() as f64 / 1e3, h.len());
        let _ =
            writeln!(out, "#[Buckets = {:>12}, SubBuckets     = {:>12}]", h.buckets(), h.distinct_values());
        out
    }
}

/// One cycle as the states of a run told it (the latency tool's per-cycle record, so a
/// stall can be found in time). State k carries cycle k's wake lateness and overrun
/// count, and cycle k-1's rtt, compute and deadline-miss count: those are filled in
/// when state k+1 comes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CycleSample {
    pub seq: u64,
    /// When the cycle was due, monotonic ns (0 in lockstep).
    pub due_ns: u64,
    pub wake_lateness_ns: u64,
    /// `None`: no torque came (a miss), or the run ended before the next state.
    pub rtt_ns: Option<u64>,
    pub compute_ns: Option<u64>,
    /// This cycle's torque did not arrive by the deadline.
    pub missed: bool,
    /// The driver itself started this cycle more than a period late.
    pub overrun: bool,
}

/// Per-cycle samples in a buffer reserved once: recording never allocates, and cycles
/// beyond the reserved capacity are counted, not kept.
#[derive(Debug, Clone, Default)]
pub struct CycleTrace {
    pub cycles: Vec<CycleSample>,
    /// Cycles that did not fit.
    pub dropped: u64,
    /// Cumulative counts of the last state, to tell which cycle added to them.
    last_misses: u64,
    last_overruns: u64,
}

impl CycleTrace {
    pub fn with_capacity(cycles: usize) -> CycleTrace {
        CycleTrace { cycles: Vec::with_capacity(cycles), ..Default::default() }
    }

    fn record(&mut self, s: &ipc_types::JointState) {
        if let Some(prev) = self.cycles.last_mut().filter(|p| p.seq + 1 == s.seq) {
            prev.rtt_ns = (s.prev_rtt_ns > 0).then_some(s.prev_rtt_ns);
            prev.compute_ns = (s.prev_rtt_ns > 0).then_some(s.prev_compute_ns);
            prev.missed = s.deadline_misses > self.last_misses;
        }
        let overrun = s.overruns > self.last_overruns;
        (self.last_misses, self.last_overruns) = (s.deadline_misses, s.overruns);
        if self.cycles.len() == self.cycles.capacity() {
            self.dropped += 1;
            return;
        }
        self.cycles.push(CycleSample {
            seq: s.seq,
            due_ns: s.due_ns,
            wake_lateness_ns: s.wake_lateness_ns,
            rtt_ns: None,
            compute_ns: None,
            missed: false,
            overrun,
        });
    }
}

/// The three series of a realtime run, and, when asked for, every cycle.
#[derive(Debug, Clone)]
pub struct LatencyRecorder {
    pub rtt: Series,
    pub compute: Series,
    pub wake_lateness: Series,
    /// Empty (capacity 0) unless made with [`LatencyRecorder::with_trace`].
    pub trace: CycleTrace,
}

impl Default for LatencyRecorder {
    fn default() -> Self {
        LatencyRecorder {
            rtt: Series::new("rtt"),
            compute: Series::new("compute"),
            wake_lateness: Series::new("wake_lateness"),
            trace: CycleTrace::default(),
        }
    }
}

impl LatencyRecorder {
    /// Also keeps up to `cycles` cycles one by one (reserved here, once).
    pub fn with_trace(cycles: usize) -> Self {
        LatencyRecorder { trace: CycleTrace::with_capacity(cycles), ..Default::default() }
    }

    /// The figures a valid state carries about its cycle and the one before it.
    pub fn record(&mut self, s: &ipc_types::JointState, realtime: bool, period_ns: u64) {
        if self.trace.cycles.capacity() > 0 {
            self.trace.record(s);
        }
        // State 0 has no cycle before it; a cycle whose torque never came has no rtt.
        if s.seq > 0 && s.prev_rtt_ns > 0 {
            if realtime {
                self.rtt.record_periodic(s.prev_rtt_ns, period_ns);
            } else {
                self.rtt.record(s.prev_rtt_ns);
            }
            self.compute.record(s.prev_compute_ns);
        }
        if realtime {
            // Measured against the absolute schedule: every cycle a stall delayed wakes
            // late by its own amount and is recorded as such.
            self.wake_lateness.record(s.wake_lateness_ns);
        }
    }

    pub fn summary(&self) -> Latency {
        Latency {
            rtt: self.rtt.percentiles(),
            compute: self.compute.percentiles(),
            wake_lateness: self.wake_lateness.percentiles(),
        }
    }

    /// `DIR/latency/<series>.hgrm`.
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        let dir = dir.join("latency");
        std::fs::create_dir_all(&dir)?;
        for s in [&self.rtt, &self.compute, &self.wake_lateness] {
            std::fs::write(dir.join(format!("{}.hgrm", s.name)), s.hgrm())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stalled_cycle_counts_against_the_cycles_it_delayed() {
        let mut s = Series::new("rtt");
        for _ in 0..96 {
            s.record_periodic(100_000, 1_000_000);
        }
        s.record_periodic(5_000_000, 1_000_000); // a 5 ms stall at a 1 ms period
                                                 // ...adds the 4, 3, 2 and 1 ms that the next cycles waited.
        assert_eq!(s.hist.len(), 101);
        assert!(s.percentiles().p99 >= 4000.0 - 5.0, "{:?}", s.percentiles());
    }

    fn state(seq: u64, rtt: u64, misses: u64, overruns: u64) -> ipc_types::JointState {
        ipc_types::JointState {
            seq,
            due_ns: 1_000 + seq * 1_000_000,
            wake_lateness_ns: 10 + seq,
            prev_rtt_ns: rtt,
            prev_compute_ns: rtt / 10,
            deadline_misses: misses,
            overruns,
            ..Default::default()
        }
    }

    #[test]
    fn the_trace_puts_each_figure_on_its_own_cycle_and_never_grows() {
        let mut l = LatencyRecorder::with_trace(3);
        let ptr = l.trace.cycles.as_ptr();
        // Cycle 1's torque never came (state 2: rtt 0, one miss); cycle 2 overran.
        for s in [state(0, 0, 0, 0), state(1, 500, 0, 0), state(2, 0, 1, 1), state(3, 700, 1, 1)] {
            l.record(&s, true, 1_000_000);
        }
        let c = &l.trace.cycles;
        assert_eq!((c.len(), l.trace.dropped), (3, 1));
        assert_eq!(c.as_ptr(), ptr, "the reserved buffer was reallocated");
        assert_eq!(c.iter().map(|c| c.seq).collect::<Vec<_>>(), [0, 1, 2]);
        assert_eq!(c.iter().map(|c| c.rtt_ns).collect::<Vec<_>>(), [Some(500), None, Some(700)]);
        assert_eq!(c[2].compute_ns, Some(70));
        assert_eq!(c.iter().map(|c| c.missed).collect::<Vec<_>>(), [false, true, false]);
        assert_eq!(c.iter().map(|c| c.overrun).collect::<Vec<_>>(), [false, false, true]);
        assert_eq!(c[1].wake_lateness_ns, 11);
        assert_eq!(l.wake_lateness.hist.len(), 4, "the histograms still see every state");
    }

    #[test]
    fn without_a_trace_nothing_is_kept() {
        let mut l = LatencyRecorder::default();
        l.record(&state(0, 0, 0, 0), true, 1_000_000);
        assert!(l.trace.cycles.is_empty() && l.trace.dropped == 0);
    }

    #[test]
    fn percentiles_are_in_microseconds_and_the_hgrm_ends_at_the_max() {
        let mut s = Series::new("rtt");
        for ns in (1..=1000).map(|i| i * 1000) {
            s.record(ns);
        }
        let p = s.percentiles();
        assert_eq!(p.count, 1000);
        assert!((p.p50 - 500.0).abs() <= 1.0, "{p:?}");
        assert!((p.max - 1000.0).abs() <= 1.0);
        let text = s.hgrm();
        assert!(text.starts_with("       Value     Percentile TotalCount 1/(1-Percentile)"));
        assert!(text.contains("#[Max     =     1000."), "{text}");
        let last_row = text.lines().rfind(|l| !l.starts_with('#') && !l.trim().is_empty()).unwrap();
        assert!(last_row.contains("1.000000000000"), "{last_row}");
    }

    #[test]
    fn each_hgrm_line_counts_every_value_up_to_its_own() {
        let mut s = Series::new("rtt");
        let mut x = 12_345u64;
        for _ in 0..20_000 {
            // A spread like a run's: mostly tens of microseconds, now and then milliseconds.
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            s.record(if x % 100 < 2 { x % 5_000_000 } else { 5_000 + x % 60_000 });
        }
        let h = &s.hist;
        let counted: Vec<u64> = s
            .hgrm()
            .lines()
            .skip(2)
            .take_while(|l| !l.starts_with('#'))
            .map(|l| l.split_whitespace().nth(2).unwrap().parse().unwrap())
            .collect();
        let recounted: Vec<u64> = h
            .iter_quantiles(5)
            .map(|v| {
                let upto = v.value_iterated_to();
                h.iter_recorded()
                    .take_while(|r| r.value_iterated_to() <= upto)
                    .map(|r| r.count_at_value())
                    .sum()
            })
            .collect();
        assert_eq!(counted, recounted);
        assert_eq!(counted.last(), Some(&20_000));
    }
}
