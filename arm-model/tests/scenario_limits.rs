//! Scenario values that would hang a run or exhaust memory are errors that name the
//! file and the field (docs/architecture.md, "Faults and bad input"); values inside the
//! bounds still load.

use arm_model::bounds::{MAX_CYCLES, MAX_DURATION_S};
use arm_model::scenario::{Scenario, ScenarioError};

const WRAP: &str = include_str!("../../scenarios/wrap.toml");
const RECTANGLE: &str = include_str!("../../scenarios/rectangle.toml");
const MOVING: &str = include_str!("../../scenarios/moving-obstacle.toml");
const THREE_AT_ONCE: &str = include_str!("../../supervisor/tests/fixtures/three-at-once.toml");

/// `text` with `from` replaced once; the replacement must apply, or the test is void.
fn with(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "`{from}` is not in the scenario");
    text.replacen(from, to, 1)
}

/// Loads `text` and returns the field and problem of its `Invalid` error.
fn invalid(text: &str) -> (String, String) {
    match Scenario::from_toml(text, "limits.toml") {
        Err(e @ ScenarioError::Invalid { .. }) => {
            let shown = e.to_string();
            assert!(shown.starts_with("limits.toml: "), "the file is not named: {shown}");
            let ScenarioError::Invalid { field, problem, .. } = e else { unreachable!() };
            assert!(shown.contains(&field), "{shown}");
            (field, problem)
        }
        other => panic!("expected an invalid-field error, got {other:?}"),
    }
}

fn assert_names(text: &str, field: &str) -> String {
    let (got, problem) = invalid(text);
    assert_eq!(got, field, "{problem}");
    problem
}

#[test]
fn the_fixture_and_every_builtin_scenario_are_inside_the_bounds() {
    for name in arm_model::builtin::builtin_names() {
        Scenario::resolve(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    Scenario::from_toml(THREE_AT_ONCE, "three-at-once.toml").unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn a_duration_of_1e12_s_is_named_instead_of_a_huge_allocation() {
    let problem = assert_names(&with(WRAP, "duration_s = 14.0", "duration_s = 1e12"), "duration_s");
    assert!(problem.contains(&MAX_DURATION_S.to_string()), "{problem}");
}

#[test]
fn too_many_cycles_are_named_even_within_the_longest_duration() {
    let text = with(WRAP, "duration_s = 14.0", "duration_s = 3600.0");
    let text = with(&text, "period_s = 0.001", "period_s = 0.0001");
    let problem = assert_names(&text, "duration_s");
    assert!(problem.contains(&MAX_CYCLES.to_string()), "{problem}");
    // The same hour at 1 kHz is exactly the most cycles a run may have: it loads.
    let hour = Scenario::from_toml(&with(WRAP, "duration_s = 14.0", "duration_s = 3600.0"), "hour.toml")
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(hour.cycles(), MAX_CYCLES);
}

#[test]
fn a_run_shorter_than_one_period_is_named() {
    assert_names(&with(WRAP, "duration_s = 14.0", "duration_s = 1e-5"), "duration_s");
}

#[test]
fn periods_outside_0_1_to_10_ms_are_named() {
    for p in ["1e-5", "0.1", "nan", "inf", "-0.001"] {
        assert_names(&with(WRAP, "period_s = 0.001", &format!("period_s = {p}")), "period_s");
    }
}

#[test]
fn extreme_link_values_are_named() {
    let first = "{ length_m = 1.0, mass_kg = 10.0, friction_nms = 40.0 }";
    for (value, field) in [
        ("{ length_m = 1e308, mass_kg = 10.0, friction_nms = 40.0 }", "arm.links[0].length_m"),
        ("{ length_m = 10.5, mass_kg = 10.0, friction_nms = 40.0 }", "arm.links[0].length_m"),
        ("{ length_m = 1e-300, mass_kg = 10.0, friction_nms = 40.0 }", "arm.links[0].length_m"),
        ("{ length_m = 1.0, mass_kg = 1e308, friction_nms = 40.0 }", "arm.links[0].mass_kg"),
        ("{ length_m = 1.0, mass_kg = 1e-300, friction_nms = 40.0 }", "arm.links[0].mass_kg"),
        ("{ length_m = 1.0, mass_kg = 10.0, friction_nms = 1e308 }", "arm.links[0].friction_nms"),
    ] {
        assert_names(&with(WRAP, first, value), field);
    }
}

#[test]
fn extreme_arm_values_are_named() {
    for (from, to, field) in [
        ("theta0 = [-0.313,", "theta0 = [1e308,", "arm.theta0[0]"),
        ("-1.73, 1.73, -1.73]", "-1.73, 1.73, -100.0]", "arm.theta0[3]"),
        ("torque_limit_nm = 1000.0", "torque_limit_nm = 1e308", "arm.torque_limit_nm"),
        ("brake_damping_nms = 200.0", "brake_damping_nms = 1e308", "arm.brake_damping_nms"),
    ] {
        assert_names(&with(WRAP, from, to), field);
    }
}

#[test]
fn extreme_gains_are_named() {
    for (from, to, field) in [
        ("k = [0.5, 2.0,", "k = [1e308, 2.0,", "controller.end_effector.k[0]"),
        ("wp = 6000.0", "wp = 1e308", "controller.end_effector.wp"),
        ("wv = 350.0", "wv = 1e308", "controller.constraint.wv"),
        ("soi_growth_gain_s = 0.3", "soi_growth_gain_s = 1e308", "avoidance.soi_growth_gain_s"),
        ("soi_growth_max_m = 0.1", "soi_growth_max_m = 1e308", "avoidance.soi_growth_max_m"),
    ] {
        assert_names(&with(WRAP, from, to), field);
    }
}

#[test]
fn extreme_paths_and_obstacles_are_named() {
    for (text, from, to, field) in [
        (WRAP, "omega = 0.25", "omega = 1e308", "desired.omega"),
        (WRAP, "sin_amp = [2.4, 0.0]", "sin_amp = [1e308, 0.0]", "desired.sin_amp"),
        (
            WRAP,
            "centre = { offset = [0.5, 0.75] }",
            "centre = { offset = [1e308, 0.75] }",
            "disk[0].centre.offset",
        ),
        (WRAP, "radius_m = 0.65", "radius_m = 1e308", "disk[0].radius_m"),
        (WRAP, "soi_radius_m = 0.75", "soi_radius_m = 1e308", "disk[0].soi_radius_m"),
        (MOVING, "omega = 0.5 }", "omega = 1e3 }", "disk[0].centre.omega"),
        (RECTANGLE, "size_m = [inf, inf]", "size_m = [1e308, inf]", "rectangle[0].size_m[0]"),
        (RECTANGLE, "boundary_layer_m = 0.05", "boundary_layer_m = 1e308", "rectangle[0].boundary_layer_m"),
    ] {
        assert_names(&with(text, from, to), field);
    }
}

#[test]
fn a_held_point_out_of_reach_names_the_offset() {
    let text = with(MOVING, "offset = [2.8284271247461903, 0.0]", "offset = [4.5, 0.0]");
    let problem = assert_names(&text, "desired.offset");
    assert!(problem.contains("reach"), "{problem}");
}

/// Wrap's circle moved right by 0.7 m starts in reach but leaves it at t = 2 pi.
#[test]
fn a_path_that_leaves_the_reach_during_the_run_is_named_with_the_time() {
    let text = with(WRAP, "offset = [1.0, 0.0]", "offset = [1.7, 0.0]");
    let problem = assert_names(&text, "desired");
    let t: f64 = problem
        .split("t = ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no time in: {problem}"));
    assert!(t > 1.0 && t < 2.0 * std::f64::consts::PI, "left the reach at {t}: {problem}");
    // The same path over the first two seconds only stays in reach: it loads.
    let short = with(&text, "duration_s = 14.0", "duration_s = 2.0");
    Scenario::from_toml(&short, "short.toml").unwrap_or_else(|e| panic!("{e}"));
}

/// A long first link cannot fold back to the base: the workspace is an annulus.
#[test]
fn a_held_point_inside_the_unreachable_core_is_named() {
    let first = "{ length_m = 1.0, mass_kg = 10.0, friction_nms = 40.0 }";
    let text = with(MOVING, first, "{ length_m = 5.0, mass_kg = 10.0, friction_nms = 40.0 }");
    // Reach 8 m, but the arm cannot come nearer the base than 5 - 3 = 2 m.
    let near = with(&text, "offset = [2.8284271247461903, 0.0]", "offset = [1.0, 0.0]");
    let problem = assert_names(&near, "desired.offset");
    assert!(problem.contains("cannot fold"), "{problem}");
    Scenario::from_toml(&text, "far.toml").unwrap_or_else(|e| panic!("{e}"));
}

/// The value that used to hang `supervisor start`: named, and shown as `1e308`.
#[test]
fn a_link_of_1e308_m_is_named_with_its_value_in_short() {
    let first = "{ length_m = 1.0, mass_kg = 10.0, friction_nms = 40.0 }";
    let text = with(WRAP, first, "{ length_m = 1e308, mass_kg = 10.0, friction_nms = 40.0 }");
    let problem = assert_names(&text, "arm.links[0].length_m");
    assert!(problem.ends_with("is 1e308"), "{problem}");
    assert!(problem.contains("[0.001, 10] m"), "{problem}");
}

const CLOSING: &str = include_str!("../../scenarios/closing-disks.toml");

/// Bad paths of every kind name their field (README.md, "Scenarios").
#[test]
fn bad_paths_name_their_field() {
    let first = "centre = { start = [0.5, 1.3], velocity = [0.0, -0.25] }";
    let p = assert_names(
        &with(CLOSING, first, "centre = { waypoints = [[0.0, 0.5, 1.3], [2.0, 0.5, 0.8], [1.5, 0.5, 0.5]] }"),
        "disk[0].centre.waypoints[2]",
    );
    assert!(p.contains("times must increase"), "{p}");
    assert_names(
        &with(CLOSING, first, "centre = { waypoints = [[0.0, 0.5, 1.3], [1.0, nan, 0.8]] }"),
        "disk[0].centre.waypoints[1]",
    );
    assert_names(
        &with(CLOSING, first, "centre = { waypoints = [[-1.0, 0.5, 1.3]] }"),
        "disk[0].centre.waypoints[0][0]",
    );
    assert_names(
        &with(CLOSING, first, "centre = { start = [0.5, inf], velocity = [0.0, -0.25] }"),
        "disk[0].centre.start",
    );
    assert_names(
        &with(CLOSING, first, "centre = { start = [0.5, 1.3], velocity = [0.0, nan] }"),
        "disk[0].centre.velocity",
    );
    // Inside the speed bound, but it would leave the position bounds within the run.
    let p = assert_names(
        &with(CLOSING, first, "centre = { start = [999.0, 1.3], velocity = [90.0, 0.0] }"),
        "disk[0].centre.velocity",
    );
    assert!(p.contains("by the end of the run"), "{p}");
    // Keys of two kinds, or of none: refused by the parser, with the kinds spelled out.
    for bad in ["centre = { start = [0.5, 1.3], omega = 1.0 }", "centre = { }"] {
        let e = Scenario::from_toml(&with(CLOSING, first, bad), "limits.toml").unwrap_err().to_string();
        assert!(e.contains("a path is one of"), "{bad}: {e}");
    }
}

/// Waypoints and constant velocity load for the desired path too, and its reach is
/// checked at every instant: a waypoint outside the workspace is caught.
#[test]
fn a_desired_path_of_any_kind_must_stay_in_reach() {
    let desired = "offset = [3.910672978251212, 0.5910404133226791]";
    let near = "waypoints = [[0.0, 3.910672978251212, 0.5910404133226791], [2.0, 3.5, 0.5]]";
    Scenario::from_toml(&with(CLOSING, desired, near), "limits.toml").unwrap();
    let far = "waypoints = [[0.0, 3.910672978251212, 0.5910404133226791], [2.0, 4.5, 0.5]]";
    let p = assert_names(&with(CLOSING, desired, far), "desired");
    assert!(p.contains("beyond the arm's reach"), "{p}");
    let gone = "start = [3.910672978251212, 0.5910404133226791]\nvelocity = [0.2, 0.0]";
    assert_names(&with(CLOSING, desired, gone), "desired");
}

const OUTSIDE: &str = include_str!("../../scenarios/outside-obstacles.toml");

#[test]
fn bad_obstacle_input_declarations_name_their_field() {
    let ids = "ids = [1, 2, 3]";
    assert!(assert_names(&with(OUTSIDE, ids, "ids = [1, 2, 1]"), "obstacle_input.ids[2]").contains("twice"));
    assert_names(&with(OUTSIDE, ids, "ids = []"), "obstacle_input.ids");
    // Eight obstacles in all: wrap has one of its own, so seven ids at most.
    let wrap_with = |ids: &str| format!("{WRAP}\n[obstacle_input]\n{ids}\n");
    Scenario::from_toml(&wrap_with("ids = [1, 2, 3, 4, 5, 6, 7]"), "ok.toml").expect("seven ids fit");
    let problem = assert_names(&wrap_with("ids = [1, 2, 3, 4, 5, 6, 7, 8]"), "obstacle_input.ids");
    assert!(problem.contains("1 of them the file's"), "{problem}");
    let life = "max_lifetime_s = 1.0";
    assert_names(&with(OUTSIDE, life, "max_lifetime_s = 0.0"), "obstacle_input.max_lifetime_s");
    assert_names(&with(OUTSIDE, life, "max_lifetime_s = 1e9"), "obstacle_input.max_lifetime_s");
    let expiry = r#"on_expiry = "abort""#;
    let Err(ScenarioError::Parse { message, .. }) =
        Scenario::from_toml(&with(OUTSIDE, expiry, r#"on_expiry = "ignore""#), "x.toml")
    else {
        panic!("an unknown on_expiry must not load")
    };
    assert!(message.contains("abort") && message.contains("remove"), "{message}");
}
