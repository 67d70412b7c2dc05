//! `soak`: realtime and lockstep runs back to back, each with one fault injected at a
//! random point, checked against what docs/architecture.md, "Faults and bad input",
//! promises.
//!
//! `cargo build --release && cargo run --release -p benches --bin soak -- --minutes N
//! [--seed S] [--out DIR] [--fault NAME] [--mode realtime|lockstep] [--list-faults]`
//!
//! It drives the real binaries as a user would (`supervisor start FILE --run ID`, found
//! beside this executable), on a shortened copy of the shipped `wrap` (lockstep runs
//! that get a signal use a long `rectangle` instead: lockstep `wrap` is over in well
//! under the 0.3-2.5 s the signal waits). After each run it checks that the run ended
//! in time, named the fault, exited non-zero with `completed` false, left well-formed
//! rows on disk, and left no process and no shared memory behind. Everything it waits
//! for is bounded; whatever is left at the end of a case is killed and is a failure.
//! It prints a table, writes `DIR/soak.json`, and exits non-zero if any case failed.
//! Directories of failed cases are kept under `DIR/cases/`.

mod case;
mod checks;
mod faults;
mod procs;
mod signalled;

use case::*;
use checks::*;
use faults::*;
use procs::*;
use signalled::*;

use anyhow::{bail, Context, Result};
use clap::Parser;
use recording::results::Summary;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    about = "Soak: runs with faults injected at random cycles, checked against docs/architecture.md, \"Faults and bad input\""
)]
struct Cli {
    /// Wall-time budget; a case started before it runs out is finished.
    #[arg(long, default_value_t = 2.0)]
    minutes: f64,
    /// PRNG seed (default: from the clock; printed either way).
    #[arg(long)]
    seed: Option<u64>,
    /// Where soak.json and the directories of failed cases go.
    #[arg(long, default_value = "runs/soak")]
    out: PathBuf,
    /// Only this fault, repeatedly (see --list-faults).
    #[arg(long)]
    fault: Option<String>,
    /// Only this mode: realtime or lockstep.
    #[arg(long)]
    mode: Option<String>,
    /// List the faults and exit.
    #[arg(long)]
    list_faults: bool,
}

// --- Bounds: nothing the soak waits for is unbounded ---------------------------------

/// Realtime runs may first wait for the machine-wide realtime lock.
const CHILDREN_UP_REALTIME: Duration = Duration::from_secs(180);
const CHILDREN_UP_LOCKSTEP: Duration = Duration::from_secs(30);
/// After a peer is signalled: 1 s to notice plus the supervisor's braking cap
/// (`MAX_BRAKING_S`, 10 s) plus writing results; past this the run is hung.
const EXIT_AFTER_SIGNAL: Duration = Duration::from_secs(20);
/// "Within a few seconds": orphaned plant and controller brake and exit.
const ORPHANS_EXIT: Duration = Duration::from_secs(5);
/// A stopped supervisor, continued, ends on its own.
const EXIT_AFTER_CONT: Duration = Duration::from_secs(5);
const REPORT_LIMIT: Duration = Duration::from_secs(60);
/// Processes of a run must be gone this long after it ended.
const LEFTOVER_GRACE: Duration = Duration::from_secs(2);
/// docs/architecture.md, "Faults and bad input": a fault ends the run within 1 s of
/// being detectable (plus braking).
const END_SLACK_S: f64 = 1.0;
/// Rows of a killed supervisor: lost at most up to its last flush, plus this.
const ROW_SLACK_S: f64 = 0.3;
const POLL: Duration = Duration::from_millis(5);
const CSV_POLL: Duration = Duration::from_millis(10);

/// The scenarios' period (both shipped scenarios use 1 ms).
const PERIOD_S: f64 = 1e-3;
const WRAP_S: f64 = 4.0;
const RECTANGLE_S: f64 = 600.0;
const INJECT_CYCLES: std::ops::Range<u64> = 300..3000;
const SIGNAL_DELAY_S: (f64, f64) = (0.3, 2.5);

// --- Faults ------------------------------------------------------------------------

/// A shipped scenario with its duration changed.
fn shortened(name: &str, duration_s: f64) -> Result<String> {
    let (text, _) = arm_model::scenario::Scenario::resolve_source(name)?;
    let start = text.find("duration_s = ").with_context(|| format!("{name}: no duration_s line"))?;
    let end = start + text[start..].find('\n').unwrap_or(text.len() - start);
    Ok(format!("{}duration_s = {duration_s:?}{}", &text[..start], &text[end..]))
}

fn main() -> Result<ExitCode> {
    let cli = Cli::parse();
    if cli.list_faults {
        for f in FAULTS {
            println!("{:<18} {}", f.name(), f.about());
        }
        return Ok(ExitCode::SUCCESS);
    }
    let (only_fault, only_mode) = chosen(&cli)?;
    let seed = cli.seed.unwrap_or_else(|| {
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(1, |d| d.as_nanos() as u64)
    });
    println!("soak: seed {seed} (rerun with --seed {seed}), {} min", cli.minutes);
    let mut rng = Rng(seed);
    let tmp = tempfile::tempdir().context("creating a temporary directory")?;
    let setup = prepare(&cli, tmp.path())?;

    let budget = Duration::from_secs_f64(cli.minutes.max(0.0) * 60.0);
    let began = Instant::now();
    let mut cases: Vec<Case> = Vec::new();
    // Killed supervisors' runs, whose shared memory the next start must clean.
    let mut pending: Vec<usize> = Vec::new();
    while began.elapsed() < budget {
        let index = cases.len();
        let fault = only_fault.unwrap_or_else(|| FAULTS[rng.below(FAULTS.len() as u64) as usize]);
        // Back to back: realtime, lockstep, realtime, ...
        let mode = only_mode.unwrap_or(if index.is_multiple_of(2) { Mode::Realtime } else { Mode::Lockstep });
        let case = run_case(&setup, index, fault, mode, &mut rng);
        let said = std::fs::read_to_string(case.dir.join("stderr.txt")).unwrap_or_default();
        check_pending(&mut cases, &mut pending, &format!("after case {index}'s start"), &said);
        print_case(&case);
        if fault == Fault::KillSupervisor {
            pending.push(index);
        }
        cases.push(case);
    }
    if !pending.is_empty() {
        clean_up(&setup, tmp.path(), &mut cases, &mut pending)?;
    }
    for case in &cases {
        if case.passed() {
            // Passed: nothing to look at; failures keep their files.
            let _ = std::fs::remove_dir_all(&case.dir);
        }
    }
    let table = table(&cases);
    print_table(&table, &cases);
    write_report(&cli, seed, began.elapsed(), &cases, table)?;
    let failed = cases.iter().any(|c| !c.passed());
    Ok(if failed || cases.is_empty() { ExitCode::FAILURE } else { ExitCode::SUCCESS })
}

/// The fault and the mode the user asked for only, if any.
fn chosen(cli: &Cli) -> Result<(Option<Fault>, Option<Mode>)> {
    let only_fault = match &cli.fault {
        Some(n) => Some(
            FAULTS
                .into_iter()
                .find(|f| f.name() == n)
                .with_context(|| format!("no fault `{n}` (see --list-faults)"))?,
        ),
        None => None,
    };
    let only_mode = match cli.mode.as_deref() {
        None => None,
        Some("realtime") => Some(Mode::Realtime),
        Some("lockstep") => Some(Mode::Lockstep),
        Some(m) => bail!("--mode {m}: realtime or lockstep"),
    };
    Ok((only_fault, only_mode))
}

/// The binaries beside the soak's own, the shortened scenarios in `tmp`, and an empty
/// directory for the cases.
fn prepare(cli: &Cli, tmp: &Path) -> Result<Setup> {
    let bin =
        std::env::current_exe()?.parent().context("no directory of the soak's executable")?.to_path_buf();
    for peer in ["supervisor", "plant", "controller"] {
        if !bin.join(peer).exists() {
            bail!("{peer} is not built in {}: run `cargo build --release` first", bin.display());
        }
    }
    let wrap = tmp.join("wrap-soak.toml");
    std::fs::write(&wrap, shortened("wrap", WRAP_S)?).context("writing the wrap scenario")?;
    let rectangle = tmp.join("rectangle-soak.toml");
    std::fs::write(&rectangle, shortened("rectangle", RECTANGLE_S)?)
        .context("writing the rectangle scenario")?;
    let cases_dir = cli.out.join("cases");
    // Old cases of an earlier soak would be mistaken for this one's.
    if cases_dir.exists() {
        std::fs::remove_dir_all(&cases_dir).with_context(|| format!("removing {}", cases_dir.display()))?;
    }
    std::fs::create_dir_all(&cases_dir).with_context(|| format!("creating {}", cases_dir.display()))?;
    Ok(Setup { supervisor: bin.join("supervisor"), wrap, rectangle, cases_dir })
}

/// One more start, only to clean the dead runs of killed supervisors, then their check.
fn clean_up(setup: &Setup, tmp: &Path, cases: &mut [Case], pending: &mut Vec<usize>) -> Result<()> {
    let dir = setup.cases_dir.join("cleanup");
    let log = setup.cases_dir.join("cleanup.txt");
    let cleanup = tmp.join("wrap-cleanup.toml");
    std::fs::write(&cleanup, shortened("wrap", 0.2)?).context("writing the clean-up scenario")?;
    let r = run_bounded(
        Command::new(&setup.supervisor)
            .arg("start")
            .arg(&cleanup)
            .args(["--mode", "lockstep", "--out"])
            .arg(&dir),
        Duration::from_secs(60),
        &log,
    );
    let said = std::fs::read_to_string(&log).unwrap_or_default();
    let note = format!("after a clean-up start ({})", r.map_or_else(|e| format!("{e:#}"), describe));
    check_pending(cases, pending, &note, &said);
    Ok(())
}

/// `soak.json`: the seed, the budget, every case, the table, the failures.
fn write_report(cli: &Cli, seed: u64, wall: Duration, cases: &[Case], table: Vec<Value>) -> Result<()> {
    let report = json!({
        "seed": seed,
        "minutes": cli.minutes,
        "wall_s": wall.as_secs_f64(),
        "cases": cases.iter().map(Case::to_json).collect::<Vec<_>>(),
        "table": table,
        "failed": cases.iter().filter(|c| !c.passed()).count(),
    });
    let path = cli.out.join("soak.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", path.display()))?;
    println!("soak: wrote {}", path.display());
    Ok(())
}

/// The shared memory of killed supervisors' runs, once another start has run.
/// `said`: that start's stderr, which names the dead runs it cleaned.
fn check_pending(cases: &mut [Case], pending: &mut Vec<usize>, when: &str, said: &str) {
    for i in pending.drain(..) {
        let Some(case) = cases.get_mut(i) else { continue };
        let files = transport::domain::shm_files_of(&case.run_id);
        let named = said.lines().any(|l| l.contains("dead run") && l.contains(&case.run_id));
        let how =
            if named { "it said it removed this run's shared memory" } else { "it named no such clean-up" };
        case.check(
            "no shared memory left",
            files.is_empty(),
            format!("{} {when} ({how})", shm_detail(&files)),
        );
        if !case.passed() {
            println!(
                "  case {i} ({} {}) now FAILS: {}",
                case.fault.name(),
                case.mode.as_str(),
                shm_detail(&files)
            );
        }
    }
}

fn print_case(c: &Case) {
    let verdict = if c.passed() { "PASS" } else { "FAIL" };
    println!(
        "case {:>3} {:<18} {:<8} {:<16} {verdict}  fault->end {}  exit: {}  reason: {}",
        c.index,
        c.fault.name(),
        c.mode.as_str(),
        c.param,
        c.fault_to_end_s.map_or("-".into(), |t| format!("{t:.3} s")),
        c.exit,
        c.abort_reason.as_deref().unwrap_or("-"),
    );
    for f in c.failures() {
        println!("      {f}");
    }
}

fn table(cases: &[Case]) -> Vec<Value> {
    let mut groups: BTreeMap<(Fault, Mode), Vec<&Case>> = BTreeMap::new();
    for c in cases {
        groups.entry((c.fault, c.mode)).or_default().push(c);
    }
    groups
        .into_iter()
        .map(|((fault, mode), cs)| {
            let mut times: Vec<f64> = cs.iter().filter_map(|c| c.fault_to_end_s).collect();
            times.sort_by(f64::total_cmp);
            let median = (!times.is_empty()).then(|| {
                let m = times.len() / 2;
                if times.len() % 2 == 1 {
                    times[m]
                } else {
                    (times[m - 1] + times[m]) / 2.0
                }
            });
            json!({
                "fault": fault.name(),
                "mode": mode.as_str(),
                "runs": cs.len(),
                "passed": cs.iter().filter(|c| c.passed()).count(),
                "fault_to_end_median_s": median,
                "fault_to_end_max_s": times.last(),
            })
        })
        .collect()
}

fn print_table(table: &[Value], cases: &[Case]) {
    let s = |v: &Value| v.as_f64().map_or("-".to_string(), |t| format!("{t:.3}"));
    println!();
    println!(
        "{:<18} {:<8} {:>4} {:>6} {:>12} {:>9}",
        "fault", "mode", "runs", "passed", "median end s", "max end s"
    );
    for row in table {
        println!(
            "{:<18} {:<8} {:>4} {:>6} {:>12} {:>9}",
            row["fault"].as_str().unwrap_or(""),
            row["mode"].as_str().unwrap_or(""),
            row["runs"],
            row["passed"],
            s(&row["fault_to_end_median_s"]),
            s(&row["fault_to_end_max_s"]),
        );
    }
    let failed: Vec<&Case> = cases.iter().filter(|c| !c.passed()).collect();
    println!("\n{} of {} cases passed", cases.len() - failed.len(), cases.len());
    for c in failed {
        println!(
            "FAIL case {} {} {} ({}, run {}):",
            c.index,
            c.fault.name(),
            c.mode.as_str(),
            c.param,
            c.run_id
        );
        for f in c.failures() {
            println!("    {f}");
        }
        for note in &c.notes {
            println!("    note: {note}");
        }
    }
}
