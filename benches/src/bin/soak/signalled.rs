//! A case whose fault is a signal to the supervisor: its orphans must brake and leave,
//! and a continued supervisor name its own stall, a killed one's summary be rebuilt.

use super::*;

/// SIGKILL or SIGSTOP of the supervisor.
pub(crate) fn supervisor_signalled(
    case: &mut Case,
    w: &mut Watched,
    sig: i32,
    when: Instant,
    peers: [i32; 2],
    out: &Path,
    supervisor: &Path,
) -> Result<Instant> {
    w.until(when, |w| w.exited.is_some())?;
    if w.exited.is_some() {
        case.check("fault delivered", false, format!("the run ended before the signal: {}", tail(&case.dir)));
        return Ok(Instant::now());
    }
    let pid = w.sup.id() as i32;
    let at = Instant::now();
    send(pid, "supervisor", sig)?;
    if sig == libc::SIGKILL {
        // Reap it at once: it is ours.
        let status = w.sup.wait().context("reaping the killed supervisor")?;
        w.exited = Some((Instant::now(), status));
        case.exit = describe(status);
    }
    let orphans = orphans_leave(case, peers, at);
    if sig == libc::SIGSTOP {
        continued(case, w, pid, orphans, out)
    } else {
        Ok(dead(case, w, at, orphans, out, supervisor))
    }
}

/// How the orphans (or the stopped supervisor's children) left, braking alone: when
/// they were gone, if they were, and the check's words.
struct Orphans {
    gone_at: Option<Instant>,
    detail: String,
}

/// Waits for the plant and the controller of `peers` to leave after the signal at `at`.
fn orphans_leave(case: &mut Case, peers: [i32; 2], at: Instant) -> Orphans {
    let names = ["plant", "controller"];
    let gone_at = wait_gone(&peers, &names, at + ORPHANS_EXIT);
    let took = gone_at.map(|g| g.saturating_duration_since(at).as_secs_f64());
    case.fault_to_end_s = took;
    let detail = match took {
        Some(t) => format!("plant and controller exited {t:.3} s after the signal"),
        None => format!(
            "still running {:.0} s after the signal: {}",
            ORPHANS_EXIT.as_secs_f64(),
            peers
                .iter()
                .zip(names)
                .filter(|&(&p, n)| alive(p, n))
                .map(|(_, n)| n)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    Orphans { gone_at, detail }
}

/// A stopped supervisor, continued whatever happened: it must end on its own, name its
/// own stall and leave well-formed rows. Returns when it ended.
fn continued(case: &mut Case, w: &mut Watched, pid: i32, orphans: Orphans, out: &Path) -> Result<Instant> {
    let mut ended = Instant::now();
    send(pid, "supervisor", libc::SIGCONT)?;
    let cont = Instant::now();
    let exited = w.until(cont + EXIT_AFTER_CONT, |w| w.exited.is_some())?;
    let exit_detail = match w.exited {
        Some((t, status)) => {
            case.exit = describe(status);
            ended = t;
            format!("; continued, it exited {:.3} s later", t.saturating_duration_since(cont).as_secs_f64())
        }
        None => {
            let _ = w.sup.kill();
            let _ = w.sup.wait();
            format!("; continued, it had not exited {:.0} s later (killed)", EXIT_AFTER_CONT.as_secs_f64())
        }
    };
    case.check("ended", orphans.gone_at.is_some() && exited, orphans.detail + &exit_detail);
    let summary = read_summary(out);
    record_summary(case, summary.as_ref());
    let rows = check_rows(case, out, None);
    case.braking_sim_s = braking_sim(summary.as_ref(), rows);
    match w.exited {
        Some((_, status)) => check_exit_and_summary(case, status, summary.as_ref()),
        None => case.check("exit code", false, "did not exit"),
    }
    check_named(case, summary.as_ref());
    Ok(ended)
}

/// A killed supervisor: its rows up to the last flush are on disk, and `supervisor
/// report` rebuilds its summary naming it. Returns when the run ended.
fn dead(
    case: &mut Case,
    w: &Watched,
    at: Instant,
    orphans: Orphans,
    out: &Path,
    supervisor: &Path,
) -> Instant {
    let ended = orphans.gone_at.unwrap_or_else(Instant::now);
    case.check("ended", orphans.gone_at.is_some(), orphans.detail);
    // Rows up to the last flush: 100 ms of wall time or FLUSH_ROWS rows.
    let expected = match case.mode {
        Mode::Realtime => w.realtime_origin().map(|t0| at.saturating_duration_since(t0).as_secs_f64()),
        Mode::Lockstep => w.sim_time_at(at),
    };
    let flush_s = match case.mode {
        Mode::Realtime => recording::record::FLUSH_INTERVAL.as_secs_f64(),
        Mode::Lockstep => f64::from(recording::record::FLUSH_ROWS) * PERIOD_S,
    };
    check_rows(case, out, expected.map(|e| (e, flush_s + ROW_SLACK_S)));
    let report = run_bounded(
        Command::new(supervisor).arg("report").arg(out),
        REPORT_LIMIT,
        &case.dir.join("report.txt"),
    );
    if let Err(e) = &report {
        case.check("report", false, format!("{e:#}"));
    }
    let summary = read_summary(out);
    record_summary(case, summary.as_ref());
    let completed = summary.as_ref().map(|s| s.completed);
    case.check(
        "exit code",
        completed == Some(false),
        format!("{}; rebuilt summary completed = {completed:?}", case.exit),
    );
    check_named(case, summary.as_ref());
    ended
}
