//! The plant's cycle allocates nothing: a counting global allocator watches one RK4
//! step and the watchdog's decision, with good, missing and bad torques.

use arm_model::scenario::Scenario;
use arm_model::Joints;
use plant::watchdog::{Incoming, Watchdog};
use plant::{ArmDynamics, Simulator};

use crate::counting_alloc::allocations;

#[test]
fn a_plant_cycle_allocates_nothing() {
    let s = Scenario::resolve("wrap").unwrap();
    let mut sim = Simulator::at_rest(
        ArmDynamics::<4>::from_scenario(&s),
        Joints::<4>::from_column_slice(&s.arm.theta0),
    );
    let mut watchdog = Watchdog::<4>::new(s.arm.torque_limit_nm, s.arm.brake_damping_nms);
    let good = [20.0, -10.0, 5.0, 1.0];
    let nan = [f64::NAN, 0.0, 0.0, 0.0];
    let before = allocations();
    for k in 0..1000 {
        let incoming = match k % 5 {
            0 => Incoming::Missing,
            1 => Incoming::Torque(&nan),
            _ => Incoming::Torque(&good),
        };
        let d = watchdog.decide(incoming, &sim.qd);
        sim.step(&d.tau, 1e-3);
    }
    assert_eq!(allocations() - before, 0, "the plant's cycle allocated");
    assert!(sim.qd.norm() > 0.0, "the arm moved");
}

/// The spatial arm's step (docs/architecture.md, "Spatial arms"): RK4 over the Panda's
/// Newton-Euler and composite-rigid-body dynamics with gravity, and the driver's gravity
/// compensation.
#[test]
fn a_spatial_plant_step_allocates_nothing() {
    let s = arm_model::spatial_scenario::SpatialScenario::resolve("panda-wrap").unwrap();
    let friction: [f64; 7] = s.arm.friction_nms.clone().try_into().unwrap();
    let dynamics = plant::SpatialDynamics::<7>::from_urdf(&s.model, friction, s.gravity()).unwrap();
    let mut sim = Simulator::at_rest(dynamics, s.theta0::<7>());
    let tau = Joints::<7>::from([2.0, -1.0, 0.5, 1.0, 0.2, -0.1, 0.05]);
    let before = allocations();
    for _ in 0..1000 {
        let applied = tau + sim.arm.gravity_torque(&sim.q);
        sim.try_step(&applied, 1e-3).unwrap();
    }
    assert_eq!(allocations() - before, 0, "the spatial plant's step allocated");
    assert!(sim.qd.norm() > 0.0, "the arm moved");
}
