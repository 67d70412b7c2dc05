//! The latency tool runs end to end (briefly) and writes a report of the promised
//! structure. Timings are never asserted: this machine is shared and noisy.

use serde_json::Value;
use std::process::Command;

#[test]
fn a_short_latency_run_writes_the_full_report() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("latency");
    let o = Command::new(env!("CARGO_BIN_EXE_latency"))
        .args(["--cycles", "1500", "--rounds", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));

    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    assert_eq!(report["cycles"], 1500);
    assert_eq!(report["rounds"], 2);
    // Both rounds landed in the merged histograms.
    assert!(report["series"]["empty_loop"]["wake_lateness"]["count"].as_u64().unwrap() >= 1500);
    let expected: &[(&str, &[&str], &str)] = &[
        ("stack", &["rtt", "compute", "wake_lateness"], "deadline_misses"),
        ("iceoryx2_event", &["rtt", "wake_lateness"], "deadline_misses"),
        ("iceoryx2_busy", &["rtt", "wake_lateness"], "deadline_misses"),
        ("empty_loop", &["wake_lateness"], "overruns"),
        ("uds", &["rtt", "wake_lateness"], "deadline_misses"),
    ];
    for (name, metrics, misses) in expected {
        let s = &report["series"][name];
        assert!(s[misses].is_u64(), "{name}: no {misses}");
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
    }
    for key in [
        "rtt_p50_stack_over_iceoryx2_event",
        "wake_lateness_p99_stack_over_empty_loop",
        "wake_lateness_p999_stack_over_empty_loop",
    ] {
        assert!(report["ratios"][key].is_number(), "ratio {key}");
    }
    assert_eq!(report["targets_met"].as_object().unwrap().len(), 4);
    let c = &report["conditions"];
    assert!(c["kernel"].is_string() && c["cpu_model"].is_string() && c["iceoryx2"] == "0.10.0");
    assert!(c["cores"].as_u64().unwrap() >= 1);
    assert!(c.get("governor").is_some(), "governor recorded, null where unreadable");
    let granted: Vec<&str> = c["granted"].as_array().unwrap().iter().filter_map(Value::as_str).collect();
    assert!(
        granted.iter().any(|g| g.starts_with("plant")) && granted.iter().any(|g| g.starts_with("controller"))
    );

    let svg = std::fs::read_to_string(out.join("latency.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).expect("latency.svg parses");
    let texts: Vec<&str> = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text())
        .map(str::trim)
        .collect();
    for label in [
        "stack rtt",
        "iceoryx2_event rtt",
        "empty_loop wake_lateness",
        "uds rtt",
        "percentile",
        "latency (us)",
    ] {
        assert!(texts.iter().any(|t| t.contains(label)), "latency.svg lacks `{label}`");
    }
}
