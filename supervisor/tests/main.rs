//! The supervisor's integration tests, one binary: each file of `tests/` is a module
//! here (a test is `stack::a_short_realtime_run_completes_with_latency_data`), and the
//! helpers are declared once for all of them. Linking one binary instead of one per
//! file is most of what building the tests costs. `drivers/main.rs` is a binary of its own
//! (see Cargo.toml).

mod common;
#[path = "common/python.rs"]
mod python;
#[path = "../../testing/rng.rs"]
mod rng;

mod avoidance_off;
mod constraints;
mod doctor;
mod golden;
mod in_process;
mod live;
mod mcap;
mod obstacle_input;
mod paths;
mod pictures;
mod records;
mod replay;
mod scenario_fuzz;
mod spatial_scenarios;
mod spatial_stack;
mod stack;
mod tolerance;
mod torque_guard;
mod untrusted;
