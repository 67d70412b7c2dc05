//! The speed targets of docs/architecture.md, "Performance targets": one controller step
//! (4 links, 2 active constraints; target median <= 1 us), one plant step, and a whole
//! in-process `wrap` run (as a multiple of real time: 14 s of simulated time divided by
//! the measured time); and one controller step of a spatial arm (the Panda, 7 joints, 4
//! active constraints; target median <= 2 us) and its plant step (RK4 over Newton-Euler
//! with gravity, compensated).
//!
//! `cargo bench -p benches --bench control_loop`

use arm_model::scenario::Scenario;
use arm_model::Joints;
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use plant::{ArmDynamics, Simulator};

fn controller_step(c: &mut Criterion) {
    let (mut ctl, q, qd, obstacles) = benches::two_constraint_case();
    let mut t = 0.0;
    c.bench_function("controller_step_4_links_2_active", |b| {
        b.iter(|| {
            t += 1e-3;
            black_box(ctl.step(black_box(t), black_box(&q), black_box(&qd), black_box(&obstacles)))
        })
    });
}

fn spatial_controller_step(c: &mut Criterion) {
    let (mut ctl, q, qd, obstacles) = benches::four_constraint_case();
    let mut t = 0.0;
    c.bench_function("controller_step_7_joints_4_active", |b| {
        b.iter(|| {
            t += 1e-3;
            black_box(ctl.step(black_box(t), black_box(&q), black_box(&qd), black_box(&obstacles)))
        })
    });
}

fn plant_step(c: &mut Criterion) {
    let s = Scenario::resolve("wrap").expect("built-in scenario");
    let mut sim = Simulator::at_rest(
        ArmDynamics::<4>::from_scenario(&s),
        Joints::<4>::from_column_slice(&s.arm.theta0),
    );
    let tau = Joints::<4>::new(20.0, -10.0, 5.0, 1.0);
    c.bench_function("plant_step_4_links_rk4", |b| b.iter(|| sim.step(black_box(&tau), 1e-3)));
}

fn spatial_plant_step(c: &mut Criterion) {
    let s = arm_model::spatial_scenario::SpatialScenario::resolve("panda-wrap").expect("built-in scenario");
    let friction: [f64; 7] = s.arm.friction_nms.clone().try_into().expect("7 joints");
    let dynamics = plant::SpatialDynamics::<7>::from_urdf(&s.model, friction, s.gravity()).expect("7 joints");
    let mut sim = Simulator::at_rest(dynamics, s.theta0::<7>());
    let tau = Joints::<7>::from([2.0, -1.0, 0.5, 1.0, 0.2, -0.1, 0.05]);
    c.bench_function("plant_step_7_joints_rk4_gravity", |b| {
        b.iter(|| {
            // The driver's gravity compensation is part of its step.
            let applied = black_box(tau) + sim.arm.gravity_torque(&sim.q);
            sim.step(&applied, 1e-3)
        })
    });
}

fn wrap_in_process(c: &mut Criterion) {
    let s = Scenario::resolve("wrap").expect("built-in scenario");
    let mut group = c.benchmark_group("wrap_in_process");
    group.sample_size(10);
    group.bench_function("14000_cycles", |b| {
        b.iter(|| {
            supervisor::in_process::run(
                black_box(&s),
                &recording::record::RecordTo::Nowhere,
                &transport::signals::Interrupt::manual(),
                None,
            )
            .expect("runs")
        })
    });
    group.finish();
}

criterion_group!(
    benches,
    controller_step,
    spatial_controller_step,
    plant_step,
    spatial_plant_step,
    wrap_in_process
);
criterion_main!(benches);
