//! The plant's cycle allocates nothing: a counting global allocator watches one RK4
//! step and the watchdog's decision, with good, missing and bad torques.

use arm_model::scenario::Scenario;
use arm_model::Joints;
use plant::watchdog::{Incoming, Watchdog};
use plant::{ArmDynamics, Simulator};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Counts the allocations of the calling thread only: tests run in parallel threads.
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn the_counter_sees_an_allocation() {
    let before = allocations();
    let v: Vec<u64> = std::hint::black_box(Vec::with_capacity(16));
    assert!(allocations() > before, "the counting allocator counts nothing");
    drop(v);
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
