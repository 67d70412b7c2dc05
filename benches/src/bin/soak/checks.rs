//! What a case checks of a run once it is over: its exit, its summary, its rows.

use super::*;

pub(crate) fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s.max(0.0))
}

pub(crate) fn log_file(path: &Path) -> Result<std::fs::File> {
    std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))
}

pub(crate) fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "unknown exit".into(),
    }
}

/// The last lines of the supervisor's stderr, for a failure's reason.
pub(crate) fn tail(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("stderr.txt")).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let last = lines[lines.len().saturating_sub(2)..].join(" | ");
    if last.is_empty() {
        "(stderr empty)".into()
    } else {
        last
    }
}

pub(crate) fn read_summary(out: &Path) -> Option<Summary> {
    Summary::read(out).ok()
}

pub(crate) fn record_summary(case: &mut Case, summary: Option<&Summary>) {
    case.abort_reason = summary.and_then(|s| s.abort_reason.clone());
}

/// Sim time from the abort to the last row: the braking the allowance covers.
pub(crate) fn braking_sim(summary: Option<&Summary>, rows: Option<(usize, f64)>) -> Option<f64> {
    let at = summary.and_then(|s| s.abort_time_s)?;
    let (_, last) = rows?;
    Some((last - at).max(0.0))
}

pub(crate) fn check_exit_and_summary(case: &mut Case, status: ExitStatus, summary: Option<&Summary>) {
    let completed = summary.map(|s| s.completed);
    case.check(
        "exit code",
        !status.success() && completed == Some(false),
        format!(
            "{}; summary.json completed = {}",
            describe(status),
            completed.map_or("missing".into(), |c| c.to_string())
        ),
    );
}

pub(crate) fn check_named(case: &mut Case, summary: Option<&Summary>) {
    let Some(reason) = summary.and_then(|s| s.abort_reason.as_deref()) else {
        case.check("named", false, format!("no abort_reason in summary.json; stderr: {}", tail(&case.dir)));
        return;
    };
    let lower = reason.to_lowercase();
    let ok = case.fault.expected().iter().all(|group| group.iter().any(|w| lower.contains(w)));
    let want: Vec<String> = case.fault.expected().iter().map(|g| g.join("|")).collect();
    case.check("named", ok, format!("abort_reason \"{reason}\" (wanted {})", want.join(" & ")));
    if !ok && lower.contains("controller stopped answering: no valid torque") {
        // Not the fault's doing: README, Latency.
        case.notes.push(
            "the run made a safe stop of its own, most likely before the fault: four cycles without a \
             torque, as this VM's halted cores cause now and then"
                .into(),
        );
    }
}

/// Every complete line of trajectory.csv parses to the header's width, t strictly
/// increases, there is a row; with `expect`, the last row is at least the expected
/// sim time minus the allowed loss. Returns (rows, last t).
pub(crate) fn check_rows(case: &mut Case, out: &Path, expect: Option<(f64, f64)>) -> Option<(usize, f64)> {
    match parse_rows(&out.join("trajectory.csv")) {
        Ok((n, last)) => {
            let mut detail = format!("{n} rows, last at t = {last:.3} s");
            let mut ok = true;
            if let Some((want, loss)) = expect {
                ok = last >= want - loss;
                detail += &format!(" (signal at sim t ~ {want:.3} s, at most {loss:.2} s may be lost)");
            }
            case.check("rows on disk", ok, detail);
            Some((n, last))
        }
        Err(e) => {
            case.check("rows on disk", false, e);
            None
        }
    }
}

pub(crate) fn parse_rows(path: &Path) -> std::result::Result<(usize, f64), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    // A line without its newline was being written when the writer stopped.
    let complete = match text.rfind('\n') {
        Some(end) => &text[..end],
        None => return Err("no complete line".into()),
    };
    let mut lines = complete.lines();
    let header = lines.next().ok_or("no header")?;
    let width = header.split(',').count();
    let (mut n, mut last) = (0usize, f64::NEG_INFINITY);
    for (i, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != width {
            return Err(format!("line {}: {} cells, the header has {width}", i + 2, cells.len()));
        }
        if let Some(bad) = cells.iter().find(|c| !c.is_empty() && c.parse::<f64>().is_err()) {
            return Err(format!("line {}: `{bad}` is not a number", i + 2));
        }
        let t: f64 = cells[0].parse().map_err(|_| format!("line {}: no t", i + 2))?;
        if t <= last {
            return Err(format!("line {}: t = {t} after {last}", i + 2));
        }
        (n, last) = (n + 1, t);
    }
    if n == 0 {
        return Err("no rows".into());
    }
    Ok((n, last))
}

/// t of the last complete row, reading only the file's tail.
pub(crate) fn last_row_t(path: &Path) -> Option<f64> {
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(16 * 1024))).ok()?;
    let mut buf = Vec::new();
    f.read_to_end(&mut buf).ok()?;
    let text = String::from_utf8_lossy(&buf);
    let end = text.rfind('\n')?;
    let line = text[..end].rsplit('\n').next()?;
    line.split(',').next()?.parse().ok()
}

// --- Processes, signals, shared memory ---------------------------------------------
