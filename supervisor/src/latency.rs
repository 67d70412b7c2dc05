//! Latency histograms of a run (SPEC section 6): rtt, compute and wake lateness, in
//! nanoseconds, written as HdrHistogram percentile-distribution text (`.hgrm`).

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
        for v in h.iter_quantiles(5) {
            let q = v.quantile_iterated_to();
            let value = v.value_iterated_to() as f64 / 1e3;
            if q < 1.0 {
                let _ = writeln!(
                    out,
                    "{value:>12.3} {q:>14.12} {:>10} {:>14.2}",
                    cumulative(h, v.value_iterated_to()),
                    1.0 / (1.0 - q)
                );
            } else {
                let _ =
                    writeln!(out, "{value:>12.3} {q:>14.12} {:>10}", cumulative(h, v.value_iterated_to()));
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

fn cumulative(h: &Histogram<u64>, upto: u64) -> u64 {
    h.iter_recorded().take_while(|v| v.value_iterated_to() <= upto).map(|v| v.count_at_value()).sum()
}

/// The three series of a realtime run.
#[derive(Debug, Clone)]
pub struct LatencyRecorder {
    pub rtt: Series,
    pub compute: Series,
    pub wake_lateness: Series,
}

impl Default for LatencyRecorder {
    fn default() -> Self {
        LatencyRecorder {
            rtt: Series::new("rtt"),
            compute: Series::new("compute"),
            wake_lateness: Series::new("wake_lateness"),
        }
    }
}

impl LatencyRecorder {
    /// The figures a valid state carries about its cycle and the one before it.
    pub fn record(&mut self, s: &ipc_types::JointState, realtime: bool, period_ns: u64) {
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
}
