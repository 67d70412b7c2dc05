//! The control step allocates nothing: a counting global allocator watches it.

use arm_model::obstacle::Obstacle;
use arm_model::scenario::Scenario;
use arm_model::{Joints, Vec2};
use controller::ConfigurationController;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_control_step_with_two_active_constraints_allocates_nothing() {
    let scenario = Scenario::resolve("wrap").unwrap();
    let mut ctl = ConfigurationController::<4>::from_scenario(&scenario);
    // Straight arm with disks over links 2 and 3: two constraints active.
    let q = Joints::<4>::new(0.0, 0.0, 0.0, 0.0);
    let qd = Joints::<4>::new(0.1, -0.2, 0.3, 0.1);
    let obstacles =
        [Obstacle::disk(Vec2::new(1.5, 0.5), 0.2, 0.6), Obstacle::disk(Vec2::new(2.5, -0.5), 0.2, 0.6)];
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let mut active = 0;
    for k in 0..1000 {
        active = ctl.step(k as f64 * 1e-3, &q, &qd, &obstacles).active;
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(active, 2);
    assert_eq!(after - before, 0, "the control step allocated");
}
