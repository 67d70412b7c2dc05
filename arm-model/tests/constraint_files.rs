//! Equality constraints and joint limits in scenario files (issue 14): the shipped
//! scenarios read as their comments say, and each bad value names its field.

use arm_model::equality::KinematicFunction;
use arm_model::joint_limits::{Inequality, Side};
use arm_model::scenario::{Scenario, ScenarioError};
use arm_model::spatial_scenario::{SpatialScenario, DEFAULT_LIMIT_LAYER_RAD};
use arm_model::Joints;

const WRAP: &str = include_str!("../../scenarios/wrap.toml");
const PANDA_WRAP: &str = include_str!("../../scenarios/panda-wrap.toml");
const PANDA: &str = include_str!("../../scenarios/arms/panda.urdf");

fn planar(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml(text, "test.toml")
}

fn spatial(text: &str) -> Result<SpatialScenario, ScenarioError> {
    SpatialScenario::from_toml(text, "test.toml", |p| (p == "arms/panda.urdf").then(|| PANDA.to_string()))
}

/// The field and problem of a scenario that must be refused.
fn invalid<T: std::fmt::Debug>(r: Result<T, ScenarioError>) -> (String, String) {
    match r {
        Err(ScenarioError::Invalid { field, problem, .. }) => (field, problem),
        other => panic!("not refused for a value: {other:?}"),
    }
}

const LINK_ANGLE: &str = "\n[[equality]]\nlink_angle = 4\ndesired = { offset = [0.0] }\n";

#[test]
fn the_shipped_constraint_scenarios_hold_what_their_comments_say() {
    let s = Scenario::resolve("wrap-oriented").unwrap();
    let tasks: Vec<_> = s.equality_tasks().collect();
    assert_eq!(tasks.len(), 1);
    assert_eq!(tasks[0].function, KinematicFunction::LinkAngle { link: 3 });
    // The end-effector's gains by default.
    assert_eq!(tasks[0].gains, s.controller.end_effector);
    // Z_d(0) is the start's orientation: the run starts on its path.
    let start: f64 = s.arm.theta0.iter().sum();
    assert!((tasks[0].desired.sample(0.0).p[0] - start).abs() < 1e-6);

    let s = Scenario::resolve("elbow").unwrap();
    let task = s.equality_tasks().next().unwrap();
    assert_eq!(task.function, KinematicFunction::PointCoordinate { link: 0, alpha: 1.0, axis: 1 });
    assert!((task.desired.sample(0.0).p[0] - s.arm.theta0[0].sin()).abs() < 1e-6);

    let s = Scenario::resolve("limits").unwrap();
    let limits = s.joint_limits::<4>().unwrap();
    assert_eq!((limits.max[0], limits.layer), (-0.1, 0.1));
    assert!(s.joint_limits::<5>().is_none(), "a 4-link arm's limits are not a 5-link arm's");
    let inside = Joints::<4>::new(-0.15, 0.0, 0.0, 0.0);
    let term = limits.term(0, &inside, &Joints::zeros());
    assert!(term.is_active() && term.side == Side::Upper);
}

#[test]
fn bad_equalities_name_their_field() {
    let cases = [
        // More equalities than the redundancy r = 2.
        (LINK_ANGLE.repeat(3), "equality", "r = 2"),
        (LINK_ANGLE.replace("link_angle = 4", "link_angle = 5"), "equality[0].link_angle", "1 to 4"),
        (LINK_ANGLE.replace("link_angle = 4", "link_angle = 0"), "equality[0].link_angle", "1-based"),
        (LINK_ANGLE.replace("link_angle = 4", "joint_angle = 9"), "equality[0].joint_angle", "1 to 4"),
        (LINK_ANGLE.replace("link_angle = 4", "link_angle = 4\njoint_angle = 1"), "equality[0]", "exactly one"),
        (LINK_ANGLE.replace("link_angle = 4\n", ""), "equality[0]", "exactly one"),
        (
            LINK_ANGLE.replace("link_angle = 4", "point = { link = 2, alpha_m = 1.5, axis = \"y\" }"),
            "equality[0].point.alpha_m",
            "at most 1",
        ),
        (
            LINK_ANGLE.replace("link_angle = 4", "point = { link = 2, alpha_m = 0.5, axis = \"z\" }"),
            "equality[0].point.axis",
            "planar",
        ),
        (LINK_ANGLE.replace("[0.0]", "[nan]"), "equality[0].desired.offset", "[-1000, 1000]"),
        (
            LINK_ANGLE.to_string() + "gains = { k = [0.5, 2.0, 2.0, 0.5, 0.5, 0.5], h = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], wp = -1.0, wv = 700.0 }\n",
            "equality[0].gains.wp",
            "positive",
        ),
    ];
    for (extra, field, problem) in cases {
        let (f, p) = invalid(planar(&(WRAP.to_string() + &extra)));
        assert_eq!(f, field, "{extra}: {p}");
        assert!(p.contains(problem), "{extra}: {p}");
    }
    // Two are within r = 2.
    assert_eq!(planar(&(WRAP.to_string() + &LINK_ANGLE.repeat(2))).unwrap().equality.len(), 2);
    // A 2-D path for a scalar: the parse names the key.
    let e = planar(&(WRAP.to_string() + &LINK_ANGLE.replace("[0.0]", "[0.0, 1.0]"))).unwrap_err();
    assert!(e.to_string().contains("offset") && e.to_string().contains("1-D"), "{e}");
}

#[test]
fn bad_joint_limits_name_their_field() {
    let limits = "\n[joint_limits]\nmin_rad = [-3.0, -3.0, -3.0, -3.0]\nmax_rad = [3.0, 3.0, 3.0, 3.0]\nboundary_layer_rad = 0.1\n";
    assert!(planar(&(WRAP.to_string() + limits)).unwrap().joint_limits::<4>().is_some());
    let cases = [
        ("max_rad = [3.0, 3.0, 3.0, 3.0]", "max_rad = [3.0, 3.0, 3.0]", "joint_limits.max_rad", "3 entries"),
        ("max_rad = [3.0, 3.0, 3.0, 3.0]", "", "joint_limits.max_rad", "missing"),
        (
            "min_rad = [-3.0, -3.0, -3.0, -3.0]",
            "min_rad = [-3.0, nan, -3.0, -3.0]",
            "joint_limits.min_rad[1]",
            "NaN",
        ),
        (
            "max_rad = [3.0, 3.0, 3.0, 3.0]",
            "max_rad = [3.0, 3.0, -2.95, 3.0]",
            "joint_limits.max_rad[2]",
            "twice",
        ),
        ("boundary_layer_rad = 0.1", "boundary_layer_rad = 0", "joint_limits.boundary_layer_rad", "positive"),
        // wrap starts with joint 2 at -1.73 rad.
        (
            "min_rad = [-3.0, -3.0, -3.0, -3.0]",
            "min_rad = [-3.0, -1.5, -3.0, -3.0]",
            "arm.theta0[1]",
            "outside",
        ),
    ];
    for (from, to, field, problem) in cases {
        let (f, p) = invalid(planar(&(WRAP.to_string() + &limits.replace(from, to))));
        assert_eq!(f, field, "{to}: {p}");
        assert!(p.contains(problem), "{to}: {p}");
    }
}

#[test]
fn a_urdf_arm_keeps_its_urdf_limits_and_refuses_planar_functions() {
    let s = spatial(PANDA_WRAP).unwrap();
    let limits = s.joint_limits::<7>().unwrap();
    assert_eq!(limits.layer, DEFAULT_LIMIT_LAYER_RAD);
    for k in 0..7 {
        assert_eq!([limits.min[k], limits.max[k]], s.model.limits[k], "joint {}", k + 1);
    }
    let layer = PANDA_WRAP.to_string() + "\n[joint_limits]\nboundary_layer_rad = 0.2\n";
    assert_eq!(spatial(&layer).unwrap().joint_limits::<7>().unwrap().layer, 0.2);
    let own = PANDA_WRAP.to_string()
        + "\n[joint_limits]\nmin_rad = [0, 0, 0, 0, 0, 0, 0]\nboundary_layer_rad = 0.2\n";
    let (f, p) = invalid(spatial(&own));
    assert_eq!(f, "joint_limits.min_rad");
    assert!(p.contains("URDF"), "{p}");
    let (f, p) = invalid(spatial(&(PANDA_WRAP.to_string() + LINK_ANGLE)));
    assert_eq!(f, "equality[0].link_angle");
    assert!(p.contains("planar"), "{p}");
    // The Panda has r = 4: four equalities fit, five do not.
    let joint = "\n[[equality]]\njoint_angle = 1\ndesired = { offset = [0.0] }\n";
    assert_eq!(spatial(&(PANDA_WRAP.to_string() + &joint.repeat(4))).unwrap().equality.len(), 4);
    let (f, p) = invalid(spatial(&(PANDA_WRAP.to_string() + &joint.repeat(5))));
    assert_eq!(f, "equality");
    assert!(p.contains("r = 4"), "{p}");
    // A point's height on the Panda: z is a coordinate in space.
    let height =
        "\n[[equality]]\npoint = { link = 4, alpha_m = 0.1, axis = \"z\" }\ndesired = { offset = [0.5] }\n";
    let task = spatial(&(PANDA_WRAP.to_string() + height)).unwrap().equality_tasks().next().unwrap();
    assert_eq!(task.function, KinematicFunction::PointCoordinate { link: 3, alpha: 0.1, axis: 2 });
}
