//! The control step allocates nothing, on the benchmarked cases themselves: a counting
//! global allocator watches 1000 steps of each (docs/architecture.md,
//! "Performance targets").

use crate::counting_alloc::allocations;

/// Runs `step` for 1000 cycles; the last active count and the allocations made.
fn watched(mut step: impl FnMut(f64) -> usize) -> (usize, usize) {
    let before = allocations();
    let mut active = 0;
    for k in 0..1000 {
        active = step(k as f64 * 1e-3);
    }
    (active, allocations() - before)
}

#[test]
fn a_four_link_step_with_two_active_constraints_allocates_nothing() {
    let (mut ctl, q, qd, obstacles) = benches::two_constraint_case();
    let (active, allocated) = watched(|t| ctl.step(t, &q, &qd, &obstacles).active);
    assert_eq!((active, allocated), (2, 0), "active constraints, allocations");
}

/// With equality constraints of every kind (Section II) beside the inequality ones.
#[test]
fn a_step_with_equality_constraints_allocates_nothing() {
    use arm_model::equality::KinematicFunction;
    use controller::configuration::EqualityTask;
    let (ctl, q, qd, obstacles) = benches::two_constraint_case();
    let gains = arm_model::scenario::Scenario::resolve("wrap").unwrap().controller.end_effector;
    let functions = [
        KinematicFunction::JointAngle { joint: 0 },
        KinematicFunction::LinkAngle { link: 3 },
        KinematicFunction::PointCoordinate { link: 1, alpha: 1.0, axis: 1 },
    ];
    let mut ctl = functions.iter().fold(ctl, |c, &function| {
        let desired = arm_model::path::Trajectory::fixed([0.1]);
        c.with_equality(EqualityTask { function, desired, gains }).unwrap()
    });
    let (active, allocated) = watched(|t| ctl.step(t, &q, &qd, &obstacles).active);
    // c: the three equalities and the two inequalities.
    assert_eq!((active, allocated), (3 + 2, 0), "active constraints, allocations");
}

#[test]
fn a_seven_joint_step_with_four_active_constraints_allocates_nothing() {
    let (mut ctl, q, qd, obstacles) = benches::four_constraint_case();
    let (active, allocated) = watched(|t| ctl.step(t, &q, &qd, &obstacles).active);
    assert_eq!((active, allocated), (4, 0), "active constraints, allocations");
}

/// Joint limits as inequality constraints, and the supervisor's monitor counting them
/// with an equality constraint: the `limits` and `wrap-oriented` scenarios' own.
#[test]
fn joint_limits_and_the_monitor_of_both_kinds_allocate_nothing() {
    use arm_model::monitor::SafetyMonitor;
    use arm_model::obstacle::ObstacleList;
    use arm_model::scenario::Scenario;
    use arm_model::Joints;
    use controller::ConfigurationController;
    let s = Scenario::resolve("limits").unwrap();
    let mut ctl = ConfigurationController::<4>::from_scenario(&s);
    let mut obstacles = ObstacleList::new();
    s.obstacles_at(0.0, &mut obstacles);
    // Joint 1 inside its upper limit's layer, moving up.
    let q = Joints::<4>::new(-0.15, -1.73, 1.73, -1.73);
    let qd = Joints::<4>::new(0.2, 0.0, 0.0, 0.0);
    let (active, allocated) = watched(|t| ctl.step(t, &q, &qd, &obstacles).active);
    assert_eq!((active, allocated), (1, 0), "the active limit, allocations");

    let oriented = Scenario::resolve("wrap-oriented").unwrap();
    let mut monitor = SafetyMonitor::<4>::of_scenario(&oriented);
    let q = Joints::<4>::from_column_slice(&oriented.arm.theta0);
    let (active, allocated) = watched(|t| monitor.observe(t, &q, &qd, &obstacles).active);
    assert_eq!((active, allocated), (1, 0), "the equality, allocations");
}

/// Recording a row, to trajectory.csv and run.mcap, allocates nothing: the one
/// recorder's rows of a planar arm and of a spatial one.
#[test]
fn recording_a_row_of_either_kind_of_arm_allocates_nothing() {
    use arm_model::monitor::SafetyMonitor;
    use arm_model::obstacle::ObstacleList;
    use arm_model::scenario::Scenario;
    use arm_model::spatial_scenario::SpatialScenario;
    use arm_model::Joints;
    use recording::record::{RecordTo, Recorder, Row};
    let tmp = tempfile::tempdir().unwrap();

    let s = Scenario::resolve("wrap").unwrap();
    let (planar, spatial) = (tmp.path().join("planar"), tmp.path().join("spatial"));
    std::fs::create_dir_all(&planar).unwrap();
    let mut recorder = Recorder::<4>::new(&s, &RecordTo::Dir(planar), None).unwrap();
    let mut monitor = SafetyMonitor::<4>::of_scenario(&s);
    let mut obstacles = ObstacleList::new();
    s.obstacles_at(0.0, &mut obstacles);
    let q = Joints::<4>::from_column_slice(&s.arm.theta0);
    let qd = Joints::<4>::repeat(0.01);
    let mut row = |t: f64| {
        let seen = monitor.observe(t, &q, &qd, &obstacles);
        Row { t, q, qd, tau: qd, seen, tracking: true, latency: None, obstacles: obstacles.clone() }
    };
    // The first rows fill the buffers; the next thousand must find them made.
    for k in 0..10 {
        recorder.push(&row(k as f64 * 1e-3));
    }
    let (_, allocated) = watched(|t| {
        recorder.push(&row(0.01 + t));
        0
    });
    assert_eq!(allocated, 0, "planar rows, allocations");

    let p = SpatialScenario::resolve("panda-wrap").unwrap();
    std::fs::create_dir_all(&spatial).unwrap();
    let mut recorder = Recorder::<7, 3, _>::spatial(&p, &RecordTo::Dir(spatial), None).unwrap();
    let mut monitor = SafetyMonitor::<7, 3, _>::of_spatial(&p).unwrap();
    let mut obstacles = ObstacleList::<3>::new();
    p.obstacles_at(0.0, &mut obstacles);
    let q = p.theta0::<7>();
    let qd = Joints::<7>::repeat(0.01);
    let mut row = |t: f64| {
        let seen = monitor.observe(t, &q, &qd, &obstacles);
        Row { t, q, qd, tau: qd, seen, tracking: true, latency: None, obstacles: obstacles.clone() }
    };
    for k in 0..10 {
        recorder.push(&row(k as f64 * 1e-3));
    }
    let (_, allocated) = watched(|t| {
        recorder.push(&row(0.01 + t));
        0
    });
    assert_eq!(allocated, 0, "spatial rows, allocations");
}
