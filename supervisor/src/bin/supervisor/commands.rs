//! What each command of the `supervisor` binary does, once its arguments are parsed.

use anyhow::{Context, Result};
use arm_model::builtin::{builtin_names, builtin_spatial_names};
use arm_model::scenario::Scenario;
use arm_model::spatial_scenario::SpatialScenario;
use recording::results::{self, Summary};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use supervisor::replay::Source;
use supervisor::start;
use supervisor::{note, say};

/// `list`: the built-in scenarios, planar then spatial.
pub fn list() -> Result<ExitCode> {
    for name in builtin_names() {
        let s = Scenario::resolve(name)?;
        say!("{name:<28} {:>6.2} s  {}", s.duration_s, s.description);
    }
    for name in builtin_spatial_names() {
        let s = SpatialScenario::resolve(name)?;
        say!("{name:<28} {:>6.2} s  {} (spatial, 7 joints)", s.duration_s, s.description);
    }
    Ok(ExitCode::SUCCESS)
}

/// `check-driver`: every duty of the driver contract, against the driver of run `run`.
pub fn check_driver(run: &str, timeout: f64) -> Result<ExitCode> {
    let domain = transport::RunDomain::join(run)?;
    // The checker answers the driver's states: it needs to be as prompt as a controller.
    let _cores = transport::rt::CoreLock::acquire().context("taking the realtime lock")?;
    let req = transport::rt::RtRequest { core: None, fifo_priority: Some(70), lock_memory: true };
    let granted = transport::rt::apply(&req);
    note!("check-driver: {}", transport::rt::describe(&req, granted));
    let result =
        supervisor::conformance::check(&domain, std::time::Duration::from_secs_f64(timeout.max(0.0)));
    domain.remove_leftovers();
    let duties = result?;
    let failed = duties.iter().filter(|d| d.outcome.is_err()).count();
    for d in &duties {
        match &d.outcome {
            Ok(detail) => say!("PASS  {}: {detail}", d.name),
            Err(why) => say!("FAIL  {}: {why}", d.name),
        }
    }
    say!("check-driver: {} of {} duties met", duties.len() - failed, duties.len());
    Ok(if failed == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// `doctor`: what this machine gives a 1 ms loop right now.
pub fn doctor(
    seconds: f64,
    cores: Option<[usize; 2]>,
    max_missed: Option<u32>,
    json: bool,
) -> Result<ExitCode> {
    use supervisor::doctor;
    let window = std::time::Duration::try_from_secs_f64(seconds)
        .ok()
        .filter(|w| !w.is_zero())
        .with_context(|| format!("--seconds must be a positive number of seconds; got {seconds}"))?;
    let probe = doctor::probe(
        window,
        cores.unwrap_or(doctor::DEFAULT_CORES),
        max_missed.unwrap_or(doctor::DEFAULT_MAX_MISSED),
    )?;
    if json {
        say!("{}", serde_json::to_string_pretty(&probe.to_json())?);
    } else {
        say!("{}", probe.table().trim_end());
    }
    Ok(ExitCode::SUCCESS)
}

/// `replay DIR`: the recorded run through this build's controller, torques compared.
pub fn replay(dir: &Path, out: Option<PathBuf>, from: Option<Source>) -> Result<ExitCode> {
    let r = supervisor::replay::replay(dir, from.unwrap_or(Source::Auto))?;
    let out = out.unwrap_or_else(|| dir.join("replay"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let json = serde_json::json!({
        "source": r.source,
        "cycles": r.cycles,
        "identical": r.identical(),
        "first_divergence": r.first_divergence.map(|d| serde_json::json!({
            "cycle": d.cycle, "t": d.t, "joint": d.joint + 1,
            "recorded_nm": d.recorded, "replayed_nm": d.replayed,
        })),
        "max_abs_diff_nm": r.max_abs_diff,
        "truncated_tail": r.truncated_tail,
    });
    let file = out.join("replay.json");
    std::fs::write(&file, serde_json::to_string_pretty(&json)? + "\n")
        .with_context(|| format!("writing {}", file.display()))?;
    let title = format!("{}: recorded and replayed torques", dir.display());
    let picture = report::figures::torques(&r.recorded, &r.replayed, &title, &out.join("torques.svg"))?;
    say!("{}: {}", dir.display(), supervisor::replay::describe(&r));
    say!("{}\n{}", file.display(), picture.display());
    Ok(ExitCode::SUCCESS)
}

/// `report DIR`: the pictures redrawn, the summary first rebuilt if the supervisor died.
pub fn report_dir(dir: &Path) -> Result<ExitCode> {
    if dir.join(results::SUMMARY_JSON).exists() {
        say!("{}: summary.json is there; redrawing the pictures", dir.display());
    } else {
        let rebuilt = results::rebuild_summary(dir).context("rebuilding summary.json")?;
        let s = &rebuilt.summary;
        say!(
            "{}: no summary.json (the supervisor died): rebuilt it from run.json and {} rows of trajectory.csv{}, last row at t = {}",
            dir.display(),
            rebuilt.csv.rows,
            if rebuilt.csv.truncated_tail { " (a truncated last line ignored)" } else { "" },
            s.abort_time_s.map_or("-".into(), |t| format!("{t:.3} s")),
        );
    }
    for file in start::redraw(dir)? {
        say!("{}", file.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// One line on stdout for a completed run; the reason on stderr and a non-zero exit
/// code otherwise.
pub fn report(s: &Summary, dir: &Path) -> Result<ExitCode> {
    let clearance = s.min_clearance_m.map_or("n/a".to_string(), |c| {
        // Avoidance off, a negative clearance is the arm inside an obstacle, by design.
        let off = if s.avoidance { "" } else { ", avoidance off" };
        format!("{c:.4} m (link {}{off})", s.min_clearance_link.unwrap_or(0))
    });
    match &s.spatial {
        // A spatial run's errors after the first second apart.
        Some(k) => say!(
            "{}: {} cycles, tracking error after 1 s max {:.4} m rms {:.4} m (first second {:.4} m), min clearance {clearance}, max active {}/{}, peak torque {:.1} N m -> {}/index.html",
            s.scenario, s.cycles, k.tracking_error_max_after_1s_m, k.tracking_error_rms_after_1s_m, k.start_error_max_m,
            s.max_active_constraints, s.redundancy, s.peak_torque_nm, dir.display()
        ),
        None => say!(
            "{}: {} cycles, tracking error max {:.4} m rms {:.4} m, min clearance {clearance}, max active {}/{}, peak torque {:.0} N m -> {}/index.html",
            s.scenario, s.cycles, s.tracking_error_max_m, s.tracking_error_rms_m, s.max_active_constraints, s.redundancy, s.peak_torque_nm, dir.display()
        ),
    }
    if s.completed {
        return Ok(ExitCode::SUCCESS);
    }
    match (&s.abort_reason, s.abort_time_s) {
        (Some(reason), Some(t)) => note!("supervisor: {} aborted at t = {t:.3} s: {reason}", s.scenario),
        _ => note!("supervisor: {} did not complete", s.scenario),
    }
    Ok(ExitCode::FAILURE)
}
