//! The latency tool runs end to end (briefly) and writes a report of the promised
//! structure. Timings are never asserted: this machine is shared and noisy.

use serde_json::Value;
use std::process::Command;

/// Cycles per series and rounds: short, so the run stays a few seconds on two cores.
const CYCLES: u64 = 600;
const ROUNDS: u64 = 2;

#[test]
fn a_short_latency_run_writes_the_full_report() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("latency");
    let o = Command::new(env!("CARGO_BIN_EXE_latency"))
        .args(["--cycles", &CYCLES.to_string(), "--rounds", &ROUNDS.to_string(), "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));

    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    assert_eq!(report["cycles"], CYCLES);
    assert_eq!(report["rounds"], ROUNDS);
    assert_eq!(report["waits"], serde_json::json!(["sleep", "hybrid", "spin"]));
    // Both rounds landed in the merged histograms.
    assert!(report["series"]["empty_loop"]["wake_lateness"]["count"].as_u64().unwrap() >= CYCLES);
    const STACK: &[&str] = &["rtt", "compute", "wake_lateness"];
    const PING_PONG: &[&str] = &["rtt", "wake_lateness"];
    // (series, metrics, counts, processes with a CPU share)
    type Expected<'a> = (&'a str, &'a [&'a str], &'a [&'a str], &'a [&'a str]);
    let expected: &[Expected] = &[
        ("stack_sleep", STACK, &["deadline_misses", "overruns"], &["plant", "controller"]),
        ("stack_hybrid", STACK, &["deadline_misses", "overruns"], &["plant", "controller"]),
        ("stack_spin", STACK, &["deadline_misses", "overruns"], &["plant", "controller"]),
        ("iceoryx2_event", PING_PONG, &["deadline_misses"], &["leader", "follower"]),
        ("iceoryx2_busy", PING_PONG, &["deadline_misses"], &["leader", "follower"]),
        ("empty_loop", &["wake_lateness"], &["overruns"], &["leader"]),
        ("uds", PING_PONG, &["deadline_misses"], &["leader", "follower"]),
    ];
    let order: Vec<&str> =
        report["series_order"].as_array().unwrap().iter().filter_map(Value::as_str).collect();
    assert_eq!(order, expected.iter().map(|e| e.0).collect::<Vec<_>>());
    for (name, metrics, counts, cpu) in expected {
        let s = &report["series"][name];
        for count in *counts {
            assert!(s[count].is_u64(), "{name}: no {count}");
        }
        for who in *cpu {
            assert!(s["cpu_percent"][who].is_number(), "{name}: no cpu_percent of {who}");
        }
        // What the host took beside each series' latencies: steal on both pinned cores,
        // each process's run-queue wait, the leader's longest gap between cycles.
        for core in ["core0", "core1"] {
            assert!(s["steal"][core]["ms"].as_f64().is_some_and(|ms| ms >= 0.0), "{name}: steal of {core}");
        }
        assert!(s["run_delay_ms"].as_object().is_some_and(|m| m.values().all(Value::is_number)), "{name}");
        let gap = &s["longest_gap"];
        assert!(gap["ms"]
            .as_f64()
            .is_some_and(|ms| ms >= gap["beyond_period_ms"].as_f64().unwrap_or(f64::MAX)));
        assert!(gap["round"].is_u64() && gap["cycle"].is_u64(), "{name}: {gap}");
        if name.starts_with("stack_") {
            assert_eq!(s["wait"], name.trim_start_matches("stack_"));
            assert!(s["aborted_runs"].is_array(), "{name}: aborted_runs");
        }
        for metric in *metrics {
            let p = &s[metric];
            let keys = ["p50", "p90", "p99", "p999", "p9999", "max"];
            let values: Vec<f64> = keys
                .iter()
                .map(|k| p[k].as_f64().unwrap_or_else(|| panic!("{name} {metric}: no {k}")))
                .collect();
            assert!(
                values.windows(2).all(|w| w[0] <= w[1]),
                "{name} {metric}: percentiles out of order: {values:?}"
            );
            assert!(p["count"].as_u64().unwrap() > 0, "{name} {metric}: empty");
            let hgrm = std::fs::read_to_string(out.join(format!("{name}-{metric}.hgrm"))).unwrap();
            assert!(hgrm.contains("Percentile") && hgrm.contains("#[Max"));
            assert!(
                stdout.lines().any(|l| l.starts_with(name) && l.contains(metric)),
                "table lacks {name} {metric}"
            );
        }
        assert!(
            stdout.lines().any(|l| l.trim_start().starts_with(name) && l.contains('%')),
            "table lacks the cpu of {name}"
        );
        let worst = &s["worst_wake_lateness"];
        assert!(worst["round"].is_u64() && worst["cycle"].is_u64() && worst["wake_lateness_us"].is_number());

        // Every cycle measured is one row of its CSV, with the columns promised.
        let csv_name = format!("{name}-cycles.csv");
        assert_eq!(s["cycles_csv"]["file"], csv_name.as_str());
        let csv = std::fs::read_to_string(out.join(&csv_name)).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(
            header,
            ["round", "cycle", "due_ns", "wake_lateness_us", "rtt_us", "compute_us", "missed", "overrun"]
        );
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        let measured = s["wake_lateness"]["count"].as_u64().unwrap();
        assert_eq!(rows.len() as u64, measured, "{csv_name}: one row per cycle measured");
        assert_eq!(s["cycles_csv"]["rows"], measured);
        assert!(rows.iter().all(|r| r.len() == header.len()), "{csv_name}: ragged rows");
        let rounds: std::collections::BTreeSet<&str> = rows.iter().map(|r| r[0]).collect();
        assert_eq!(rounds.into_iter().collect::<Vec<_>>(), ["0", "1"], "{csv_name}: both rounds");
        assert!(rows.iter().all(|r| r[3].parse::<f64>().is_ok()), "{csv_name}: wake lateness in every row");
        let has = |col: usize| rows.iter().any(|r| r[col].parse::<f64>().is_ok());
        assert_eq!(has(4), metrics.contains(&"rtt"), "{csv_name}: rtt column");
        assert_eq!(has(5), metrics.contains(&"compute"), "{csv_name}: compute column");
        assert!(rows.iter().all(|r| ["0", "1"].contains(&r[6]) && ["0", "1"].contains(&r[7])));
    }

    let ratios = report["ratios"].as_object().unwrap();
    for key in [
        "rtt_p50_stack_hybrid_over_iceoryx2_busy",
        "rtt_p99_stack_hybrid_over_iceoryx2_event",
        "wake_lateness_p50_stack_hybrid_over_empty_loop",
        "wake_lateness_p99_stack_hybrid_over_empty_loop",
        "plant_cpu_stack_hybrid_core_share",
        "controller_cpu_stack_hybrid_core_share",
        "rtt_p50_stack_sleep_over_iceoryx2_event",
    ] {
        assert!(ratios.get(key).is_some_and(Value::is_number), "ratio {key}");
    }
    assert_eq!(ratios.len(), 7);
    let targets = report["targets_met"].as_object().unwrap();
    for key in [
        "rtt_p50_stack_hybrid_within_2.5x_of_iceoryx2_busy",
        "rtt_p99_stack_hybrid_at_most_0.5x_of_iceoryx2_event",
        "wake_lateness_p50_stack_hybrid_at_most_0.2x_of_empty_loop",
        "wake_lateness_p99_stack_hybrid_at_most_1.0x_of_empty_loop",
        "plant_cpu_stack_hybrid_at_most_20_percent_of_a_core",
        "controller_cpu_stack_hybrid_at_most_20_percent_of_a_core",
        "deadline_misses_stack_hybrid_no_more_than_iceoryx2_event",
        "rtt_p50_stack_sleep_within_1.25x_of_iceoryx2_event",
    ] {
        assert!(targets.get(key).is_some_and(Value::is_boolean), "target {key}");
    }
    for ratio in ratios.keys() {
        assert!(stdout.lines().any(|l| l.contains(ratio.as_str())), "table lacks {ratio}");
    }
    assert_eq!(targets.len(), 8);

    let c = &report["conditions"];
    assert!(c["kernel"].is_string() && c["cpu_model"].is_string() && c["iceoryx2"] == "0.10.0");
    assert!(c["cores"].as_u64().unwrap() >= 1);
    assert!(c.get("governor").is_some(), "governor recorded, null where unreadable");
    let granted: Vec<&str> = c["granted"].as_array().unwrap().iter().filter_map(Value::as_str).collect();
    for wait in ["sleep", "hybrid", "spin"] {
        for peer in ["plant", "controller"] {
            let prefix = format!("stack_{wait} {peer}");
            assert!(granted.iter().any(|g| g.starts_with(&prefix)), "granted lacks {prefix}: {granted:?}");
        }
    }

    let texts = |file: &str| -> Vec<String> {
        let svg = std::fs::read_to_string(out.join(file)).unwrap();
        let doc = roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{file} parses: {e}"));
        doc.descendants()
            .filter(|n| n.has_tag_name("text"))
            .filter_map(|n| n.text())
            .map(|t| t.trim().to_string())
            .collect()
    };
    let distributions = texts("latency.svg");
    for label in [
        "stack_hybrid rtt",
        "stack_sleep wake_lateness",
        "iceoryx2_event rtt",
        "empty_loop wake_lateness",
        "uds rtt",
        "percentile",
        "latency (us)",
    ] {
        assert!(distributions.iter().any(|t| t.contains(label)), "latency.svg lacks `{label}`");
    }
    let timeline = texts("latency-timeline.svg");
    for label in expected.iter().map(|e| e.0).chain(["wake lateness", "rtt", "compute", "time measured (s)"])
    {
        assert!(timeline.iter().any(|t| t == label), "latency-timeline.svg lacks `{label}`");
    }
}

/// `--waits` picks the stack's series; the ratios and targets of a missing series are
/// there, null.
#[test]
fn a_run_without_the_hybrid_stack_keeps_its_keys_null() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("latency");
    let o = Command::new(env!("CARGO_BIN_EXE_latency"))
        .args(["--cycles", "200", "--rounds", "1", "--waits", "sleep", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    let series = report["series"].as_object().unwrap();
    assert!(series.contains_key("stack_sleep"));
    assert!(!series.contains_key("stack_hybrid") && !series.contains_key("stack_spin"));
    assert!(report["ratios"]["rtt_p50_stack_hybrid_over_iceoryx2_busy"].is_null());
    assert!(report["ratios"]["rtt_p50_stack_sleep_over_iceoryx2_event"].is_number());
    assert!(report["targets_met"]["deadline_misses_stack_hybrid_no_more_than_iceoryx2_event"].is_null());
    assert_eq!(report["targets_met"].as_object().unwrap().len(), 8);
}
