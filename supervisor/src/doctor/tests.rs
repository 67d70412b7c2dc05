//! The doctor's verdicts on made-up probes, and its settling rule.

use super::*;

const ALL: u32 = rt_granted::PINNED | rt_granted::SCHED_FIFO | rt_granted::MLOCKALL;

/// A core over 3 s with `steal_ms` of steal and its worst stall `gap_ms` long.
fn core(core: usize, steal_ms: u64, streak: u64, gap_ms: u64) -> CoreProbe {
    CoreProbe {
        core,
        granted: ALL,
        cycles: 3000,
        wake_p50_ns: 40_000,
        wake_p99_ns: 160_000,
        wake_max_ns: gap_ms.saturating_sub(1) * PERIOD_NS,
        late_cycles: streak,
        longest_late_streak: streak,
        longest_gap_ns: gap_ms * PERIOD_NS,
        times: CoreTimes {
            busy_ns: 100_000_000,
            idle_ns: (2_900 - steal_ms) * 1_000_000,
            steal_ns: steal_ms * 1_000_000,
        },
        run_delay_ns: Some(0),
        cpufreq_governor: None,
    }
}

fn probe_of(cores: Vec<CoreProbe>) -> Probe {
    Probe {
        window: Duration::from_secs(3),
        max_missed: 20,
        fifo_priority: FIFO_PRIORITY,
        cores,
        rt_throttling: Some(RtThrottling { runtime_us: Some(950_000), period_us: 1_000_000 }),
        cpuidle_driver: Some("intel_idle".into()),
        cpuidle_governor: Some("menu".into()),
        guest_halt_poll_ns: None,
        busy: Vec::new(),
    }
}

#[test]
fn a_quiet_machine_holds_the_cycle() {
    let p = probe_of(vec![core(0, 3, 0, 1), core(1, 6, 3, 5)]);
    let v = p.verdict();
    assert!(v.likely, "{v:?}");
    assert_eq!(
        v.sentence,
        "holds a 1 ms cycle with 20 missed cycles tolerated: likely, because the longest stall was 4 cycles \
         (5.0 ms between wakes, core 1) in 3.0 s and steal was at most 0.2% (core 1)"
    );
    assert!(v.advice.is_empty(), "{:?}", v.advice);
}

#[test]
fn a_stall_that_reaches_the_tolerance_makes_it_unlikely_and_suggests_a_tolerance() {
    // 21 ms between two wakes: 20 cycles lost, the streak of late wakes one fewer.
    let p = probe_of(vec![core(0, 3, 2, 3), core(1, 3, 19, 21)]);
    assert_eq!(p.worst_stall().map(|c| (c.core, c.longest_stall_cycles())), Some((1, 20)));
    let v = p.verdict();
    assert!(!v.likely);
    assert!(v.sentence.starts_with("holds a 1 ms cycle with 20 missed cycles tolerated: unlikely, because core 1 lost 20 cycles in a row (21.0 ms without a wake)"), "{}", v.sentence);
    assert!(!v.sentence.contains("noisy"));
    assert!(v.advice.iter().any(|a| a.contains("--mode lockstep")));
    assert!(v.advice.iter().any(|a| a.contains("--max-missed 31")), "{:?}", v.advice);
    assert!(v.advice.iter().any(|a| a.contains("isolcpus")));
    assert!(!v.advice.iter().any(|a| a.contains("settle")));
    // The same stall with a higher tolerance is likely, with a caution.
    let tolerant = Probe { max_missed: 31, ..p };
    let v = tolerant.verdict();
    assert!(v.likely, "{v:?}");
    assert!(v.advice.iter().any(|a| a.contains("over half the tolerance")));
}

#[test]
fn steal_over_five_percent_is_a_noisy_host_even_without_a_long_stall() {
    let p = probe_of(vec![core(0, 200, 0, 1), core(1, 30, 0, 1)]);
    assert_eq!(p.max_steal().map(|(c, _)| c), Some(0));
    let v = p.verdict();
    assert!(!v.likely);
    assert_eq!(
        v.sentence,
        "holds a 1 ms cycle with 20 missed cycles tolerated: unlikely, because steal took 6.7% of core 0 (a \
         noisy host)"
    );
    assert!(v.advice.iter().any(|a| a.contains("wait for the host to settle")));
    assert!(!v.advice.iter().any(|a| a.contains("--max-missed")), "no stall to tolerate");
    // Both reasons at once.
    let both = probe_of(vec![core(0, 200, 25, 26), core(1, 0, 0, 1)]);
    let v = both.verdict();
    assert!(v.sentence.contains("core 0 lost 25 cycles in a row") && v.sentence.contains("noisy host"));
}

#[test]
fn refused_settings_idle_halting_throttling_and_busy_processes_are_advised_on() {
    let mut c1 = core(1, 0, 0, 1);
    c1.granted = rt_granted::PINNED;
    let mut p = probe_of(vec![core(0, 0, 0, 1), c1]);
    p.cpuidle_driver = Some("haltpoll".into());
    p.guest_halt_poll_ns = Some(0);
    p.rt_throttling = Some(RtThrottling { runtime_us: Some(500_000), period_us: 1_000_000 });
    p.busy = vec![BusyProcess { pid: 4242, comm: "cc1plus".into(), cpu_share: 0.93 }];
    let v = p.verdict();
    assert!(v.likely, "the figures themselves are clean");
    assert!(
        v.sentence.contains("because no cycle was lost in 3.0 s (the longest gap between wakes 1.0 ms"),
        "{}",
        v.sentence
    );
    let has = |s: &str| v.advice.iter().any(|a| a.contains(s));
    assert!(has("SCHED_FIFO was refused on core 1"), "{:?}", v.advice);
    assert!(has("mlockall was refused"));
    assert!(has("guest_halt_poll_ns"));
    assert!(has("throttled to 50.0%"));
    assert!(has("cc1plus (4242) 93.0%"));
    assert!(!has("pinning to"));
    // The default throttling (95%) and an unknown poll time say nothing.
    p.rt_throttling = Some(RtThrottling { runtime_us: Some(950_000), period_us: 1_000_000 });
    p.guest_halt_poll_ns = None;
    let v = p.verdict();
    assert!(!v.advice.iter().any(|a| a.contains("throttled") || a.contains("guest_halt_poll_ns")));
}

#[test]
fn the_table_and_json_carry_the_figures_and_the_verdict() {
    let p = probe_of(vec![core(0, 3, 0, 1), core(1, 6, 3, 5)]);
    let table = p.table();
    for needle in [
        "core 0",
        "core 1",
        "wake lateness p99 (us)",
        "160.0",
        "steal (% of the core)",
        "0.2",
        "RT throttling: 950000 of every 1000000 us (95.0%)",
        "cpuidle: driver intel_idle",
    ] {
        assert!(table.contains(needle), "{needle} not in\n{table}");
    }
    assert!(table
        .lines()
        .any(|l| l.starts_with("verdict: holds a 1 ms cycle with 20 missed cycles tolerated: likely")));
    let json = p.to_json();
    assert_eq!(json["cores"][1]["longest_stall_cycles"], 4);
    assert_eq!(json["cores"][0]["wake_lateness_us"]["p99"], 160.0);
    assert_eq!(json["verdict"]["likely"], true);
    assert_eq!(json["rt_throttling"]["runtime_us"], 950_000);
}

#[test]
fn quantiles_are_nearest_rank() {
    let v: Vec<u64> = (1..=100).collect();
    assert_eq!(quantile(&v, 0.5), 50);
    assert_eq!(quantile(&v, 0.99), 99);
    assert_eq!(quantile(&v, 1.0), 100);
    assert_eq!(quantile(&[7], 0.99), 7);
    assert_eq!(quantile(&[], 0.5), 0);
}

#[test]
fn settling_probes_until_steal_falls_and_no_longer_than_asked() {
    let steals = [300, 200, 30, 0];
    let mut i = 0;
    let mut clock = Duration::ZERO;
    let settled = settle_by(
        Duration::from_secs(60),
        0.02,
        || {
            let s = steals[i.min(steals.len() - 1)];
            i += 1;
            Ok(probe_of(vec![core(0, s, 0, 1), core(1, 0, 0, 1)]))
        },
        || {
            clock += Duration::from_secs(3);
            clock
        },
    )
    .expect("constructed probes");
    assert!(settled.settled);
    assert_eq!(settled.probes, 3, "30 ms of steal in 3 s is 1%, under 2%");
    assert_eq!(settled.note(), "waited 9.0 s (3 probes) for steal to fall to 2.0% or under: now 1.0%");

    let mut clock = Duration::ZERO;
    let noisy = settle_by(
        Duration::from_secs(10),
        0.02,
        || Ok(probe_of(vec![core(0, 300, 0, 1)])),
        || {
            clock += Duration::from_secs(3);
            clock
        },
    )
    .expect("constructed probes");
    assert!(!noisy.settled);
    assert_eq!(noisy.probes, 4, "stops once max_wait has passed");
    assert!(noisy.note().starts_with("steal still 10.0% after 12.0 s (4 probes"), "{}", noisy.note());

    let quiet = settle_by(Duration::ZERO, 0.02, || Ok(probe_of(vec![core(0, 0, 0, 1)])), || Duration::ZERO)
        .expect("constructed probes");
    assert_eq!((quiet.settled, quiet.probes), (true, 1));
    assert_eq!(quiet.note(), "steal 0.0% (at most 2.0%): the host is quiet");
}
