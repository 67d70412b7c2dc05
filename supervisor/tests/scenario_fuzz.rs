//! A bounded, deterministic fuzz of the scenario parsers inside `cargo test` (the
//! open-ended one is `fuzz/`, on nightly). From every shipped scenario, planar and
//! spatial, and from the shipped URDF, it makes thousands of variants, by random byte
//! mutations and by putting extreme values in place of each number in turn, and checks
//! for each what docs/architecture.md, "Faults and bad input", promises:
//! - `Scenario::from_toml` and `SpatialScenario::from_toml` (with its URDF) never panic;
//! - a variant it accepts runs the closed loop (plant, controller, watchdog, the
//!   supervisor's constraint geometry, wired as in-process mode does) for a bounded
//!   number of cycles without a panic, applying only finite torques within the limit;
//! - nothing hangs: a watcher thread fails the test, naming the case, if one case or
//!   the whole run takes too long.

use arm_model::builtin::{builtin_names, builtin_spatial_names};
use arm_model::constraints::{active_count, link_obstacle_pairs, min_clearance, Pairs};
use arm_model::kinematics::Pose;
use arm_model::obstacle::ObstacleList;
use arm_model::scenario::Scenario;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::{with_links, Joints};
use controller::ConfigurationController;
use plant::watchdog::{Incoming, Watchdog};
use plant::{ArmDynamics, Simulator};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Random byte-mutation cases per source file.
const BYTE_CASES_PER_FILE: usize = 400;
/// Cycles of closed loop for every accepted variant.
const LOOP_CYCLES: u64 = 100;
/// For a spatial one: its step costs some ten planar ones.
const SPATIAL_LOOP_CYCLES: u64 = 20;
/// No single case may take this long: far above the ~1 ms a case takes, so only a hang
/// (or a pathologically slow path) trips it, even on a loaded machine.
const CASE_LIMIT: Duration = Duration::from_secs(5);

/// What replaces a number in the structured mutations.
const EXTREMES: &[&str] = &[
    "0",
    "-0.0",
    "-1",
    "1e-300",
    "5e-324",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "nan",
    "inf",
    "-inf",
    "9223372036854775807",
    "-9223372036854775808",
    "99999999999999999999999",
];

/// What replaces a number of the URDF.
const URDF_EXTREMES: &[&str] = &["0", "-1", "5e-324", "1e308", "nan", "inf", "-inf"];

/// Bytes that matter to TOML and to numbers, for the random mutations.
const INTERESTING: &[u8] = b"0123456789.eE+-_[]{}=,\"'#\n inftyna\xff\x00";

use crate::rng::Rng;

const PANDA_URDF: &str = include_str!("../../scenarios/arms/panda.urdf");
const PANDA_WRAP: &str = include_str!("../../scenarios/panda-wrap.toml");

/// What a source's variants are read as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Planar,
    /// A spatial scenario, its URDF the shipped Panda.
    Spatial,
    /// The Panda's URDF, named by panda-wrap.
    Urdf,
}

/// Every shipped scenario, the abort fixture and the shipped URDF, as (name, kind, text).
fn sources() -> Vec<(String, Kind, String)> {
    let mut out: Vec<(String, Kind, String)> = builtin_names()
        .into_iter()
        .map(|n| {
            let (text, _) = Scenario::resolve_source(n).expect("built-in scenario");
            (n.to_string(), Kind::Planar, text)
        })
        .collect();
    out.push(("three-at-once".into(), Kind::Planar, include_str!("fixtures/three-at-once.toml").to_string()));
    for n in builtin_spatial_names() {
        let (text, _) = Scenario::resolve_source(n).expect("built-in spatial scenario");
        out.push((n.to_string(), Kind::Spatial, text));
    }
    out.push(("arms/panda.urdf".into(), Kind::Urdf, PANDA_URDF.to_string()));
    out
}

/// Byte ranges of the numbers inside a URDF's attribute values (`xyz="0 0 0.333"`).
fn urdf_numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let (mut i, mut quoted) = (0, false);
    while i < b.len() {
        if b[i] == b'"' {
            quoted = !quoted;
        } else if quoted
            && (b[i].is_ascii_digit() || b[i] == b'-')
            && (i == 0 || matches!(b[i - 1], b'"' | b' '))
        {
            let start = i;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || matches!(b[i], b'.' | b'-' | b'+')) {
                i += 1;
            }
            out.push((start, i));
            continue;
        }
        i += 1;
    }
    out
}

/// Byte ranges of the numeric literals that are values (outside strings, comments and
/// key names): a digit, sign, `inf` or `nan` that starts a token after `=`, `[`, `,`,
/// `{` or blanks.
fn numeric_values(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let (mut i, mut in_string, mut in_comment) = (0, false, false);
    let is_num = |c: u8| c.is_ascii_alphanumeric() || matches!(c, b'.' | b'+' | b'-' | b'_');
    while i < b.len() {
        let c = b[i];
        if in_comment {
            in_comment = c != b'\n';
        } else if in_string {
            in_string = c != b'"';
        } else if c == b'#' {
            in_comment = true;
        } else if c == b'"' {
            in_string = true;
        } else if is_num(c) {
            let start = i;
            while i < b.len() && is_num(b[i]) {
                i += 1;
            }
            let before = b[..start].iter().rev().find(|c| **c != b' ');
            let token = &text[start..i];
            let numeric = token.starts_with(|c: char| c.is_ascii_digit() || c == '-' || c == '+')
                || token == "inf"
                || token == "nan";
            if numeric && matches!(before, Some(b'=' | b'[' | b',' | b'{')) {
                out.push((start, i));
            }
            continue;
        }
        i += 1;
    }
    out
}

/// One to four random edits: flip a bit, overwrite or insert an interesting byte,
/// delete a short range, or duplicate one.
fn mutate_bytes(text: &str, rng: &mut Rng) -> Vec<u8> {
    let mut b = text.as_bytes().to_vec();
    for _ in 0..1 + rng.below(4) {
        if b.is_empty() {
            break;
        }
        let at = rng.below(b.len());
        match rng.below(5) {
            0 => b[at] ^= 1 << rng.below(8),
            1 => b[at] = INTERESTING[rng.below(INTERESTING.len())],
            2 => b.insert(at, INTERESTING[rng.below(INTERESTING.len())]),
            3 => {
                let end = (at + 1 + rng.below(16)).min(b.len());
                b.drain(at..end);
            }
            _ => {
                let end = (at + 1 + rng.below(32)).min(b.len());
                let copy = b[at..end].to_vec();
                let to = rng.below(b.len());
                b.splice(to..to, copy);
            }
        }
    }
    b
}

/// Shared with the watcher: which case runs, since when, and how many are done.
struct Progress {
    case: Mutex<String>,
    started_ms: AtomicU64,
    done: AtomicBool,
}

#[derive(Debug, Default)]
struct Tally {
    cases: usize,
    accepted: usize,
    dynamics_faults: usize,
    cycles: u64,
    failures: Vec<String>,
}

/// The closed loop as in-process mode wires it, for `cycles` cycles. Returns the
/// cycles run and whether the plant named a dynamics fault; any broken promise is an
/// error message.
fn closed_loop<const N: usize>(s: &Scenario, cycles: u64) -> Result<(u64, bool), String> {
    let mut sim =
        Simulator::at_rest(ArmDynamics::<N>::from_scenario(s), Joints::<N>::from_column_slice(&s.arm.theta0));
    let mut ctl = ConfigurationController::<N>::from_scenario(s);
    let mut watchdog = Watchdog::<N>::new(s.arm.torque_limit_nm, s.arm.brake_damping_nms);
    let mut obstacles = ObstacleList::new();
    let mut pairs = Pairs::<N>::new();
    let lengths = s.lengths::<N>();
    let limit = s.arm.torque_limit_nm;
    for k in 0..cycles.min(s.cycles()) {
        let t = k as f64 * s.period_s;
        s.obstacles_at(t, &mut obstacles);
        // The supervisor's own look at the state: c and the clearance.
        link_obstacle_pairs(
            &Pose::new(&lengths, &sim.q),
            &sim.qd,
            &obstacles,
            s.avoidance_growth(),
            &mut pairs,
        );
        let _ = (active_count(&pairs), min_clearance(&pairs));
        let command = ctl.step(t, &sim.q, &sim.qd, &obstacles).tau;
        let tau = watchdog.decide(Incoming::Torque(command.as_slice()), &sim.qd).tau;
        if let Some(bad) = tau.iter().find(|x| !(x.is_finite() && x.abs() <= limit)) {
            return Err(format!("cycle {k}: the watchdog let torque {bad} through (limit {limit})"));
        }
        if sim.try_step(&tau, s.period_s).is_err() {
            // A named fault ends the run; the state stays the last good one.
            if sim.q.iter().chain(sim.qd.iter()).any(|x| !x.is_finite()) {
                return Err(format!("cycle {k}: a dynamics fault left a non-finite state"));
            }
            return Ok((k, true));
        }
    }
    Ok((cycles.min(s.cycles()), false))
}

/// A spatial variant: parsed with its URDF, and if accepted, run for `SPATIAL_LOOP_CYCLES` in
/// one process as `supervisor start` runs it.
fn check_spatial(label: &str, toml: &str, urdf: &str, tally: &mut Tally) {
    let read_urdf = |p: &str| (p == "arms/panda.urdf").then(|| urdf.to_string());
    let parsed = catch_unwind(AssertUnwindSafe(|| SpatialScenario::from_toml(toml, "fuzz.toml", read_urdf)));
    let mut scenario = match parsed {
        Err(_) => {
            tally.failures.push(format!("{label}: SpatialScenario::from_toml panicked on:\n{toml}\n{urdf}"));
            return;
        }
        Ok(Err(_)) => return,
        Ok(Ok(s)) => s,
    };
    tally.accepted += 1;
    scenario.duration_s = scenario.duration_s.min(SPATIAL_LOOP_CYCLES as f64 * scenario.period_s);
    let limit = scenario.arm.torque_limit_nm;
    match catch_unwind(AssertUnwindSafe(|| supervisor::in_process::simulate_spatial(&scenario))) {
        Err(_) => tally.failures.push(format!("{label}: the spatial loop panicked on:\n{toml}")),
        Ok(Err(e)) => tally.failures.push(format!("{label}: accepted, then {e}")),
        Ok(Ok(o)) if !(o.peak_torque_nm.is_finite() && o.peak_torque_nm <= limit) => {
            tally.failures.push(format!("{label}: torque {} applied (limit {limit})", o.peak_torque_nm))
        }
        Ok(Ok(o)) => {
            tally.cycles += o.cycles;
            tally.dynamics_faults += usize::from(!o.completed && o.cycles < scenario.cycles());
        }
    }
}

/// Parses one variant and, if accepted, runs it; panics are caught and recorded.
fn check(label: String, kind: Kind, bytes: &[u8], progress: &Progress, tally: &mut Tally, epoch: Instant) {
    *progress.case.lock().unwrap_or_else(|e| e.into_inner()) = label.clone();
    progress.started_ms.store(epoch.elapsed().as_millis() as u64, Ordering::SeqCst);
    tally.cases += 1;
    // Invalid UTF-8 cannot reach `from_toml` (it takes &str); the lossy text still can.
    let text = String::from_utf8_lossy(bytes);
    match kind {
        Kind::Planar => {}
        Kind::Spatial => return check_spatial(&label, &text, PANDA_URDF, tally),
        Kind::Urdf => return check_spatial(&label, PANDA_WRAP, &text, tally),
    }
    let parsed = catch_unwind(AssertUnwindSafe(|| Scenario::from_toml(&text, "fuzz.toml")));
    let scenario = match parsed {
        Err(_) => {
            tally.failures.push(format!("{label}: from_toml panicked on:\n{text}"));
            return;
        }
        Ok(Err(_)) => return,
        Ok(Ok(s)) => s,
    };
    tally.accepted += 1;
    let ran = catch_unwind(AssertUnwindSafe(
        || with_links!(scenario.links(), N => closed_loop::<N>(&scenario, LOOP_CYCLES)),
    ));
    match ran {
        Err(_) => tally.failures.push(format!("{label}: the closed loop panicked on:\n{text}")),
        Ok(None) => tally.failures.push(format!("{label}: accepted {} links", scenario.links())),
        Ok(Some(Err(e))) => tally.failures.push(format!("{label}: {e}\n{text}")),
        Ok(Some(Ok((cycles, fault)))) => {
            tally.cycles += cycles;
            tally.dynamics_faults += usize::from(fault);
        }
    }
}

fn fuzz_all(progress: &Progress, epoch: Instant) -> Tally {
    let mut tally = Tally::default();
    let mut rng = Rng::new(0x9E37_79B9_7F4A_7C15);
    for (name, kind, text) in sources() {
        // Structured: every numeric value in turn, with every extreme.
        let values = if kind == Kind::Urdf { urdf_numbers(&text) } else { numeric_values(&text) };
        // A URDF has some 150 numbers, each read the same way: half the extremes do.
        let extremes = if kind == Kind::Urdf { URDF_EXTREMES } else { EXTREMES };
        for (k, &(start, end)) in values.iter().enumerate() {
            for extreme in extremes {
                let variant = format!("{}{extreme}{}", &text[..start], &text[end..]);
                let label = format!("{name}: value {k} (`{}`) -> {extreme}", &text[start..end]);
                check(label, kind, variant.as_bytes(), progress, &mut tally, epoch);
            }
        }
        // Random byte edits.
        for k in 0..BYTE_CASES_PER_FILE {
            let bytes = mutate_bytes(&text, &mut rng);
            check(format!("{name}: byte mutation {k}"), kind, &bytes, progress, &mut tally, epoch);
        }
    }
    tally
}

#[test]
fn the_value_scanner_finds_every_number_of_a_scenario() {
    let text = include_str!("../../scenarios/wrap.toml");
    let values: Vec<&str> = numeric_values(text).iter().map(|&(a, b)| &text[a..b]).collect();
    // 2 timing, 12 link, 4 theta0, 2 limits, 7 path, 2 x (12 + 2) gains, 2 growth, 4 disk.
    assert_eq!(values.len(), 61, "{values:?}");
    assert_eq!(values[..3], ["14.0", "0.001", "1.0"]);
    assert!(values.contains(&"-0.313") && values.contains(&"0.65"));
    let urdf: Vec<&str> = urdf_numbers(PANDA_URDF).iter().map(|&(a, b)| &PANDA_URDF[a..b]).collect();
    assert!(urdf.contains(&"0.333") && urdf.contains(&"4.970684") && urdf.contains(&"-2.8973"), "{urdf:?}");
    let rect = include_str!("../../scenarios/rectangle.toml");
    let values: Vec<&str> = numeric_values(rect).iter().map(|&(a, b)| &rect[a..b]).collect();
    assert!(values.contains(&"inf"), "{values:?}");
}

#[test]
fn mutated_scenarios_never_panic_or_hang_and_accepted_ones_run_safely() {
    let progress = Arc::new(Progress {
        case: Mutex::new(String::new()),
        started_ms: AtomicU64::new(0),
        done: AtomicBool::new(false),
    });
    let epoch = Instant::now();
    let worker = {
        let progress = Arc::clone(&progress);
        std::thread::spawn(move || {
            let tally = fuzz_all(&progress, epoch);
            progress.done.store(true, Ordering::SeqCst);
            tally
        })
    };
    // The watcher: a hung case never returns, so only another thread can see it.
    while !progress.done.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(20));
        let now = epoch.elapsed();
        let case_time = now.saturating_sub(Duration::from_millis(progress.started_ms.load(Ordering::SeqCst)));
        let case = progress.case.lock().unwrap_or_else(|e| e.into_inner()).clone();
        assert!(case_time < CASE_LIMIT, "case `{case}` has run for {case_time:?}: a hang");
    }
    let tally = worker.join().expect("the fuzz thread does not panic");
    let elapsed = epoch.elapsed();
    eprintln!(
        "scenario fuzz: {} cases, {} accepted, {} cycles of closed loop, {} dynamics faults, in {elapsed:?}",
        tally.cases, tally.accepted, tally.cycles, tally.dynamics_faults
    );
    assert!(
        tally.failures.is_empty(),
        "{} failures; the first:\n{}",
        tally.failures.len(),
        tally.failures.iter().take(3).cloned().collect::<Vec<_>>().join("\n---\n")
    );
    // The fuzz did what it says: thousands of cases, and enough accepted to exercise the loop.
    assert!(tally.cases >= 5_000, "{tally:?}");
    assert!(tally.accepted >= 200 && tally.cycles >= 200 * 100, "{tally:?}");
}
