//! Scenario files: the shipped ones load, and each kind of bad file is an error that
//! names the file and the field.

use arm_model::builtin::builtin_names;
use arm_model::scenario::{Scenario, ScenarioError};
use std::io::Write;

const WRAP: &str = include_str!("../../scenarios/wrap.toml");

#[test]
fn every_shipped_scenario_loads_and_describes_four_links() {
    assert_eq!(builtin_names().len(), 13);
    for name in builtin_names() {
        let s = Scenario::resolve(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(s.name, name);
        assert_eq!(s.links(), 4);
        assert_eq!(s.redundancy(), 2);
        // Obstacles of its own or from outside, or an equality constraint to track.
        assert!(s.obstacle_count() + s.input_ids().len() + s.equality.len() >= 1, "{name}");
    }
}

#[test]
fn a_file_path_resolves_as_well_as_a_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mine.toml");
    std::fs::write(&path, WRAP.replace("name = \"wrap\"", "name = \"mine\"")).unwrap();
    let s = Scenario::resolve(path.to_str().unwrap()).unwrap();
    assert_eq!(s.name, "mine");
}

/// Writes `text` to a real file, loads it, and returns the error's text.
fn load_error(text: &str) -> String {
    let mut f = tempfile::Builder::new().prefix("bad-scenario").suffix(".toml").tempfile().unwrap();
    f.write_all(text.as_bytes()).unwrap();
    let err = Scenario::load(f.path()).expect_err("the file is bad");
    let msg = err.to_string();
    let file = f.path().display().to_string();
    assert!(msg.contains(&file), "error does not name the file {file}: {msg}");
    msg
}

#[test]
fn a_missing_field_is_named() {
    let msg = load_error(&WRAP.replace("soi_radius_m = 0.75\n", ""));
    assert!(msg.contains("soi_radius_m"), "{msg}");
    assert!(msg.contains("missing"), "{msg}");
}

#[test]
fn a_negative_radius_is_named() {
    let msg = load_error(&WRAP.replace("radius_m = 0.65", "radius_m = -0.65"));
    assert!(msg.contains("disk[0].radius_m"), "{msg}");
    assert!(msg.contains("positive"), "{msg}");
}

#[test]
fn an_soi_smaller_than_its_obstacle_is_named() {
    let msg = load_error(&WRAP.replace("soi_radius_m = 0.75", "soi_radius_m = 0.6"));
    assert!(msg.contains("disk[0].soi_radius_m"), "{msg}");
    assert!(msg.contains("larger than the obstacle"), "{msg}");
}

#[test]
fn an_unknown_key_is_named() {
    let msg = load_error(&WRAP.replace("radius_m = 0.65", "radius_m = 0.65\ncolour = \"red\""));
    assert!(msg.contains("colour"), "{msg}");
    assert!(msg.contains("unknown field"), "{msg}");
}

#[test]
fn a_wrong_number_of_initial_angles_is_named() {
    let msg = load_error(&WRAP.replace("theta0 = [-0.313, -1.73, 1.73, -1.73]", "theta0 = [0.1, 0.2]"));
    assert!(msg.contains("arm.theta0"), "{msg}");
}

#[test]
fn a_tip_exemption_longer_than_the_last_link_is_named() {
    let text =
        include_str!("../../scenarios/rectangle.toml").replace("tip_exempt_m = 0.1", "tip_exempt_m = 1.5");
    let msg = load_error(&text);
    assert!(msg.contains("rectangle[0].tip_exempt_m"), "{msg}");
}

#[test]
fn an_unknown_name_lists_the_built_in_ones() {
    match Scenario::resolve("no-such-scenario") {
        Err(e @ ScenarioError::Unknown(_)) => assert!(e.to_string().contains("two-obstacles")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn arms_of_three_five_and_seven_links_load() {
    for n in [3usize, 5, 7] {
        // 4 m of reach in all, as the paper's arm: wrap's path needs 3.4 m.
        let link = format!("  {{ length_m = {}, mass_kg = 5.0, friction_nms = 10.0 }},", 4.0 / n as f64);
        let links = vec![link; n].join("\n");
        let theta0 = vec!["0.1"; n].join(", ");
        let start = WRAP.find("links = [").unwrap();
        let end = WRAP.find("torque_limit_nm").unwrap();
        let text = format!("{}links = [\n{links}\n]\ntheta0 = [{theta0}]\n{}", &WRAP[..start], &WRAP[end..]);
        let s = Scenario::from_toml(&text, "inline.toml").unwrap_or_else(|e| panic!("{n}: {e}"));
        assert_eq!(s.links(), n);
        assert_eq!(s.redundancy(), n - 2);
    }
}
