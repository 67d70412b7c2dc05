//! Crash-safe records (docs/architecture.md, "Faults and bad input"): rows stream to
//! disk as the run goes, a killed supervisor leaves every row up to its last flush and
//! `supervisor report` rebuilds the summary from them, SIGTERM and SIGHUP take the
//! orderly path, and memory does not grow with duration. Real processes and real files.

use crate::common::*;
use arm_model::scenario::Scenario;
use arm_model::{Joints, MAX_LINKS};
use recording::record::{RecordTo, Recorder, FLUSH_INTERVAL, FLUSH_ROWS};
use recording::results::{stats_of_csv, RunStats};
use recording::trajectory::{read_trajectory, trajectory_csv, CycleRecord};
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

// --- The accumulator and the reader -----------------------------------------------

/// The summary's numbers as `Summary::new` computed them over the whole Vec of rows
/// before records streamed: the reference the accumulator must match to the bit.
struct WholeVec {
    max_err: f64,
    rms: f64,
    closest: Option<(f64, f64, usize)>,
    max_active: usize,
    peak_torque: f64,
}

fn whole_vec(records: &[CycleRecord]) -> WholeVec {
    let tracked: Vec<f64> = records.iter().filter(|r| r.tracking).map(CycleRecord::tracking_error).collect();
    let max_err = tracked.iter().copied().fold(0.0, f64::max);
    let rms = if tracked.is_empty() {
        0.0
    } else {
        (tracked.iter().map(|e| e * e).sum::<f64>() / tracked.len() as f64).sqrt()
    };
    let closest = records
        .iter()
        .filter(|r| r.min_clearance.is_finite())
        .min_by(|a, b| a.min_clearance.total_cmp(&b.min_clearance))
        .map(|r| (r.min_clearance, r.t, r.min_clearance_link));
    WholeVec {
        max_err,
        rms,
        closest,
        max_active: records.iter().map(|r| r.active).max().unwrap_or(0),
        peak_torque: records.iter().flat_map(|r| r.tau().iter().map(|t| t.abs())).fold(0.0, f64::max),
    }
}

/// Equal but for serde_json's float parsing, which may miss the last bit.
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs())
}

fn accumulate(records: &[CycleRecord]) -> RunStats {
    let mut stats = RunStats::default();
    for r in records {
        stats.add(r);
    }
    stats
}

fn assert_same_numbers(stats: &RunStats, records: &[CycleRecord]) {
    let old = whole_vec(records);
    assert_eq!(stats.cycles, records.len() as u64);
    assert_eq!(stats.tracking_error_max.to_bits(), old.max_err.to_bits());
    assert_eq!(stats.tracking_error_rms().to_bits(), old.rms.to_bits());
    assert_eq!(stats.closest.map(|c| (c.clearance, c.t, c.link)), old.closest);
    assert_eq!(stats.max_active, old.max_active);
    assert_eq!(stats.peak_torque.to_bits(), old.peak_torque.to_bits());
    assert_eq!(stats.last_t, records.last().map(|r| r.t));
}

/// Rows of every kind: tracking and braking, with and without obstacles, clearance
/// ties (the first must win), negative torques, changing active counts; of a planar
/// arm (`dims` 2) or a spatial one (3).
fn synthetic_rows(n: usize, dims: usize) -> Vec<CycleRecord> {
    (0..n)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let s = (k as f64 * 0.37).sin();
            let mut theta = [0.0; MAX_LINKS];
            let mut theta_dot = [0.0; MAX_LINKS];
            let mut tau = [0.0; MAX_LINKS];
            for j in 0..4 {
                theta[j] = s * (j as f64 + 1.0) / 3.0;
                theta_dot[j] = (k as f64 * 0.11 + j as f64).cos() * 1e-2;
                tau[j] = (k as f64 * 0.05 + j as f64).sin() * 200.0 - 17.0;
            }
            let clearance = match k % 7 {
                0 => f64::INFINITY,
                // The same smallest value twice: at k = 3 and k = 10, 17, ...
                3 => 0.05,
                _ => 0.1 + 0.3 * s.abs(),
            };
            CycleRecord {
                t,
                links: 4,
                dims,
                theta,
                theta_dot,
                tau,
                x: [
                    1.0 + 0.01 * s,
                    -2.0 + 0.003 * k as f64 / n as f64,
                    if dims == 3 { 0.5 - 0.02 * s } else { 0.0 },
                ],
                x_d: [1.0, -2.0, if dims == 3 { 0.5 } else { 0.0 }],
                active: k % 4,
                min_clearance: clearance,
                // As the recorder keeps it: no link without a clearance.
                min_clearance_link: if clearance.is_finite() { k % 4 } else { 0 },
                tracking: k < n * 3 / 4,
            }
        })
        .collect()
}

#[test]
fn the_accumulator_gives_the_numbers_of_the_whole_vec_computation() {
    for n in [0, 1, 2, 7, 1000, 20_000] {
        let rows = synthetic_rows(n, 2);
        assert_same_numbers(&accumulate(&rows), &rows);
    }
    // No row tracked: zero error, not NaN; no obstacle: no clearance.
    let mut rows = synthetic_rows(50, 2);
    for r in &mut rows {
        r.tracking = false;
        r.min_clearance = f64::INFINITY;
    }
    let stats = accumulate(&rows);
    assert_same_numbers(&stats, &rows);
    assert_eq!(stats.tracking_error_rms(), 0.0);
    assert_eq!(stats.closest, None);
    // The first of equal clearances is the one reported.
    let stats = accumulate(&synthetic_rows(100, 2));
    assert_eq!(stats.closest.map(|c| c.t), Some(3e-3));
}

#[test]
fn the_accumulator_matches_on_the_rows_of_a_real_run() {
    let tmp = tempfile::tempdir().unwrap();
    let o = start(&["two-obstacles", "--mode", "in-process"], tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let file = std::fs::File::open(tmp.path().join("trajectory.csv")).unwrap();
    let mut rows = Vec::new();
    let scan = read_trajectory(std::io::BufReader::new(file), |r| rows.push(*r)).unwrap();
    assert!(!scan.truncated_tail);
    assert_same_numbers(&accumulate(&rows), &rows);
    // And the summary the run wrote says the same, read back from the file alone.
    let s = summary(tmp.path());
    let (stats, _) = stats_of_csv(tmp.path()).unwrap();
    let closest = stats.closest.unwrap();
    assert_eq!(s["cycles"].as_u64(), Some(stats.cycles));
    assert_eq!(s["min_clearance_link"].as_u64(), Some(closest.link as u64 + 1));
    for (key, value) in [
        ("tracking_error_max_m", stats.tracking_error_max),
        ("tracking_error_rms_m", stats.tracking_error_rms()),
        ("min_clearance_m", closest.clearance),
        ("min_clearance_time_s", closest.t),
        ("peak_torque_nm", stats.peak_torque),
    ] {
        assert!(
            same(s[key].as_f64().unwrap(), value),
            "{key}: {} in summary.json, {value} from the CSV",
            s[key]
        );
    }
}

#[test]
fn the_csv_reads_back_bit_for_bit_and_a_truncated_last_line_is_ignored() {
    for dims in [2, 3] {
        csv_round_trip(dims);
    }
}

/// Rows of a `dims`-dimensional arm through trajectory.csv and back.
fn csv_round_trip(dims: usize) {
    let rows = synthetic_rows(300, dims);
    let csv = trajectory_csv(&rows);
    let read = |text: &str| {
        let mut got = Vec::new();
        read_trajectory(text.as_bytes(), |r| got.push(*r)).map(|scan| (scan, got))
    };
    let (scan, got) = read(&csv).unwrap();
    assert_eq!((scan.rows, scan.truncated_tail), (300, false));
    assert_eq!(got.len(), rows.len());
    for (k, (a, b)) in got.iter().zip(&rows).enumerate() {
        assert!(a == b, "row {k} does not round-trip: {a:?} != {b:?}");
    }

    // Killed mid-row: the unfinished line is left out, every complete one is read.
    let cut = csv.len() - 25;
    let (scan, got) = read(&csv[..cut]).unwrap();
    assert_eq!((scan.rows, scan.truncated_tail), (299, true));
    assert!(got[..] == rows[..299]);
    // Killed right after a newline: nothing is missing.
    let (scan, _) = read(&csv[..=csv[..csv.len() - 1].rfind('\n').unwrap()]).unwrap();
    assert_eq!((scan.rows, scan.truncated_tail), (299, false));
    // Killed inside the header: no trajectory, and an error, not a panic.
    assert!(read(&csv[..10]).is_err());
    assert_eq!(read(&csv[..csv.find('\n').unwrap() + 1]).unwrap().0.rows, 0);

    // A damaged line in the middle is an error naming it.
    let mut lines: Vec<&str> = csv.lines().collect();
    lines[5] = "0.004,oops";
    let err = read(&(lines.join("\n") + "\n")).unwrap_err();
    assert!(err.contains("line 6"), "{err}");
    let bad_flag = csv.replacen(",1\n", ",2\n", 1);
    assert!(read(&bad_flag).unwrap_err().contains("tracking"));
}

fn data_lines(path: &Path) -> usize {
    std::fs::read_to_string(path).unwrap().lines().count() - 1
}

#[test]
fn the_recorder_flushes_by_rows_and_by_time_and_keeps_no_rows() {
    let scenario = Scenario::resolve("wrap").unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("trajectory.csv");
    let mut rec = Recorder::<4>::new(&scenario, &RecordTo::Dir(tmp.path().into()), None).unwrap();
    assert_eq!(data_lines(&file), 0, "the header is on disk at once");
    let q = Joints::<4>::from_column_slice(&scenario.arm.theta0);
    let qd = Joints::<4>::zeros();
    let seen = arm_model::monitor::SafetyMonitor::of_scenario(&scenario).observe(0.0, &q, &qd, &[]);
    let row = |t: f64, tracking: bool| recording::record::Row {
        t,
        q,
        qd,
        tau: qd,
        seen,
        tracking,
        latency: None,
        obstacles: Default::default(),
    };
    let started = Instant::now();
    for k in 0..FLUSH_ROWS {
        rec.push(&row(f64::from(k) * 1e-3, true));
    }
    if started.elapsed() < FLUSH_INTERVAL {
        assert_eq!(data_lines(&file), FLUSH_ROWS as usize, "flushed at {FLUSH_ROWS} rows");
    }
    // One more row, then nothing arrives: the loop's tick flushes it once it is due.
    rec.push(&row(1.0, true));
    rec.flush_if_due(Instant::now() + FLUSH_INTERVAL);
    assert_eq!(data_lines(&file), FLUSH_ROWS as usize + 1);
    assert_eq!(rec.rows(), u64::from(FLUSH_ROWS) + 1);
    for k in 0..10 * FLUSH_ROWS {
        rec.push(&row(2.0 + f64::from(k) * 1e-3, false));
    }
    let recorded = rec.finish();
    assert!(recorded.error.is_none());
    assert_eq!(data_lines(&file), 11 * FLUSH_ROWS as usize + 1);
    let (stats, _) = stats_of_csv(tmp.path()).unwrap();
    // Equality errors and limit margins are not in the file (wrap has neither).
    let rows_only = RunStats { constraints: Default::default(), ..recorded.stats };
    assert_eq!(stats, rows_only, "the file tells what the accumulator saw");
}

// --- Killed and signalled supervisors -----------------------------------------------

/// The plant and controller of a supervisor, to be killed when the test ends (they do
/// not yet stop by themselves when the supervisor is killed).
fn peers_of(sup: &Child) -> Orphans {
    let mut peers = Vec::new();
    for name in ["plant", "controller"] {
        for pid in children_named(sup.id(), name, Duration::from_secs(10)) {
            peers.push((pid, name.to_string()));
        }
    }
    Orphans(peers)
}

fn kill(child: &Child, signal: i32) {
    // SAFETY: plain kill(2) of a process this test spawned and has not reaped.
    assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
}

/// Every complete line of the CSV parses to the header's width, and t strictly
/// increases; returns the rows' times.
fn check_rows(dir: &Path) -> Vec<f64> {
    let lines = complete_lines(dir);
    let width = lines[0].split(',').count();
    let mut ts = Vec::with_capacity(lines.len());
    for (i, line) in lines.iter().enumerate().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), width, "line {}: {line}", i + 1);
        for c in &cells {
            assert!(c.is_empty() || c.parse::<f64>().is_ok(), "line {}: `{c}`", i + 1);
        }
        let t: f64 = cells[0].parse().unwrap();
        if let Some(&prev) = ts.last() {
            assert!(t > prev, "line {}: t = {t} after {prev}", i + 1);
        }
        ts.push(t);
    }
    ts
}

/// `supervisor report DIR` on a run without summary.json rebuilds it and draws.
fn report_rebuilds(dir: &Path, scenario: &str, mode: &str, rows: usize, last_t: f64) {
    assert!(!dir.join("summary.json").exists(), "a killed supervisor wrote no summary");
    let o = Command::new(SUPERVISOR).arg("report").arg(dir).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("rebuilt"), "report says what it did: {said}");
    let s = summary(dir);
    assert_eq!(s["mode"], mode);
    assert_eq!(s["scenario"], scenario);
    assert_eq!(s["completed"], false);
    assert_eq!(s["aborted"], true);
    assert_eq!(s["abort_reason"], "supervisor died");
    assert!(s["latency_us"].is_null());
    assert!(s["run_id"].as_str().is_some_and(|id| id.len() == 12), "{}", s["run_id"]);
    // Rows written after the lines were counted may be there too.
    assert!(s["cycles"].as_u64().unwrap() >= rows as u64, "{} rows read, {}", rows, s["cycles"]);
    let t = s["abort_time_s"].as_f64().unwrap();
    assert!(t >= last_t || same(t, last_t), "last row at {last_t} s, {t}: {said}");
    assert!(s["tracking_error_max_m"].as_f64().unwrap() > 0.0);
    for f in ["configurations.svg", "tracking.svg", "safety.svg", "index.html"] {
        assert!(dir.join(f).exists(), "report drew no {f}");
    }
    roxmltree::Document::parse(&std::fs::read_to_string(dir.join("safety.svg")).unwrap()).unwrap();
}

/// Lockstep runs `wrap` in a fraction of a second; `rectangle` keeps its arm clear
/// for as long as it is asked to, so it stands for a long run.
#[test]
fn a_killed_lockstep_supervisor_leaves_its_rows_and_report_rebuilds_the_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let long = shortened("rectangle", 600.0, tmp.path());
    let dir = tmp.path().join("killed");
    let mut sup = spawn_start(&[long.to_str().unwrap(), "--mode", "lockstep"], &dir);
    assert!(wait_for_rows(&dir, Duration::from_secs(20)), "no rows on disk");
    let peers = peers_of(&sup);
    std::thread::sleep(Duration::from_millis(1000));
    kill(&sup, libc::SIGKILL);
    sup.wait().unwrap();
    drop(peers);

    let ts = check_rows(&dir);
    assert!(ts.len() > 5_000, "only {} rows in a second of lockstep", ts.len());
    mcap_keeps_the_rows(&dir, &ts, FLUSH_ROWS as usize);
    assert!(dir.join("run.json").exists());
    report_rebuilds(&dir, "rectangle", "lockstep", ts.len(), *ts.last().unwrap());
}

#[test]
fn a_killed_realtime_supervisor_leaves_its_rows_up_to_its_last_flush() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("killed");
    let mut sup = spawn_start(&["wrap"], &dir);
    // The realtime lock may be held by another test: wait for this run's first rows.
    assert!(wait_for_rows(&dir, Duration::from_secs(120)), "no rows on disk");
    let rows_seen = Instant::now();
    let peers = peers_of(&sup);
    std::thread::sleep(Duration::from_millis(1500));
    let ran_s = rows_seen.elapsed().as_secs_f64();
    kill(&sup, libc::SIGKILL);
    sup.wait().unwrap();
    // Off the cores before the pictures are drawn: they spin at SCHED_FIFO.
    drop(peers);

    let ts = check_rows(&dir);
    let last = *ts.last().unwrap();
    // At 1 kHz sim time keeps pace with wall time; flushes come every 100 ms.
    assert!(last >= ran_s - 0.3, "rows end at t = {last} s, {ran_s:.3} s after the first ones were on disk");
    // Flushed with the CSV, every 100 ms: at most a flush's rows behind it.
    mcap_keeps_the_rows(&dir, &ts, 200);
    report_rebuilds(&dir, "wrap", "realtime", ts.len(), last);
}

/// The run.mcap a killed supervisor left reads back up to its last flush: the CSV's
/// cycles, at most `behind` fewer, each at the CSV's time, and its end said missing.
fn mcap_keeps_the_rows(dir: &Path, ts: &[f64], behind: usize) {
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut times = Vec::new();
    let truncated = recording::run_mcap::read_cycles(&bytes, 4, |r| times.push(r.t)).unwrap();
    assert!(truncated, "a killed supervisor wrote no MCAP footer");
    assert!(
        times.len() <= ts.len() && times.len() + behind >= ts.len(),
        "{} MCAP cycles, {} rows",
        times.len(),
        ts.len()
    );
    assert_eq!(times[..], ts[..times.len()], "the same cycles");
}

/// A signalled run ended in order: non-zero exit, summary naming the signal, pictures,
/// the arm at rest, one row per cycle, nothing left in shared memory.
fn assert_orderly(dir: &Path, o: &std::process::Output, signal: &str) {
    let err = stderr(o);
    assert!(!o.status.success(), "exit status {:?}", o.status);
    assert!(err.contains(&format!("interrupted by {signal}")), "{err}");
    let s = summary(dir);
    assert_eq!(s["aborted"], true);
    assert_eq!(s["completed"], false);
    assert_eq!(s["abort_reason"], format!("interrupted by {signal}"));
    assert!(s["abort_time_s"].as_f64().unwrap() > 0.0);
    for f in ["configurations.svg", "tracking.svg", "safety.svg", "index.html"] {
        assert!(dir.join(f).exists(), "no {f}");
    }
    let lines = complete_lines(dir);
    assert_eq!(lines.len() as u64 - 1, s["cycles"].as_u64().unwrap());
    let row = last_row(dir);
    assert!(row[5..9].iter().all(|w| w.abs() < 2e-3), "not at rest: {:?}", &row[5..9]);
    assert_eq!(row.last(), Some(&0.0), "the last row is braking, not tracking");
    if let Some(run) = s["run_id"].as_str() {
        assert!(shm_files_of(run).is_empty(), "files of run {run} left in /dev/shm");
    }
}

#[test]
fn sigterm_and_sighup_end_a_run_in_order() {
    let tmp = tempfile::tempdir().unwrap();

    let dir = tmp.path().join("term");
    let sup = spawn_start(&["wrap"], &dir);
    assert!(wait_for_rows(&dir, Duration::from_secs(120)), "no rows on disk");
    std::thread::sleep(Duration::from_millis(700));
    kill(&sup, libc::SIGTERM);
    let o = sup.wait_with_output().unwrap();
    assert_orderly(&dir, &o, "SIGTERM");
    assert_eq!(summary(&dir)["mode"], "realtime");

    let long = shortened("rectangle", 600.0, tmp.path());
    let dir = tmp.path().join("hup");
    let sup = spawn_start(&[long.to_str().unwrap(), "--mode", "lockstep"], &dir);
    assert!(wait_for_rows(&dir, Duration::from_secs(20)), "no rows on disk");
    std::thread::sleep(Duration::from_millis(300));
    kill(&sup, libc::SIGHUP);
    let o = sup.wait_with_output().unwrap();
    assert_orderly(&dir, &o, "SIGHUP");
    assert_eq!(summary(&dir)["mode"], "lockstep");
}

/// Resident memory of a live process, kB.
fn rss_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[test]
fn a_long_in_process_run_does_not_grow_and_stops_in_order_on_sigterm() {
    let tmp = tempfile::tempdir().unwrap();
    let long = shortened("rectangle", 600.0, tmp.path());
    let dir = tmp.path().join("long");
    let sup = spawn_start(&[long.to_str().unwrap(), "--mode", "in-process"], &dir);
    let csv = dir.join("trajectory.csv");
    let size = || std::fs::metadata(&csv).map_or(0, |m| m.len());
    // The resident size once 20 000 rows are on disk (~8 MB), and its largest value up
    // to 200 000 (~80 MB): rows kept in memory would add 20 MB and more.
    let until = Instant::now() + Duration::from_secs(120);
    let mut early = None;
    let mut peak = 0;
    while size() < 80_000_000 && Instant::now() < until {
        let rss = rss_kb(sup.id()).expect("the run is still going");
        if size() > 8_000_000 {
            early.get_or_insert(rss);
            peak = peak.max(rss);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let early = early.expect("rows reached the disk");
    assert!(size() >= 80_000_000, "the run was too slow to measure");
    kill(&sup, libc::SIGTERM);
    let o = sup.wait_with_output().unwrap();
    assert!(peak < early + 8_000, "resident memory grew from {early} kB to {peak} kB while recording");
    assert_orderly(&dir, &o, "SIGTERM");
    assert_eq!(summary(&dir)["mode"], "in-process");
}
