//! The control step allocates nothing: a counting global allocator watches it.

use arm_model::obstacle::Obstacle;
use arm_model::scenario::Scenario;
use arm_model::{Joints, Vec2};
use controller::obstacle_feed::{ObstacleFeed, ObstacleList};
use controller::ConfigurationController;

#[path = "../../testing/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

#[test]
fn a_control_step_with_two_active_constraints_allocates_nothing() {
    let scenario = Scenario::resolve("wrap").unwrap();
    let mut ctl = ConfigurationController::<4>::from_scenario(&scenario);
    // Straight arm with disks over links 2 and 3: two constraints active.
    let q = Joints::<4>::new(0.0, 0.0, 0.0, 0.0);
    let qd = Joints::<4>::new(0.1, -0.2, 0.3, 0.1);
    let obstacles =
        [Obstacle::disk(Vec2::new(1.5, 0.5), 0.2, 0.6), Obstacle::disk(Vec2::new(2.5, -0.5), 0.2, 0.6)];
    let before = allocations();
    let mut active = 0;
    for k in 0..1000 {
        active = ctl.step(k as f64 * 1e-3, &q, &qd, &obstacles).active;
    }
    let after = allocations();
    assert_eq!(active, 2);
    assert_eq!(after - before, 0, "the control step allocated");
}

/// The rest of the controller's cycle without IPC: an obstacle set off the wire into the
/// feed, the set for the state's cycle out of it, extrapolated in realtime.
#[test]
fn taking_obstacle_sets_allocates_nothing() {
    let obstacles =
        [Obstacle::disk(Vec2::new(1.5, 0.5), 0.2, 0.6), Obstacle::disk(Vec2::new(2.5, -0.5), 0.2, 0.6)];
    let mut feed = ObstacleFeed::default();
    let mut list = ObstacleList::new();
    // Fill every slot once first: the feed's slots are made on first use.
    for k in 0..controller::obstacle_feed::FEED_DEPTH as u64 {
        feed.insert(k, k as f64 * 1e-3, &obstacles);
    }
    let before = allocations();
    for k in 0..1000u64 {
        let wire = transport::convert::set_to_wire(k, k as f64 * 1e-3, &obstacles);
        transport::convert::set_from_wire(&wire, &mut list).unwrap();
        feed.insert(wire.seq, wire.sim_time_s, &list);
        assert!(feed.exact(k).is_some());
        assert!(feed.newest_at(k as f64 * 1e-3, &mut list));
    }
    assert_eq!(allocations() - before, 0, "taking obstacle sets allocated");
}
