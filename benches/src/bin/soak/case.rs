//! One case: a run started as a user would, its fault injected, watched to its end.

use super::*;

pub(crate) struct Check {
    pub(crate) name: &'static str,
    pub(crate) ok: bool,
    pub(crate) detail: String,
}

pub(crate) struct Case {
    pub(crate) index: usize,
    pub(crate) fault: Fault,
    pub(crate) mode: Mode,
    pub(crate) run_id: String,
    pub(crate) dir: PathBuf,
    /// The random draw: the signal's delay or the injected cycle.
    pub(crate) param: String,
    pub(crate) exit: String,
    /// Fault -> end of the run (supervisor exit; orphans gone for a signalled supervisor).
    pub(crate) fault_to_end_s: Option<f64>,
    pub(crate) braking_sim_s: Option<f64>,
    pub(crate) abort_reason: Option<String>,
    pub(crate) checks: Vec<Check>,
    pub(crate) notes: Vec<String>,
}

impl Case {
    pub(crate) fn check(&mut self, name: &'static str, ok: bool, detail: impl Into<String>) {
        self.checks.push(Check { name, ok, detail: detail.into() });
    }
    pub(crate) fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.ok)
    }
    pub(crate) fn failures(&self) -> Vec<String> {
        self.checks.iter().filter(|c| !c.ok).map(|c| format!("{}: {}", c.name, c.detail)).collect()
    }
    pub(crate) fn to_json(&self) -> Value {
        json!({
            "index": self.index,
            "fault": self.fault.name(),
            "mode": self.mode.as_str(),
            "run_id": self.run_id,
            "dir": self.dir,
            "param": self.param,
            "exit": self.exit,
            "fault_to_end_s": self.fault_to_end_s,
            "braking_sim_s": self.braking_sim_s,
            "abort_reason": self.abort_reason,
            "passed": self.passed(),
            "checks": self.checks.iter().map(|c| json!({"name": c.name, "ok": c.ok, "detail": c.detail})).collect::<Vec<_>>(),
            "notes": self.notes,
        })
    }
}

/// Paths the cases share.
pub(crate) struct Setup {
    pub(crate) supervisor: PathBuf,
    pub(crate) wrap: PathBuf,
    pub(crate) rectangle: PathBuf,
    pub(crate) cases_dir: PathBuf,
}

/// A running supervisor, watched: its exit, and the last row on disk over time.
pub(crate) struct Watched {
    pub(crate) sup: Child,
    pub(crate) csv: PathBuf,
    /// (when seen, t of the last complete row then).
    pub(crate) samples: Vec<(Instant, f64)>,
    pub(crate) exited: Option<(Instant, ExitStatus)>,
    pub(crate) last_csv_poll: Option<Instant>,
}

impl Watched {
    pub(crate) fn tick(&mut self) -> Result<()> {
        if self.exited.is_none() {
            if let Some(status) = self.sup.try_wait().context("waiting for the supervisor")? {
                self.exited = Some((Instant::now(), status));
            }
        }
        let now = Instant::now();
        if self.last_csv_poll.is_none_or(|t| now.duration_since(t) >= CSV_POLL) {
            self.last_csv_poll = Some(now);
            if let Some(t) = last_row_t(&self.csv) {
                if self.samples.last().is_none_or(|&(_, prev)| prev != t) {
                    self.samples.push((now, t));
                }
            }
        }
        Ok(())
    }

    /// Polls until `stop` holds or `deadline` passes; whether `stop` held.
    pub(crate) fn until(
        &mut self,
        deadline: Instant,
        mut stop: impl FnMut(&Watched) -> bool,
    ) -> Result<bool> {
        loop {
            self.tick()?;
            if stop(self) {
                return Ok(true);
            }
            if Instant::now() >= deadline {
                return Ok(false);
            }
            std::thread::sleep(POLL);
        }
    }

    /// Wall instant of sim time 0 in a realtime run, from the rows seen: a row of sim
    /// time t is on disk no earlier than t after the start, so the least (seen - t) is
    /// the start, late by at most the polling and flush lag of the best sample.
    pub(crate) fn realtime_origin(&self) -> Option<Instant> {
        self.samples.iter().filter_map(|&(w, t)| w.checked_sub(Duration::from_secs_f64(t.max(0.0)))).min()
    }

    /// Sim time reached at `when`, extrapolated from the rows seen before it at the
    /// pace they came (lockstep runs faster than real time).
    pub(crate) fn sim_time_at(&self, when: Instant) -> Option<f64> {
        let before: Vec<_> = self.samples.iter().filter(|&&(w, _)| w <= when).collect();
        let (&&(w0, t0), &&(w1, t1)) = (before.first()?, before.last()?);
        let span = w1.duration_since(w0).as_secs_f64();
        let pace = if span > 0.0 { (t1 - t0) / span } else { 1.0 };
        Some(t1 + pace * when.duration_since(w1).as_secs_f64())
    }
}

pub(crate) fn run_case(setup: &Setup, index: usize, fault: Fault, mode: Mode, rng: &mut Rng) -> Case {
    let run_id = transport::RunDomain::new_unique().run_id().to_string();
    let dir = setup.cases_dir.join(format!("{index:03}-{}-{}", fault.name(), mode.as_str()));
    let mut case = Case {
        index,
        fault,
        mode,
        run_id,
        dir,
        param: String::new(),
        exit: "-".into(),
        fault_to_end_s: None,
        braking_sim_s: None,
        abort_reason: None,
        checks: Vec::new(),
        notes: Vec::new(),
    };
    let mut sup = None;
    let ended = match drive(setup, &mut case, rng, &mut sup) {
        Ok(ended) => ended,
        Err(e) => {
            case.check("soak", false, format!("{e:#}"));
            Instant::now()
        }
    };
    // Whatever is left of the run: counted, then killed.
    let wait = (ended + LEFTOVER_GRACE).saturating_duration_since(Instant::now());
    std::thread::sleep(wait);
    let left = processes_of_run(&case.run_id);
    case.check(
        "no process left",
        left.is_empty(),
        if left.is_empty() {
            format!("none {:.0} s after the end", LEFTOVER_GRACE.as_secs_f64())
        } else {
            format!(
                "left (killed now): {}",
                left.iter().map(|(p, c)| format!("{p} `{c}`")).collect::<Vec<_>>().join(", ")
            )
        },
    );
    for (pid, _) in &left {
        kill_if_of_run(*pid, &case.run_id);
    }
    if let Some(mut child) = sup {
        // Already dead or killed above; reap it so no zombie stays behind.
        let _ = child.kill();
        let _ = child.wait();
    }
    // A killed supervisor's files are for the next start to clean: checked then.
    if fault != Fault::KillSupervisor {
        let files = transport::domain::shm_files_of(&case.run_id);
        case.check("no shared memory left", files.is_empty(), shm_detail(&files));
    }
    case
}

/// Runs the case; returns when the run ended (for the leftover check).
pub(crate) fn drive(
    setup: &Setup,
    case: &mut Case,
    rng: &mut Rng,
    slot: &mut Option<Child>,
) -> Result<Instant> {
    let fault = case.fault;
    std::fs::create_dir_all(&case.dir).with_context(|| format!("creating {}", case.dir.display()))?;
    let out = case.dir.join("run");
    let scenario =
        if case.mode == Mode::Lockstep && fault.signal().is_some() { &setup.rectangle } else { &setup.wrap };
    let mut cmd = Command::new(&setup.supervisor);
    cmd.args(["start", "--no-probe"])
        .arg(scenario)
        .args(["--mode", case.mode.as_str(), "--run", &case.run_id, "--out"])
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(log_file(&case.dir.join("stdout.txt"))?)
        .stderr(log_file(&case.dir.join("stderr.txt"))?);
    let mut inject_cycle = None;
    if let Some(what) = fault.inject() {
        let k = INJECT_CYCLES.start + rng.below(INJECT_CYCLES.end - INJECT_CYCLES.start);
        inject_cycle = Some(k);
        case.param = format!("cycle {k}");
        cmd.env(transport::inject::VAR, format!("{what}@{k}"));
    } else {
        // Never inherit an injection from whoever started the soak.
        cmd.env_remove(transport::inject::VAR);
    }
    let delay = SIGNAL_DELAY_S.0 + rng.unit() * (SIGNAL_DELAY_S.1 - SIGNAL_DELAY_S.0);
    if fault.signal().is_some() {
        case.param = format!("delay {delay:.3} s");
    }
    let child = cmd.spawn().with_context(|| format!("starting {}", setup.supervisor.display()))?;
    let sup_pid = child.id();
    let mut w = Watched {
        sup: child,
        csv: out.join("trajectory.csv"),
        samples: Vec::new(),
        exited: None,
        last_csv_poll: None,
    };
    let result = drive_watched(setup, case, &mut w, sup_pid, delay, inject_cycle, &out);
    *slot = Some(w.sup);
    let ended = result?;
    Ok(ended)
}

pub(crate) fn drive_watched(
    setup: &Setup,
    case: &mut Case,
    w: &mut Watched,
    sup_pid: u32,
    delay: f64,
    inject_cycle: Option<u64>,
    out: &Path,
) -> Result<Instant> {
    let fault = case.fault;
    let limit = if case.mode == Mode::Realtime { CHILDREN_UP_REALTIME } else { CHILDREN_UP_LOCKSTEP };
    let mut peers = (None, None);
    let up = w.until(Instant::now() + limit, |w| {
        peers = (child_named(sup_pid, "plant"), child_named(sup_pid, "controller"));
        w.exited.is_some() || (peers.0.is_some() && peers.1.is_some())
    })?;
    let (Some(plant), Some(controller)) = peers else {
        let why = if up { "the supervisor exited before" } else { "not within the start-up bound" };
        case.check(
            "started",
            false,
            format!("plant and controller never both up ({why}): {}", tail(&case.dir)),
        );
        return Ok(Instant::now());
    };
    let children_up = Instant::now();

    match fault.signal() {
        Some((sig, Target::Supervisor)) => supervisor_signalled(
            case,
            w,
            sig,
            children_up + secs(delay),
            [plant, controller],
            out,
            &setup.supervisor,
        ),
        Some((sig, target)) => {
            let (pid, name) =
                if target == Target::Plant { (plant, "plant") } else { (controller, "controller") };
            w.until(children_up + secs(delay), |w| w.exited.is_some())?;
            if w.exited.is_some() {
                case.check(
                    "fault delivered",
                    false,
                    format!("the run ended before the signal: {}", tail(&case.dir)),
                );
                return Ok(Instant::now());
            }
            let at = Instant::now();
            send(pid, name, sig)?;
            let fault_at = move |_: &Watched| Some(at);
            // Lockstep has no clock to miss: a silent plant is only detectable by the
            // no-progress rule (2 s of wall time: docs/architecture.md,
            // "Faults and bad input"), a silent controller once the plant has waited out
            // its lockstep torque timeout once (1 s; a missing torque is not bridged there).
            let stopped_in_lockstep = case.mode == Mode::Lockstep && sig == libc::SIGSTOP;
            let detect_s = match target {
                Target::Plant if stopped_in_lockstep => {
                    Duration::from_nanos(ipc_types::contract::NO_PROGRESS_NS).as_secs_f64()
                }
                Target::Controller if stopped_in_lockstep => {
                    Duration::from_nanos(ipc_types::contract::LOCKSTEP_TORQUE_TIMEOUT_NS).as_secs_f64()
                }
                _ => 0.0,
            };
            finish_peer_fault(case, w, at + EXIT_AFTER_SIGNAL, fault_at, detect_s, "signal", out)
        }
        None => {
            let k = inject_cycle.unwrap_or(0);
            let bound = children_up + secs(WRAP_S) + EXIT_AFTER_SIGNAL;
            let realtime = case.mode == Mode::Realtime;
            // Realtime: cycle k comes k periods after sim time 0. Lockstep runs faster
            // than real time: the children's start bounds it, so fault -> end is an
            // upper bound there.
            let fault_at = move |w: &Watched| {
                if realtime {
                    w.realtime_origin().map(|t0| t0 + secs(k as f64 * PERIOD_S))
                } else {
                    Some(children_up)
                }
            };
            finish_peer_fault(case, w, bound, fault_at, 0.0, "injected cycle", out)
        }
    }
}

/// A fault of the plant or controller: the supervisor must end the run by itself.
pub(crate) fn finish_peer_fault(
    case: &mut Case,
    w: &mut Watched,
    bound: Instant,
    fault_at: impl Fn(&Watched) -> Option<Instant>,
    detect_s: f64,
    what: &str,
    out: &Path,
) -> Result<Instant> {
    let entry = Instant::now();
    if !w.until(bound, |w| w.exited.is_some())? {
        let waited = bound.saturating_duration_since(entry).as_secs_f64();
        case.check(
            "ended",
            false,
            format!("the supervisor had not exited after {waited:.1} s more (killed)"),
        );
        let _ = w.sup.kill();
        let _ = w.sup.wait();
        check_rows(case, out, None);
        return Ok(Instant::now());
    }
    let Some((exit_at, status)) = w.exited else { bail!("exit vanished") };
    case.exit = describe(status);
    let summary = read_summary(out);
    record_summary(case, summary.as_ref());
    let rows = check_rows(case, out, None);
    let braking = braking_sim(summary.as_ref(), rows);
    case.braking_sim_s = braking;
    match fault_at(w) {
        Some(at) => {
            let took = exit_at.saturating_duration_since(at).as_secs_f64();
            case.fault_to_end_s = Some(took);
            let braking = braking.unwrap_or(0.0);
            let allowed = detect_s + END_SLACK_S + braking;
            let detect =
                if detect_s > 0.0 { format!("detectable after {detect_s:.1} s + ") } else { String::new() };
            case.check(
                "ended",
                took <= allowed,
                format!("{what} -> supervisor exit {took:.3} s, allowed {allowed:.3} s ({detect}1 s + braking {braking:.3} s sim)"),
            );
        }
        None => case.check("ended", false, format!("no rows to place the {what} in wall time")),
    }
    check_exit_and_summary(case, status, summary.as_ref());
    check_named(case, summary.as_ref());
    Ok(exit_at)
}
