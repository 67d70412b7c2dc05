//! Spatial scenario files (docs/architecture.md, "Spatial arms", item 6): the shipped
//! ones load with their URDF, a file finds its URDF beside it, and each kind of bad
//! value names the field.

use arm_model::builtin::builtin_spatial_names;
use arm_model::scenario::{Scenario, ScenarioError};
use arm_model::spatial_scenario::SpatialScenario;

const WRAP: &str = include_str!("../../scenarios/panda-wrap.toml");
const PANDA: &str = include_str!("../../scenarios/arms/panda.urdf");

fn from_text(text: &str) -> Result<SpatialScenario, ScenarioError> {
    SpatialScenario::from_toml(text, "test.toml", |p| (p == "arms/panda.urdf").then(|| PANDA.to_string()))
}

/// The field and the problem of a bad variant of panda-wrap.
fn invalid(from: &str, to: &str) -> (String, String) {
    assert!(WRAP.contains(from), "{from}");
    match from_text(&WRAP.replacen(from, to, 1)) {
        Err(ScenarioError::Invalid { field, problem, .. }) => (field, problem),
        other => panic!("{to}: {other:?}"),
    }
}

#[test]
fn every_shipped_spatial_scenario_loads_a_seven_joint_panda() {
    for name in builtin_spatial_names() {
        let s = SpatialScenario::resolve(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(s.name, name);
        assert_eq!((s.joints(), s.redundancy()), (7, 4));
        assert_eq!(s.model.name, "panda");
        assert!(s.spatial_arm::<7>().is_some() && s.spatial_arm::<6>().is_none());
        assert!(!s.sphere.is_empty(), "{name}");
        assert!(s.arm.gravity_compensation && s.gravity().z < 0.0);
    }
}

#[test]
fn a_file_reads_its_urdf_relative_to_itself() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("arms")).unwrap();
    std::fs::write(dir.path().join("arms/panda.urdf"), PANDA).unwrap();
    let path = dir.path().join("mine.toml");
    std::fs::write(&path, WRAP.replace("name = \"panda-wrap\"", "name = \"mine\"")).unwrap();
    assert_eq!(SpatialScenario::resolve(path.to_str().unwrap()).unwrap().name, "mine");
    std::fs::write(&path, WRAP.replace("arms/panda.urdf", "arms/missing.urdf")).unwrap();
    let e = SpatialScenario::load(&path).unwrap_err().to_string();
    assert!(e.contains("field `arm.urdf`") && e.contains("arms/missing.urdf"), "{e}");
}

#[test]
fn bad_values_name_their_field() {
    let cases = [
        ("tip = \"panda_hand_tcp\"", "tip = \"panda_finger\"", "arm.tip", "no link `panda_finger`"),
        ("radii_m = [0.08, 0.08, ", "radii_m = [0.08, ", "arm.radii_m", "6 entries for the URDF's 7"),
        ("radii_m = [0.08, 0.08, ", "radii_m = [-0.08, 0.08, ", "arm.radii_m[0]", "zero or more"),
        ("friction_nms = [2.0, ", "friction_nms = [nan, ", "arm.friction_nms[0]", "NaN"),
        ("-2.006091", "-0.01", "arm.theta0[3]", "outside joint `panda_joint4`'s limits [-3.0718, -0.0698]"),
        (
            "gravity_m_s2 = [0.0, 0.0, -9.81]",
            "gravity_m_s2 = [0.0, 0.0, -981.0]",
            "arm.gravity_m_s2",
            "[-100, 100]",
        ),
        ("offset = [0.5, 0.0, 0.45]", "offset = [1.5, 0.0, 0.45]", "desired", "beyond the arm's reach"),
        ("soi_radius_m = 0.16", "soi_radius_m = 0.05", "sphere[0].soi_radius_m", "larger than the obstacle"),
        ("torque_limit_nm = 87.0", "torque_limit_nm = 0.0", "arm.torque_limit_nm", "positive"),
        ("wp = 6000.0", "wp = -1.0", "controller.end_effector.wp", "positive"),
    ];
    for (from, to, field, problem) in cases {
        let (f, p) = invalid(from, to);
        assert_eq!(f, field, "{to}: {p}");
        assert!(p.contains(problem), "{to}: {p}");
    }
    let e =
        from_text(&WRAP.replace("offset = [0.5, 0.0, 0.45]", "offset = [0.5, 0.0]")).unwrap_err().to_string();
    assert!(e.contains("`offset` holds 2 entries; a path in 3-D needs 3"), "{e}");
    let with_box = format!("{WRAP}\n[[box]]\ncorner = {{ start = [0.0, 0.0, 0.0] }}\nsize_m = [0.1, 0.0, 0.1]\nboundary_layer_m = 0.05\n");
    let e = from_text(&with_box).unwrap_err().to_string();
    assert!(e.contains("`box[0].size_m[1]`"), "{e}");
}

/// A spatial file takes `[obstacle_input]` as a planar one does, checked by the same
/// rules (one place: `ObstacleInputSpec::check`).
#[test]
fn a_spatial_file_declares_outside_obstacles_as_a_planar_one() {
    let with = |table: &str| format!("{WRAP}\n[obstacle_input]\n{table}\n");
    let s = from_text(&with("ids = [9, 10]\nmax_lifetime_s = 0.5")).unwrap();
    assert_eq!(s.input_ids(), &[9, 10]);
    assert!(from_text(WRAP).unwrap().input_ids().is_empty());
    for (table, field, problem) in [
        ("ids = [9, 9]", "obstacle_input.ids[1]", "named twice"),
        ("ids = []", "obstacle_input.ids", "must name 1 to"),
        ("ids = [9]\nmax_lifetime_s = 0.0", "obstacle_input.max_lifetime_s", "positive"),
    ] {
        match from_text(&with(table)) {
            Err(ScenarioError::Invalid { field: f, problem: p, .. }) => {
                assert_eq!(f, field, "{table}: {p}");
                assert!(p.contains(problem), "{table}: {p}");
            }
            other => panic!("{table}: {other:?}"),
        }
    }
}

/// A spatial file given where a planar scenario is read says what it is.
#[test]
fn the_planar_reader_names_a_spatial_arm_for_what_it_is() {
    let e = Scenario::from_toml(WRAP, "panda-wrap.toml").unwrap_err().to_string();
    assert!(e.contains("field `arm.urdf`") && e.contains("spatial arm"), "{e}");
    let e = Scenario::resolve("panda-wrap").unwrap_err().to_string();
    assert!(e.contains("scenarios/panda-wrap.toml") && e.contains("spatial arm"), "{e}");
}
