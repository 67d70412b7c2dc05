//! `index.html`, the page a person reads first: the outcome and the figures that matter,
//! in units, then the pictures, then everything `summary.json` holds. Opened straight
//! from disk (relative links, no scripts).

use crate::ReportError;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn cell(v: &Value) -> String {
    match v {
        Value::Null => "-".into(),
        Value::Number(n) => n.as_f64().map_or(n.to_string(), |f| {
            if f.fract() == 0.0 {
                format!("{f}")
            } else {
                format!("{f:.6}")
            }
        }),
        Value::String(s) => escape(s),
        other => escape(&other.to_string()),
    }
}

/// A length in metres as millimetres, "27.0 mm".
fn mm(m: f64) -> String {
    format!("{:.1} mm", m * 1e3)
}

/// A latency in microseconds, to three significant figures: "5.24 us", "57.2 us",
/// "800 us", "2950 us".
fn us(v: f64) -> String {
    let decimals = if v < 10.0 {
        2
    } else if v < 100.0 {
        1
    } else {
        0
    };
    format!("{v:.decimals$} us")
}

/// "14 000": thousands apart, as the README writes cycle counts.
fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

/// What each picture shows, for its caption.
fn caption(file: &str) -> &'static str {
    match file {
        "configurations.svg" => "The arm's configurations over the run, with the obstacles and their spaces of influence.",
        "tracking.svg" => "End-effector tracking: the desired and actual path, and the error against time.",
        "safety.svg" => "Clearance of each link to the nearest obstacle, and the active constraints against the redundancy r.",
        "latency.svg" => "Latency distributions of the run: rtt, the controller's compute time, the plant's wake lateness.",
        "equalities.svg" => "Each equality constraint's Z = g(theta) against its desired value Z_d(t).",
        _ => "",
    }
}

/// The figures that matter, as (label, value) rows of the page's first table.
fn key_figures(s: &Value) -> Vec<(&'static str, String)> {
    let f = |k: &str| s[k].as_f64();
    let u = |k: &str| s[k].as_u64();
    let mut rows = Vec::new();
    if let (Some(max), Some(rms)) = (f("tracking_error_max_m"), f("tracking_error_rms_m")) {
        rows.push(("tracking error", format!("max {}, rms {}", mm(max), mm(rms))));
    }
    if let (Some(max), Some(rms), Some(first)) =
        (f("tracking_error_max_after_1s_m"), f("tracking_error_rms_after_1s_m"), f("start_error_max_m"))
    {
        // A spatial arm's gains build up over the first second: its errors apart.
        rows.push((
            "tracking error after 1 s",
            format!("max {}, rms {} (first second: max {})", mm(max), mm(rms), mm(first)),
        ));
    }
    if let (Some(arm), Some(joints)) = (s["arm"].as_str(), u("joints")) {
        rows.push(("arm", format!("{arm}, {joints} joints")));
    }
    if let Some(c) = f("min_clearance_m") {
        let mut text = mm(c);
        if let (Some(link), Some(t)) = (u("min_clearance_link"), f("min_clearance_time_s")) {
            let _ = write!(text, " (link {link}, at t = {t:.2} s)");
        }
        rows.push(("min clearance", text));
    }
    // An aborted run's phases apart: what happened while tracking, and while braking.
    for (label, key) in [("while tracking", "tracking"), ("while braking", "braking")] {
        let p = &s["phases"][key];
        if let (Some(from), Some(c), Some(max)) =
            (p["from_s"].as_f64(), p["max_active_constraints"].as_u64(), p["tracking_error_max_m"].as_f64())
        {
            let clearance = p["min_clearance_m"].as_f64().map_or("no obstacle".into(), mm);
            rows.push((
                label,
                format!(
                    "from t = {from:.3} s: min clearance {clearance}, c at most {c}, |X_d - X| max {}",
                    mm(max)
                ),
            ));
        }
    }
    if s["avoidance"].as_bool() == Some(false) {
        rows.push(("avoidance", "off: the obstacles were measured, not avoided".into()));
    }
    if let (Some(c), Some(r)) = (u("max_active_constraints"), u("redundancy")) {
        rows.push(("active constraints c / r", format!("at most {c} of r = {r}")));
    }
    if let Some(t) = f("peak_torque_nm") {
        rows.push(("peak torque", format!("{t:.0} N m")));
    }
    if let Some(m) = u("deadline_misses") {
        rows.push(("deadline misses / overruns", format!("{m} / {}", u("overruns").unwrap_or(0))));
    }
    if let (Some(streak), Some(tolerance)) = (u("longest_miss_streak"), u("max_missed_cycles")) {
        let mut text = format!("{streak} cycles in a row (tolerance {tolerance})");
        if let Some(t) = f("longest_miss_streak_time_s") {
            let _ = write!(text, " from t = {t:.3} s");
        }
        if let Some(rate) = f("worst_success_rate_100") {
            let _ = write!(text, "; worst success rate over 100 cycles {:.0}%", rate * 100.0);
        }
        rows.push(("longest miss streak", text));
    }
    if let Some(cores) = s["host"]["cores"].as_array() {
        let steal: Vec<String> = cores
            .iter()
            .filter_map(|c| {
                Some(format!(
                    "core {} ({}) {:.1}%",
                    c["core"].as_u64()?,
                    c["peer"].as_str()?,
                    c["steal_share"].as_f64()? * 100.0
                ))
            })
            .collect();
        if !steal.is_empty() {
            rows.push(("host steal", steal.join(", ")));
        }
    }
    for (series, label) in [("rtt", "rtt"), ("wake_lateness", "plant wake lateness")] {
        let p = &s["latency_us"][series];
        if let (Some(p50), Some(p99), Some(max)) = (p["p50"].as_f64(), p["p99"].as_f64(), p["max"].as_f64()) {
            rows.push((label, format!("p50 {}, p99 {}, max {}", us(p50), us(p99), us(max))));
        }
    }
    rows
}

/// The outcome line: completed, or aborted with when and why.
fn outcome(s: &Value) -> (bool, String) {
    let cycles = s["cycles"].as_u64().unwrap_or(0);
    let sim = s["sim_time_s"].as_f64().unwrap_or(0.0);
    if s["completed"].as_bool() == Some(true) {
        (true, format!("Completed: {} cycles, {sim:.1} s", thousands(cycles)))
    } else {
        let at = s["abort_time_s"].as_f64().map_or(String::new(), |t| format!(" at t = {t:.3} s"));
        let why = s["abort_reason"].as_str().unwrap_or("no reason recorded");
        (false, format!("Aborted{at}: {why} ({} cycles recorded)", thousands(cycles)))
    }
}

/// Writes `index.html` of the run in `dir`, planar or spatial: the scenario's `name`
/// and `description`, its summary `s`, and the `pictures` already drawn beside it.
pub fn index(
    name: &str,
    description: &str,
    s: &Value,
    pictures: &[PathBuf],
    dir: &Path,
) -> Result<PathBuf, ReportError> {
    let name = escape(name);
    let (ok, outcome) = outcome(s);
    let mut html = String::new();
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head><meta charset=\"utf-8\"><title>{name}</title>\n<style>\
         body{{font-family:sans-serif;margin:2em auto;max-width:960px;padding:0 1em;color:#222}}\
         table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 10px;text-align:left}}\
         th{{background:#f6f6f6;font-weight:normal}}\
         .outcome{{font-size:1.25em;padding:.5em .8em;border-radius:4px;margin:1em 0}}\
         .ok{{background:#e6f4ea;border:1px solid #8c8}}.bad{{background:#fdecea;border:1px solid #e88}}\
         .key td{{font-size:1.1em}}.meta{{color:#555}}\
         img{{max-width:100%;border:1px solid #eee}}figure{{margin:1.5em 0}}figcaption{{color:#555}}\
         </style></head>\n<body>\n<h1>{name}</h1>\n<p>{}</p>\n",
        escape(description)
    );
    let _ =
        writeln!(html, "<div class=\"outcome {}\">{}</div>", if ok { "ok" } else { "bad" }, escape(&outcome));
    let meta: Vec<String> = [("mode", "mode"), ("wait", "wait"), ("driver", "driver"), ("run_id", "run")]
        .iter()
        .filter_map(|(k, label)| s[*k].as_str().map(|v| format!("{label} {}", escape(v))))
        .collect();
    let _ = writeln!(html, "<p class=\"meta\">{}</p>", meta.join(" &middot; "));
    html.push_str("<table class=\"key\">\n");
    for (label, value) in key_figures(s) {
        let _ = writeln!(html, "<tr><th>{label}</th><td>{}</td></tr>", escape(&value));
    }
    html.push_str("</table>\n");
    for p in pictures {
        if let Some(file) = p.file_name().map(|f| f.to_string_lossy().into_owned()) {
            let _ = writeln!(
                html,
                "<figure><img src=\"{0}\" alt=\"{0}\"><figcaption>{1} ({0})</figcaption></figure>",
                escape(&file),
                caption(&file)
            );
        }
    }
    html.push_str("<details><summary>Everything in summary.json</summary>\n<table>\n");
    if let Value::Object(map) = s {
        for (k, v) in map.iter().filter(|(k, _)| *k != "latency_us") {
            let _ = writeln!(html, "<tr><th>{}</th><td>{}</td></tr>", escape(k), cell(v));
        }
    }
    html.push_str("</table>\n");
    if let Value::Object(lat) = &s["latency_us"] {
        html.push_str("<h3>Latency (us)</h3>\n<table>\n<tr><th>series</th><th>p50</th><th>p90</th><th>p99</th><th>p99.9</th><th>max</th><th>count</th></tr>\n");
        for (series, p) in lat {
            let _ = write!(html, "<tr><th>{}</th>", escape(series));
            for key in ["p50", "p90", "p99", "p999", "max", "count"] {
                let _ = write!(html, "<td>{}</td>", cell(&p[key]));
            }
            html.push_str("</tr>\n");
        }
        html.push_str("</table>\n");
    }
    html.push_str("</details>\n</body>\n</html>\n");
    let file = dir.join("index.html");
    std::fs::write(&file, html)
        .map_err(|source| ReportError::Write { file: file.display().to_string(), source })?;
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn figures_are_in_the_units_a_person_reads() {
        assert_eq!(mm(0.026996874404054173), "27.0 mm");
        assert_eq!(us(5.239), "5.24 us");
        assert_eq!(us(57.151), "57.2 us");
        assert_eq!(us(800.255), "800 us");
        assert_eq!(thousands(14000), "14 000");
        assert_eq!(thousands(999), "999");
        assert_eq!(thousands(1234567), "1 234 567");
        let s = json!({
            "tracking_error_max_m": 0.027, "tracking_error_rms_m": 0.006,
            "min_clearance_m": 0.0889, "min_clearance_link": 1, "min_clearance_time_s": 13.706,
            "max_active_constraints": 2, "redundancy": 2, "peak_torque_nm": 221.8,
            "deadline_misses": 3, "overruns": 12,
            "longest_miss_streak": 2, "longest_miss_streak_time_s": 3.41, "max_missed_cycles": 20,
            "worst_success_rate_100": 0.97,
            "host": {"cores": [{"core": 0, "peer": "plant", "steal_share": 0.0}, {"core": 1, "peer": "controller", "steal_share": 0.221}]},
            "latency_us": {"rtt": {"p50": 5.239, "p99": 57.151, "max": 800.255}},
        });
        let rows = key_figures(&s);
        let get = |label: &str| rows.iter().find(|r| r.0 == label).map(|r| r.1.clone()).unwrap();
        assert_eq!(get("tracking error"), "max 27.0 mm, rms 6.0 mm");
        assert_eq!(get("min clearance"), "88.9 mm (link 1, at t = 13.71 s)");
        assert_eq!(get("active constraints c / r"), "at most 2 of r = 2");
        assert_eq!(get("deadline misses / overruns"), "3 / 12");
        assert_eq!(
            get("longest miss streak"),
            "2 cycles in a row (tolerance 20) from t = 3.410 s; worst success rate over 100 cycles 97%"
        );
        assert_eq!(get("host steal"), "core 0 (plant) 0.0%, core 1 (controller) 22.1%");
        assert_eq!(get("rtt"), "p50 5.24 us, p99 57.2 us, max 800 us");
        assert!(rows.iter().all(|r| r.0 != "plant wake lateness"), "no row for what was not measured");
    }

    #[test]
    fn the_outcome_says_when_and_why_a_run_aborted() {
        let done = json!({"completed": true, "cycles": 14000, "sim_time_s": 14.0});
        assert_eq!(outcome(&done), (true, "Completed: 14 000 cycles, 14.0 s".to_string()));
        let aborted = json!({"completed": false, "cycles": 1502, "abort_time_s": 1.502,
            "abort_reason": "controller stopped answering"});
        assert_eq!(
            outcome(&aborted),
            (
                false,
                "Aborted at t = 1.502 s: controller stopped answering (1 502 cycles recorded)".to_string()
            )
        );
    }
}
