//! The report of a latency run: its JSON, its CSV of cycles, its pictures' series, the
//! targets and ratios, and the table printed at the end.

use super::*;

/// What the host took from a stack slice: steal on the pinned cores from before the
/// run to after it (start-up included: the peers' pids are the stack's own), and the
/// peers' time waiting for their cores as the supervisor's host watch read it.
pub(crate) fn stack_host(
    run: &stack::StackRun,
    before: &[host::CoreTimes],
    after: &[host::CoreTimes],
) -> HostTaken {
    let peers = run.outcome.timing.as_ref().and_then(|t| t.host.as_ref()).map(|h| h.peers.as_slice());
    HostTaken {
        cores: HostTaken::cores_between(before, after),
        run_delay: peers
            .unwrap_or_default()
            .iter()
            .map(|p| (p.peer.clone(), (p.run_delay_ms * 1e6).round() as u64))
            .collect(),
    }
}

/// latency.json's `steal` of a series: per pinned core, ms and % of the core's time.
pub(crate) fn steal_json(h: &HostTaken) -> Value {
    let cores: Map<String, Value> = floors::CORES
        .iter()
        .zip(&h.cores)
        .map(|(core, t)| {
            let v = json!({ "ms": t.steal_ns as f64 / 1e6, "percent": t.steal_share().map(|s| 100.0 * s) });
            (format!("core{core}"), v)
        })
        .collect();
    Value::Object(cores)
}

/// latency.json's `longest_gap`: the leader's longest stretch between two cycles, over
/// every round's slice.
pub(crate) fn gap_json(m: &Measured) -> Value {
    m.cycles
        .iter()
        .filter_map(|(round, cs)| Some((*round, floors::longest_gap(cs)?)))
        .max_by_key(|(_, g)| (g.beyond_period_ns, g.wall_ns))
        .map_or(Value::Null, |(round, g)| {
            json!({
                "ms": g.wall_ns as f64 / 1e6,
                "beyond_period_ms": g.beyond_period_ns as f64 / 1e6,
                "round": round,
                "cycle": g.cycle,
            })
        })
}

pub(crate) fn percentiles(s: &Series) -> Value {
    let p = s.percentiles();
    json!({ "p50": p.p50, "p90": p.p90, "p99": p.p99, "p999": p.p999, "p9999": p.p9999, "max": p.max, "count": p.count })
}

/// `DIR/<series>-cycles.csv`: one row per measured cycle, rounds in order.
pub(crate) const CSV_HEADER: &str = "round,cycle,due_ns,wake_lateness_us,rtt_us,compute_us,missed,overrun";

pub(crate) fn write_cycles(file: &Path, m: &Measured) -> Result<u64> {
    let f = std::fs::File::create(file).with_context(|| format!("creating {}", file.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let us = |v: Option<u64>| v.map_or(String::new(), |v| format!("{:.3}", v as f64 / 1e3));
    writeln!(w, "{CSV_HEADER}")?;
    let mut rows = 0;
    for (round, cycles) in &m.cycles {
        for c in cycles {
            writeln!(
                w,
                "{round},{},{},{},{},{},{},{}",
                c.seq,
                c.due_ns,
                us(Some(c.wake_lateness_ns)),
                us(c.rtt_ns),
                us(c.compute_ns),
                u8::from(c.missed),
                u8::from(c.overrun)
            )?;
            rows += 1;
        }
    }
    w.flush().with_context(|| format!("writing {}", file.display()))?;
    Ok(rows)
}

/// The cycle that woke latest, to find a stall in the CSV and in a trace.
pub(crate) fn worst_wake(m: &Measured) -> Value {
    m.cycles
        .iter()
        .flat_map(|(round, cs)| cs.iter().map(move |c| (*round, c)))
        .max_by_key(|(_, c)| c.wake_lateness_ns)
        .map_or(Value::Null, |(round, c)| {
            json!({ "round": round, "cycle": c.seq, "due_ns": c.due_ns, "wake_lateness_us": c.wake_lateness_ns as f64 / 1e3 })
        })
}

/// The panel of one series: time is measured time, the slices back to back.
pub(crate) fn timeline(m: &Measured) -> report::figures::Timeline {
    let (mut wake, mut rtt, mut compute, mut breaks) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut offset = 0.0;
    for (_, cycles) in &m.cycles {
        breaks.push(offset);
        for (i, c) in cycles.iter().enumerate() {
            let t = offset + i as f64 * PERIOD_NS as f64 / 1e9;
            wake.push((t, c.wake_lateness_ns as f64 / 1e3));
            if let Some(v) = c.rtt_ns {
                rtt.push((t, v as f64 / 1e3));
            }
            if let Some(v) = c.compute_ns {
                compute.push((t, v as f64 / 1e3));
            }
        }
        offset += cycles.len() as f64 * PERIOD_NS as f64 / 1e9;
    }
    let mut metrics = vec![("wake lateness".to_string(), wake), ("rtt".to_string(), rtt)];
    if !compute.is_empty() {
        metrics.push(("compute".to_string(), compute));
    }
    report::figures::Timeline { name: m.name.clone(), metrics, breaks: breaks.into_iter().skip(1).collect() }
}

/// A target of docs/architecture.md, "Performance targets": `ratio` at most `limit`.
pub(crate) struct Target {
    pub(crate) key: &'static str,
    pub(crate) ratio: &'static str,
    pub(crate) limit: f64,
}

pub(crate) const TARGETS: [Target; 7] = [
    Target {
        key: "rtt_p50_stack_hybrid_within_2.5x_of_iceoryx2_busy",
        ratio: "rtt_p50_stack_hybrid_over_iceoryx2_busy",
        limit: 2.5,
    },
    Target {
        key: "rtt_p99_stack_hybrid_at_most_0.5x_of_iceoryx2_event",
        ratio: "rtt_p99_stack_hybrid_over_iceoryx2_event",
        limit: 0.5,
    },
    Target {
        key: "wake_lateness_p50_stack_hybrid_at_most_0.2x_of_empty_loop",
        ratio: "wake_lateness_p50_stack_hybrid_over_empty_loop",
        limit: 0.2,
    },
    Target {
        key: "wake_lateness_p99_stack_hybrid_at_most_1.0x_of_empty_loop",
        ratio: "wake_lateness_p99_stack_hybrid_over_empty_loop",
        limit: 1.0,
    },
    Target {
        key: "plant_cpu_stack_hybrid_at_most_20_percent_of_a_core",
        ratio: "plant_cpu_stack_hybrid_core_share",
        limit: 0.2,
    },
    Target {
        key: "controller_cpu_stack_hybrid_at_most_20_percent_of_a_core",
        ratio: "controller_cpu_stack_hybrid_core_share",
        limit: 0.2,
    },
    Target {
        key: "rtt_p50_stack_sleep_within_1.25x_of_iceoryx2_event",
        ratio: "rtt_p50_stack_sleep_over_iceoryx2_event",
        limit: 1.25,
    },
];
/// The one target that compares counts, not a ratio.
pub(crate) const MISSES_TARGET: &str = "deadline_misses_stack_hybrid_no_more_than_iceoryx2_event";

pub(crate) fn ratios_and_targets(all: &[Measured]) -> (Map<String, Value>, Map<String, Value>) {
    let find = |name: &str| all.iter().find(|m| m.name == name);
    let metric = |name: &str, metric: &str| find(name).and_then(|m| m.metric(metric));
    let ratio = |a: Option<&Series>, b: Option<&Series>, q: f64| match (a, b) {
        (Some(a), Some(b)) if b.hist.value_at_quantile(q) > 0 => {
            Some(a.hist.value_at_quantile(q) as f64 / b.hist.value_at_quantile(q) as f64)
        }
        _ => None,
    };
    let share = |who: &str| find("stack_hybrid").and_then(|m| m.cpu_percent(who)).map(|p| p / 100.0);
    let values: [(&str, Option<f64>); 7] = [
        (TARGETS[0].ratio, ratio(metric("stack_hybrid", "rtt"), metric("iceoryx2_busy", "rtt"), 0.5)),
        (TARGETS[1].ratio, ratio(metric("stack_hybrid", "rtt"), metric("iceoryx2_event", "rtt"), 0.99)),
        (
            TARGETS[2].ratio,
            ratio(metric("stack_hybrid", "wake_lateness"), metric("empty_loop", "wake_lateness"), 0.5),
        ),
        (
            TARGETS[3].ratio,
            ratio(metric("stack_hybrid", "wake_lateness"), metric("empty_loop", "wake_lateness"), 0.99),
        ),
        (TARGETS[4].ratio, share("plant")),
        (TARGETS[5].ratio, share("controller")),
        (TARGETS[6].ratio, ratio(metric("stack_sleep", "rtt"), metric("iceoryx2_event", "rtt"), 0.5)),
    ];
    let mut ratios = Map::new();
    let mut targets = Map::new();
    for (t, (key, v)) in TARGETS.iter().zip(values) {
        debug_assert_eq!(t.ratio, key);
        ratios.insert(key.to_string(), json!(v));
        targets.insert(t.key.to_string(), json!(v.map(|v| v <= t.limit)));
    }
    let misses = |name: &str| find(name).map(|m| m.misses);
    targets.insert(
        MISSES_TARGET.to_string(),
        json!(misses("stack_hybrid").zip(misses("iceoryx2_event")).map(|(a, b)| a <= b)),
    );
    (ratios, targets)
}

pub(crate) fn write_report(
    cli: &Cli,
    waits: &[WaitMode],
    all: &[Measured],
    conditions: &Conditions,
    rounds: u64,
) -> Result<Value> {
    let mut by_name = Map::new();
    let mut distributions = Vec::new();
    for m in all {
        let mut entry = Map::new();
        if let Some(w) = m.wait {
            entry.insert("wait".into(), json!(w.as_str()));
        }
        for (metric, s) in &m.metrics {
            entry.insert(metric.to_string(), percentiles(s));
            let file = cli.out.join(format!("{}-{metric}.hgrm", m.name));
            let text = s.hgrm();
            std::fs::write(&file, &text).with_context(|| format!("writing {}", file.display()))?;
            distributions.push(report::hgrm::parse(&format!("{} {metric}", m.name), &text));
        }
        entry.insert(m.misses_key.into(), json!(m.misses));
        if let Some(o) = m.overruns {
            entry.insert("overruns".into(), json!(o));
        }
        if m.wait.is_some() {
            entry.insert("aborted_runs".into(), Value::Array(m.aborted.clone()));
        }
        let cpu: Map<String, Value> =
            m.cpu.iter().map(|c| (c.name.clone(), json!(c.cpu_percent()))).collect();
        entry.insert("cpu_percent".into(), Value::Object(cpu));
        let csv = format!("{}-cycles.csv", m.name);
        let rows = write_cycles(&cli.out.join(&csv), m)?;
        entry.insert("cycles_csv".into(), json!({ "file": csv, "rows": rows }));
        entry.insert("worst_wake_lateness".into(), worst_wake(m));
        entry.insert("steal".into(), steal_json(&m.host));
        let waited: Map<String, Value> =
            m.host.run_delay.iter().map(|(who, ns)| (who.clone(), json!(*ns as f64 / 1e6))).collect();
        entry.insert("run_delay_ms".into(), Value::Object(waited));
        entry.insert("longest_gap".into(), gap_json(m));
        by_name.insert(m.name.clone(), Value::Object(entry));
    }
    let (ratios, targets) = ratios_and_targets(all);
    let report = json!({
        "cycles": cli.cycles,
        "rounds": rounds,
        "period_us": 1000,
        "waits": waits.iter().map(|w| w.as_str()).collect::<Vec<_>>(),
        // `series` is keyed by name; this is the order they were measured in.
        "series_order": all.iter().map(|m| m.name.as_str()).collect::<Vec<_>>(),
        "recording": "rtt: coordinated-omission corrected at the 1 ms period (a late answer also counts for the cycles it delayed); wake lateness: against the absolute schedule, so each delayed cycle counts its own lateness; cpu_percent: user + system time from /proc/<pid>/stat over the series' cycling, as % of one core of wall time, summed over rounds; steal: /proc/stat steal time of each pinned core over the series' cycling (the stack's: its whole run), ms and % of the core, summed over rounds; run_delay_ms: /proc/<pid>/schedstat time runnable but waiting for a CPU, per process, over the same; longest_gap: the longest wall time between two consecutive cycles' wake-ups of the leader (the stack's plant), and how much of it was beyond their period; per-cycle CSV columns: ".to_string() + CSV_HEADER + " (rtt raw, not corrected; missed, overrun 0/1)",
        "conditions": conditions,
        "series": by_name,
        "ratios": ratios,
        "targets_met": targets,
    });
    let file = cli.out.join("latency.json");
    std::fs::write(&file, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", file.display()))?;
    report::figures::latency(
        &distributions,
        "Latency of the 1 ms loop beside this machine's floors",
        &cli.out.join("latency.svg"),
    )?;
    let panels: Vec<_> = all.iter().map(timeline).collect();
    report::figures::timeline(
        &panels,
        "Every cycle against time (each series' slices back to back)",
        &cli.out.join("latency-timeline.svg"),
    )?;
    Ok(report)
}

pub(crate) fn print_table(report: &Value) {
    println!(
        "{:<15} {:<14} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>8}",
        "series", "metric (us)", "p50", "p90", "p99", "p99.9", "p99.99", "max", "misses", "overruns"
    );
    let count = |v: Option<&Value>| v.and_then(Value::as_u64).map_or(String::new(), |n| n.to_string());
    let order: Vec<&str> = report["series_order"]
        .as_array()
        .map_or(Vec::new(), |a| a.iter().filter_map(Value::as_str).collect());
    let series: Vec<(&str, &Value)> = order.iter().map(|n| (*n, &report["series"][*n])).collect();
    for &(name, metrics) in &series {
        for metric in ["rtt", "compute", "wake_lateness"] {
            let p = &metrics[metric];
            if p.is_null() {
                continue;
            }
            let f = |k: &str| p[k].as_f64().map_or("-".into(), |v| format!("{v:.1}"));
            println!(
                "{name:<15} {metric:<14} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7} {:>8}",
                f("p50"),
                f("p90"),
                f("p99"),
                f("p999"),
                f("p9999"),
                f("max"),
                count(metrics.get("deadline_misses")),
                count(metrics.get("overruns")),
            );
        }
    }
    print_cpu(&series);
    print_host(&series);
    println!("worst wake lateness (round, cycle):");
    for &(name, metrics) in &series {
        let w = &metrics["worst_wake_lateness"];
        if let Some(us) = w["wake_lateness_us"].as_f64() {
            println!("  {name:<15} {us:>10.1} us at round {}, cycle {}", w["round"], w["cycle"]);
        }
    }
    for &(name, metrics) in &series {
        for a in metrics["aborted_runs"].as_array().into_iter().flatten() {
            println!("{name}: round {} ended early at {} s: {}", a["round"], a["at_s"], a["reason"]);
        }
    }
    println!("targets (docs/architecture.md, \"Performance targets\"):");
    for t in &TARGETS {
        let r = report["ratios"][t.ratio].as_f64().map_or("-".into(), |r| format!("{r:.3}"));
        let met = verdict(&report["targets_met"][t.key]);
        println!("  {:<60} {r:>8} (<= {}) {met}", t.ratio, t.limit);
    }
    println!("  {:<60} {}", MISSES_TARGET, verdict(&report["targets_met"][MISSES_TARGET]));
    let c = &report["conditions"];
    println!(
        "conditions: kernel {}, {}, {} cores, governor {}, iceoryx2 {}",
        c["kernel"], c["cpu_model"], c["cores"], c["governor"], c["iceoryx2"]
    );
    if let Value::Array(g) = &c["granted"] {
        for line in g {
            println!("  {}", line.as_str().unwrap_or_default());
        }
    }
}

/// Each series' CPU share, per process.
fn print_cpu(series: &[(&str, &Value)]) {
    println!("cpu (% of one core, over the cycling):");
    for &(name, metrics) in series {
        if let Value::Object(cpu) = &metrics["cpu_percent"] {
            let parts: Vec<String> = cpu
                .iter()
                .map(|(who, p)| format!("{who} {}", p.as_f64().map_or("-".into(), |p| format!("{p:.1}%"))))
                .collect();
            println!("  {name:<15} {}", parts.join(", "));
        }
    }
}

/// Each series' steal per pinned core, the leader's longest gap and the time waiting
/// for a CPU.
fn print_host(series: &[(&str, &Value)]) {
    println!("host (steal per pinned core; the leader's longest gap between cycles; waiting for a CPU):");
    for &(name, metrics) in series {
        let steal: Vec<String> = metrics["steal"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(core, v)| {
                let pct = v["percent"].as_f64().map_or("-".into(), |p| format!("{p:.1}%"));
                format!("{core} {pct}")
            })
            .collect();
        let g = &metrics["longest_gap"];
        let gap = match (g["ms"].as_f64(), g["beyond_period_ms"].as_f64()) {
            (Some(ms), Some(beyond)) => {
                format!(
                    "gap {ms:.1} ms ({beyond:.1} beyond the period, round {}, cycle {})",
                    g["round"], g["cycle"]
                )
            }
            _ => "gap -".into(),
        };
        let waited: Vec<String> = metrics["run_delay_ms"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(who, ms)| format!("{who} {}", ms.as_f64().map_or("-".into(), |ms| format!("{ms:.1} ms"))))
            .collect();
        let waited = if waited.is_empty() { "-".to_string() } else { waited.join(", ") };
        println!("  {name:<15} steal {}; {gap}; waiting {waited}", steal.join(", "));
    }
}

pub(crate) fn verdict(v: &Value) -> &'static str {
    match v.as_bool() {
        Some(true) => "met",
        Some(false) => "MISSED",
        None => "n/a",
    }
}
