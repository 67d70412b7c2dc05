//! SPEC section 10: lockstep `wrap`, three processes, 14 000 cycles; target at least
//! 100x faster than real time. Measures the whole run: spawning plant and controller,
//! waiting for them, cycling, stopping them and cleaning up.
//!
//! `cargo build --release && cargo bench -p benches --bench lockstep`
//! (the bench starts the release `plant` and `controller` binaries).

use arm_model::scenario::Scenario;
use criterion::{criterion_group, criterion_main, Criterion};
use std::path::PathBuf;
use supervisor::stack::{self, StackOptions};
use transport::args::CycleMode;

fn release_dir() -> PathBuf {
    // target/release/deps/lockstep-<hash> -> target/release
    let exe = std::env::current_exe().expect("own path");
    let dir = exe.parent().and_then(|d| d.parent()).expect("target/release").to_path_buf();
    for peer in ["plant", "controller"] {
        assert!(
            dir.join(peer).exists(),
            "{} missing: run `cargo build --release` first",
            dir.join(peer).display()
        );
    }
    dir
}

fn lockstep_wrap(c: &mut Criterion) {
    let (text, file) = Scenario::resolve_source("wrap").expect("built-in");
    let scenario = Scenario::from_toml(&text, &file).expect("valid");
    let tmp = std::env::temp_dir().join(format!("ccs-bench-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("temp dir");
    let scenario_file = tmp.join("wrap.toml");
    std::fs::write(&scenario_file, text).expect("scenario file");
    let opts = StackOptions {
        wait: transport::args::WaitMode::default(),
        mode: CycleMode::Lockstep,
        cores: None,
        scenario_file,
        interrupt: supervisor::signals::Interrupt::manual(),
        record: supervisor::record::RecordTo::Nowhere,
        progress: false,
        bin_dir: Some(release_dir()),
        driver: stack::Driver::Sim,
        run_id: None,
        trace_cycles: false,
    };
    let mut group = c.benchmark_group("lockstep_three_processes");
    group.sample_size(10);
    group.bench_function("wrap_14000_cycles", |b| {
        b.iter(|| {
            let run = stack::run(&scenario, &opts).expect("runs");
            assert_eq!(run.recorded.stats.cycles, 14_000);
            run
        })
    });
    group.finish();
    let _ = std::fs::remove_dir_all(&tmp);
}

criterion_group!(benches, lockstep_wrap);
criterion_main!(benches);
