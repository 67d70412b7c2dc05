//! Lockstep `wrap`, three processes, 14 000 cycles, the whole run from spawn to exit,
//! pictures included; target at least 100x faster than real time (140 ms;
//! docs/architecture.md, "Performance targets"). Each sample is one
//! `supervisor start wrap --mode lockstep` through the same library function the binary
//! calls: spawning plant and controller, waiting for them, cycling, stopping them,
//! cleaning up, and writing `trajectory.csv`, `summary.json`, the latency histograms,
//! the SVG pictures and `index.html` into a fresh results directory.
//!
//! `cargo build --release && cargo bench -p benches --bench lockstep`
//! (the bench starts the release `plant` and `controller` binaries).

use criterion::{criterion_group, criterion_main, Criterion};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use supervisor::stack::Driver;
use supervisor::start::{self, Mode, StartOptions};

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
    let tmp = std::env::temp_dir().join(format!("ccs-bench-lockstep-{}", std::process::id()));
    let mut opts = StartOptions {
        mode: Mode::Lockstep,
        wait: transport::args::WaitMode::default(),
        cores: None,
        driver: Driver::Sim,
        run: None,
        out: None,
        interrupt: transport::signals::Interrupt::manual(),
        progress: false,
        notes_to_stderr: false,
        bin_dir: Some(release_dir()),
        live: None,
        max_missed: None,
        probe: false,
    };
    let mut last_notes = Vec::new();
    let mut group = c.benchmark_group("lockstep_three_processes");
    group.sample_size(10);
    group.bench_function("wrap_14000_cycles_with_pictures", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for i in 0..iters {
                // A fresh results directory each run, removed outside the timing.
                let dir = tmp.join(format!("run-{i}"));
                opts.out = Some(dir.clone());
                let t = Instant::now();
                let started = start::run("wrap", &opts).expect("runs");
                total += t.elapsed();
                assert!(
                    started.summary.completed && started.summary.cycles == 14_000,
                    "{:?}",
                    started.summary
                );
                assert!(dir.join("index.html").exists() && dir.join("configurations.svg").exists());
                last_notes = started.notes;
                let _ = std::fs::remove_dir_all(&dir);
            }
            total
        })
    });
    group.finish();
    let _ = std::fs::remove_dir_all(&tmp);
    // Where the time of the last run went: its cycling alone.
    for note in last_notes.iter().filter(|n| n.contains("cycles in")) {
        eprintln!("last run: {note}");
    }
}

criterion_group!(benches, lockstep_wrap);
criterion_main!(benches);
