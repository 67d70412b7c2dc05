//! The controller's cycle allocates nothing: a counting global allocator watches the
//! obstacle feed and the whole cycle of `controller::cycle::Controlling`. (The step on
//! the benchmarked cases is watched in `benches/tests/no_allocation.rs`.)

use arm_model::nalgebra::Vector3;
use arm_model::obstacle::Obstacle;
use arm_model::Vec2;
use controller::obstacle_feed::{ObstacleFeed, ObstacleList};

use crate::counting_alloc::allocations;

/// The rest of the controller's cycle without IPC: an obstacle set off the wire into the
/// feed, the set for the state's cycle out of it, extrapolated in realtime.
#[test]
fn taking_obstacle_sets_allocates_nothing() {
    let obstacles =
        [Obstacle::disk(Vec2::new(1.5, 0.5), 0.2, 0.6), Obstacle::disk(Vec2::new(2.5, -0.5), 0.2, 0.6)];
    assert_eq!(cycle_allocations(&obstacles), 0, "taking planar obstacle sets allocated");
}

/// The same for a spatial arm's sets: spheres and boxes in 3-D.
#[test]
fn taking_spatial_obstacle_sets_allocates_nothing() {
    let obstacles = [
        Obstacle::sphere(Vector3::new(0.4, 0.1, 0.6), 0.05, 0.2),
        Obstacle::cuboid(Vector3::new(0.3, -0.2, 0.0), Vector3::new(0.1, 0.1, 0.4), 0.05),
    ];
    assert_eq!(cycle_allocations(&obstacles), 0, "taking spatial obstacle sets allocated");
}

/// Allocations made by 1000 cycles of taking `obstacles` off the wire into the feed.
fn cycle_allocations<const D: usize>(obstacles: &[Obstacle<D>]) -> usize {
    let mut feed = ObstacleFeed::<D>::default();
    let mut list = ObstacleList::<D>::new();
    // Fill every slot once first: the feed's slots are made on first use.
    for k in 0..controller::obstacle_feed::FEED_DEPTH as u64 {
        feed.insert(k, k as f64 * 1e-3, obstacles);
    }
    let before = allocations();
    for k in 0..1000u64 {
        let wire = transport::convert::set_to_wire(k, k as f64 * 1e-3, obstacles);
        transport::convert::set_from_wire(&wire, &mut list).unwrap();
        feed.insert(wire.seq, wire.sim_time_s, &list);
        assert!(feed.exact(k).is_some());
        assert!(feed.newest_at(k as f64 * 1e-3, &mut list));
    }
    allocations() - before
}

/// The controller's whole cycle as its loop runs it, the law included: a set off the
/// wire, the state answered with the law's torque, the status that says so.
#[test]
fn a_whole_controller_cycle_allocates_nothing() {
    use arm_model::scenario::Scenario;
    use controller::cycle::Controlling;
    use ipc_types::{DriverStatus, JointState};
    let s = Scenario::resolve("wrap").unwrap();
    let ctl = controller::ConfigurationController::<4>::from_scenario(&s);
    let mut c = Controlling::new(ctl, s.period_s, s.arm.brake_damping_nms, s.arm.torque_limit_nm, true, 0);
    let mut list = ObstacleList::<2>::new();
    let mut state = JointState { links: 4, status: DriverStatus::Running.wire(), ..Default::default() };
    state.q[..4].copy_from_slice(&s.arm.theta0);
    let mut cycle = |k: u64| {
        let t = k as f64 * s.period_s;
        s.obstacles_at(t, &mut list);
        c.obstacle_set(&transport::convert::set_to_wire(k, t, &list));
        (state.seq, state.sim_time_s) = (k, t);
        let torque = c.answer(&state, None, 0, None).expect("its set came");
        c.answered(&state, true, &torque);
    };
    // The first cycles make the feed's slots; the next thousand must find them made.
    for k in 0..controller::obstacle_feed::FEED_DEPTH as u64 {
        cycle(k);
    }
    let before = allocations();
    for k in 0..1000 {
        cycle(controller::obstacle_feed::FEED_DEPTH as u64 + k);
    }
    assert_eq!(allocations() - before, 0, "the controller's cycle allocated");
}
