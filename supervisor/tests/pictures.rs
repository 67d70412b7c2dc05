//! Every run draws its pictures: each SVG parses and holds what it should.

use crate::common::*;
use report::figures::{arm_color, drawn_rows, OBSTACLE_FILL};
use report::RunData;
use std::path::Path;

fn hex(c: (u8, u8, u8)) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

fn svg(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{} does not parse: {e}", path.display()));
    text
}

/// Elements `tag` whose attribute `attr` is `value`.
fn count(text: &str, tag: &str, attr: &str, value: &str) -> usize {
    let doc = roxmltree::Document::parse(text).unwrap();
    doc.descendants().filter(|n| n.has_tag_name(tag) && n.attribute(attr) == Some(value)).count()
}

fn texts(text: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(text).unwrap();
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text())
        .map(|t| t.trim().to_string())
        .collect()
}

fn has_text(text: &str, wanted: &str) -> bool {
    texts(text).iter().any(|t| t.contains(wanted))
}

fn check_configurations(dir: &Path, moving: bool) {
    let run = RunData::load(dir).unwrap();
    let drawn = drawn_rows(&run.rows).len();
    assert!((10..=report::figures::MAX_CONFIGURATIONS).contains(&drawn));
    let text = svg(&dir.join("configurations.svg"));
    // One path per drawn configuration, light to dark.
    for i in 0..drawn {
        let c = arm_color(i, drawn);
        let n = count(&text, "polyline", "stroke", &hex((c.0, c.1, c.2)));
        assert!(n >= 1, "configuration {i} of {drawn} is not drawn");
    }
    let arm_paths: usize = {
        let colours: std::collections::BTreeSet<String> =
            (0..drawn).map(|i| arm_color(i, drawn)).map(|c| hex((c.0, c.1, c.2))).collect();
        colours.iter().map(|c| count(&text, "polyline", "stroke", c)).sum()
    };
    assert_eq!(arm_paths, drawn);
    // One filled marker per obstacle, at each time the arm is drawn if it moves.
    let obstacles = run.scenario.obstacle_count();
    let markers = count(&text, "polygon", "fill", &hex((OBSTACLE_FILL.0, OBSTACLE_FILL.1, OBSTACLE_FILL.2)));
    assert_eq!(markers, if moving { obstacles * drawn } else { obstacles });
    assert!(has_text(&text, "x (m)") && has_text(&text, "y (m)"), "axes are labelled");
    assert!(has_text(&text, "desired end-effector path"));
}

#[test]
fn an_in_process_run_draws_every_picture_and_an_index() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, moving) in [("wrap", false), ("moving-obstacle", true), ("rectangle", false)] {
        let dir = tmp.path().join(name);
        assert!(start(&[name, "--mode", "in-process"], &dir).status.success());
        check_configurations(&dir, moving);

        let tracking = svg(&dir.join("tracking.svg"));
        assert!(has_text(&tracking, "t (s)"));
        if name == "wrap" {
            assert!(has_text(&tracking, "radius (m)"), "wrap plots its path radius");
        } else {
            assert!(has_text(&tracking, "X1 (m)") && has_text(&tracking, "X2 (m)"));
        }
        assert!(has_text(&tracking, "desired") && has_text(&tracking, "actual"));

        let safety = svg(&dir.join("safety.svg"));
        for link in 1..=4 {
            assert!(has_text(&safety, &format!("link {link}")), "{name}: no clearance line for link {link}");
        }
        assert!(has_text(&safety, "r = 2") && has_text(&safety, "clearance (m)"));
        assert!(!has_text(&safety, "abort at"), "{name} did not abort");
        assert!(!dir.join("latency.svg").exists(), "no latency in-process");

        let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
        for pic in ["configurations.svg", "tracking.svg", "safety.svg"] {
            assert!(html.contains(&format!("<img src=\"{pic}\"")), "{pic} missing from index.html");
        }
        assert!(html.contains("tracking_error_max_m") && html.contains("min_clearance_m"));
    }
}

#[test]
fn an_aborted_run_marks_the_abort_time() {
    let tmp = tempfile::tempdir().unwrap();
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/three-at-once.toml");
    let dir = tmp.path().join("abort");
    assert!(!start(&[fixture, "--mode", "in-process"], &dir).status.success());
    let safety = svg(&dir.join("safety.svg"));
    let t = summary(&dir)["abort_time_s"].as_f64().unwrap();
    assert!(has_text(&safety, &format!("abort at {t:.3} s")));
}

#[test]
fn a_lockstep_run_draws_its_latency_and_report_redraws_everything() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("lockstep");
    let scenario = shortened("wrap", 1.0, tmp.path());
    assert!(start(&[scenario.to_str().unwrap(), "--mode", "lockstep"], &dir).status.success());
    let latency = svg(&dir.join("latency.svg"));
    for series in ["rtt", "compute", "wake_lateness"] {
        assert!(has_text(&latency, series), "latency.svg lacks {series}");
    }
    assert!(has_text(&latency, "percentile") && has_text(&latency, "latency (us)"));
    assert!(has_text(&latency, "99%"), "percentile axis labels: {:?}", texts(&latency));

    for f in ["configurations.svg", "tracking.svg", "safety.svg", "latency.svg", "index.html"] {
        std::fs::remove_file(dir.join(f)).unwrap();
    }
    let o = std::process::Command::new(SUPERVISOR).arg("report").arg(&dir).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["configurations.svg", "tracking.svg", "safety.svg", "latency.svg", "index.html"] {
        assert!(dir.join(f).exists(), "report did not redraw {f}");
    }
    check_configurations(&dir, false);
}
