//! The benches' integration tests, one binary: each file of `tests/` is a module here (a
//! test is `no_allocation::...`), and the helpers are declared once for all of them.
//!
//! The counting global allocator that `no_allocation.rs` reads serves every test of the
//! binary; it counts the calling thread's allocations only, so a test running beside
//! another in a thread of its own adds nothing to the other's count.

#[path = "../../testing/counting_alloc.rs"]
mod counting_alloc;

mod latency_report;
mod no_allocation;
