//! Equality constraints and joint limits (Section II) in closed loop with the simulated
//! planar arm. An equality constraint: the `wrap` arm tracks its circle while its first
//! joint is held, a degree of redundancy used for the "additional task". (A fixed
//! orientation cannot be held along that circle: the wrist would leave the first three
//! links' reach; `wrap-oriented` turns it with the circle.) A joint limit: `limits`
//! keeps joint 1 below a bound that the free arm passes.

use arm_model::equality::KinematicFunction;
use arm_model::path::Trajectory;
use arm_model::scenario::Scenario;
use arm_model::Joints;
use controller::configuration::EqualityTask;
use controller::ConfigurationController;
use plant::{ArmDynamics, Simulator};

/// Runs `wrap` without its disk for `seconds`; returns, after the first second, the
/// largest end-effector error (m) and the largest excursion of joint 1 (rad).
fn run(held: bool, seconds: f64) -> (f64, f64) {
    let s = Scenario::resolve("wrap").unwrap();
    let q0 = Joints::<4>::from_column_slice(&s.arm.theta0);
    let mut ctl = ConfigurationController::<4>::from_scenario(&s);
    if held {
        let task = EqualityTask {
            function: KinematicFunction::JointAngle { joint: 0 },
            desired: Trajectory::fixed([q0[0]]),
            gains: s.controller.end_effector,
        };
        ctl = ctl.with_equality(task).unwrap();
    }
    let mut sim = Simulator::at_rest(ArmDynamics::<4>::from_scenario(&s), q0);
    let (mut error, mut turn) = (0.0f64, 0.0f64);
    for k in 0..(seconds / s.period_s) as u64 {
        let t = k as f64 * s.period_s;
        let out = ctl.step(t, &sim.q, &sim.qd, &[]);
        if t >= 1.0 {
            error = error.max((out.x - out.x_d).norm());
            turn = turn.max((sim.q[0] - q0[0]).abs());
        }
        sim.step(&out.tau, s.period_s);
    }
    (error, turn)
}

#[test]
fn holding_joint_1_keeps_it_while_the_circle_is_tracked() {
    let (free_error, free_turn) = run(false, 6.0);
    let (held_error, held_turn) = run(true, 6.0);
    println!("free: error {free_error:.4} m, turn {free_turn:.4} rad; held: error {held_error:.4} m, turn {held_turn:.4} rad");
    assert!(held_error <= 0.05, "the end-effector still tracks: {held_error} m");
    assert!(held_turn < 0.05, "joint 1 is held: {held_turn} rad");
    assert!(free_turn > 4.0 * held_turn, "without the constraint it turns: {free_turn} rad");
}

/// Joint limits as inequality constraints: `limits` is `wrap` with joint 1 capped at
/// -0.1 rad, which the free arm passes. Returns joint 1's largest angle and the most
/// constraints active at once.
fn run_limited(limited: bool) -> (f64, usize) {
    let mut s = Scenario::resolve("limits").unwrap();
    if !limited {
        s.joint_limits = None;
    }
    let q0 = Joints::<4>::from_column_slice(&s.arm.theta0);
    let mut ctl = ConfigurationController::<4>::from_scenario(&s);
    let mut sim = Simulator::at_rest(ArmDynamics::<4>::from_scenario(&s), q0);
    let mut obstacles = arm_model::obstacle::ObstacleList::new();
    let (mut highest, mut most) = (f64::NEG_INFINITY, 0);
    for k in 0..s.cycles() {
        let t = k as f64 * s.period_s;
        s.obstacles_at(t, &mut obstacles);
        let out = ctl.step(t, &sim.q, &sim.qd, &obstacles);
        highest = highest.max(sim.q[0]);
        most = most.max(out.active);
        sim.step(&out.tau, s.period_s);
    }
    (highest, most)
}

#[test]
fn a_joint_limit_holds_where_the_free_arm_passes_it() {
    let (free, _) = run_limited(false);
    let (limited, most) = run_limited(true);
    println!("joint 1 at most: free {free:.4} rad, limited {limited:.4} rad (limit -0.1), c at most {most}");
    assert!(free > -0.05, "the free arm passes the limit: {free} rad");
    assert!(limited < -0.1, "the limit holds: {limited} rad");
    // The limit counted in c, with the disk: both degrees of redundancy used.
    assert_eq!(most, 2);
}
