//! Benchmarks of the stack (see `benches/`). Shared set-ups live here so that the
//! benchmarks and their sanity tests measure the same thing.

pub mod conditions;
pub mod floors;

use arm_model::obstacle::Obstacle;
use arm_model::scenario::Scenario;
use arm_model::{Joints, Vec2};
use controller::ConfigurationController;

/// The controller-step case of SPEC section 10: 4 links, 2 active constraints. A
/// straight arm with disks over links 2 and 3, the wrap scenario's gains.
pub fn two_constraint_case() -> (ConfigurationController<4>, Joints<4>, Joints<4>, [Obstacle; 2]) {
    let scenario = Scenario::resolve("wrap").expect("built-in scenario");
    let ctl = ConfigurationController::<4>::from_scenario(&scenario);
    let q = Joints::<4>::new(0.0, 0.0, 0.0, 0.0);
    let qd = Joints::<4>::new(0.1, -0.2, 0.3, 0.1);
    let obstacles =
        [Obstacle::disk(Vec2::new(1.5, 0.5), 0.2, 0.6), Obstacle::disk(Vec2::new(2.5, -0.5), 0.2, 0.6)];
    (ctl, q, qd, obstacles)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_benchmarked_case_has_two_active_constraints() {
        let (mut ctl, q, qd, obstacles) = super::two_constraint_case();
        assert_eq!(ctl.step(0.0, &q, &qd, &obstacles).active, 2);
    }
}
