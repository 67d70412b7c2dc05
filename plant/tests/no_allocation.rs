//! The plant's cycle allocates nothing: a counting global allocator watches the
//! driver's whole cycle (the state built, the watchdog's decision, one RK4 step) with
//! good, missing and bad torques, and the spatial arm's step.

use arm_model::scenario::Scenario;
use arm_model::Joints;
use ipc_types::JointTorque;
use plant::driver::{Arm, Begin, Driver, Woke};
use plant::Simulator;

use crate::counting_alloc::allocations;

#[test]
fn a_plant_cycle_allocates_nothing() {
    let s = Scenario::resolve("wrap").unwrap();
    let mut driver = Driver::new(Arm::<4, _>::planar(&s), true, 0);
    driver.start(ipc_types::RunTerms { max_missed: 20, period_ns: ipc_types::contract::PERIOD_NS });
    let torque = |k: u64, tau: [f64; 4]| {
        let mut t = JointTorque { seq: k, links: 4, ..Default::default() };
        t.tau[..4].copy_from_slice(&tau);
        t
    };
    let before = allocations();
    for k in 0..1000 {
        let woke = Woke {
            k,
            woke_ns: k * 1_000_000,
            due_ns: k * 1_000_000,
            command: None,
            parent_gone: false,
            silent_ns: None,
        };
        assert_eq!(driver.begin(&woke), Begin::Publish);
        let t = match k % 5 {
            0 => None,
            1 => Some(torque(k, [f64::NAN, 0.0, 0.0, 0.0])),
            _ => Some(torque(k, [20.0, -10.0, 5.0, 1.0])),
        };
        driver.end(k, t.as_ref(), k * 1_000_000 + 500_000).unwrap();
    }
    assert_eq!(allocations() - before, 0, "the plant's cycle allocated");
    assert!(driver.state().qd[..4].iter().any(|w| *w != 0.0), "the arm moved");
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
