//! Benchmarks of the stack (see `benches/`). Shared set-ups live here so that the
//! benchmarks and their sanity tests measure the same thing.

pub mod conditions;
pub mod floors;
pub mod optimality;

use arm_model::links::{Kinematics, LinkSegments};
use arm_model::obstacle::Obstacle;
use arm_model::path::Trajectory;
use arm_model::scenario::Scenario;
use arm_model::spatial::{SpatialArm, Vec3};
use arm_model::{Joints, Vec2};
use controller::{ConfigurationController, ControllerSettings};

/// The planar controller-step case of docs/architecture.md, "Performance targets": 4
/// links, 2 active constraints. A straight arm with disks over links 2 and 3, the wrap
/// scenario's gains.
pub fn two_constraint_case() -> (ConfigurationController<4>, Joints<4>, Joints<4>, [Obstacle; 2]) {
    let scenario = Scenario::resolve("wrap").expect("built-in scenario");
    let ctl = ConfigurationController::<4>::from_scenario(&scenario);
    let q = Joints::<4>::new(0.0, 0.0, 0.0, 0.0);
    let qd = Joints::<4>::new(0.1, -0.2, 0.3, 0.1);
    let obstacles =
        [Obstacle::disk(Vec2::new(1.5, 0.5), 0.2, 0.6), Obstacle::disk(Vec2::new(2.5, -0.5), 0.2, 0.6)];
    (ctl, q, qd, obstacles)
}

/// The Franka Emika Panda as the repository ships it, to its tool centre point, with
/// capsules of 6 to 8 cm.
pub fn panda() -> SpatialArm<7> {
    let urdf = arm_model::urdf::read(include_str!("../../scenarios/arms/panda.urdf"), "panda_hand_tcp")
        .expect("the shipped URDF reads");
    SpatialArm::from_urdf(&urdf, [0.08, 0.08, 0.07, 0.07, 0.07, 0.06, 0.06]).expect("7 joints")
}

/// The spatial controller-step case of docs/architecture.md, "Performance targets": 7
/// joints, 4 active constraints. The Panda in its ready pose holding its tool centre
/// point, with a sphere beside each of four links (inside their SOIs), the wrap
/// scenario's gains.
pub fn four_constraint_case(
) -> (ConfigurationController<7, 3, SpatialArm<7>>, Joints<7>, Joints<7>, [Obstacle<3>; 4]) {
    let scenario = Scenario::resolve("wrap").expect("built-in scenario");
    let arm = panda();
    let q = Joints::<7>::from([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]);
    let qd = Joints::<7>::from([0.1, -0.2, 0.3, 0.1, -0.1, 0.2, 0.05]);
    let pose = arm.pose(&q);
    // 0.12 m out (the base frame's y) from a point of links 1, 3, 5 and 6, SOI 0.13 m;
    // on link 1 nearer its start, so that link 2 keeps out of that SOI.
    let beside = |link: usize, along: f64| {
        let at = pose.start(link) + along * pose.length(link) * pose.axis(link);
        Obstacle::sphere(at + Vec3::new(0.0, 0.12, 0.0), 0.03, 0.13)
    };
    let obstacles = [beside(1, 0.3), beside(3, 0.5), beside(5, 0.5), beside(6, 0.5)];
    let settings = ControllerSettings::of(scenario.period_s, &scenario.controller, &scenario.avoidance);
    let ctl = ConfigurationController::new(arm, Trajectory::fixed(pose.tip().into()), settings);
    (ctl, q, qd, obstacles)
}

#[cfg(test)]
mod tests {
    use arm_model::constraints::Inequality;

    #[test]
    fn the_benchmarked_case_has_two_active_constraints() {
        let (mut ctl, q, qd, obstacles) = super::two_constraint_case();
        assert_eq!(ctl.step(0.0, &q, &qd, &obstacles).active, 2);
    }

    #[test]
    fn the_seven_joint_case_has_four_active_constraints() {
        let (mut ctl, q, qd, obstacles) = super::four_constraint_case();
        let out = ctl.step(0.0, &q, &qd, &obstacles);
        let active: Vec<_> =
            ctl.pairs().iter().filter(|p| p.is_active()).map(|p| (p.link, p.obstacle)).collect();
        assert_eq!(out.active, 4, "{active:?}");
    }
}
