//! An equality constraint (Section II) in closed loop with the simulated planar arm: the
//! `wrap` arm tracks its circle while its first joint is held, a degree of redundancy
//! used for the "additional task". (Its end-effector's orientation cannot be held along
//! that circle: at a fixed angle the wrist would leave the first three links' reach.)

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
