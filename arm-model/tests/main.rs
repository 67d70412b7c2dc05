//! The arm model's integration tests, one binary: each file of `tests/` is a module here
//! (a test is `scenario_files::every_shipped_scenario_loads_and_describes_four_links`).

mod constraint_files;
mod scenario_files;
mod scenario_limits;
mod spatial_scenario_files;
