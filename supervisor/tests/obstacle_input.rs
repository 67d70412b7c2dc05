//! Obstacles from outside the run, end to end (docs/obstacle-input.md): real publishers in
//! processes of their own (the shipped Python publisher; this test's own iceoryx2
//! publisher) feed a realtime run's obstacle input service; the supervisor merges what
//! it can trust, refuses and counts the rest, and aborts, named, for c > r and for an
//! input left unrefreshed.

use crate::common::*;
use crate::python;
use ipc_types::{service, InputObstacle, ObstacleInput, ObstacleKind};
use recording::run_mcap::{read_run, Recorded};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn fresh_run() -> String {
    transport::RunDomain::new_unique().run_id().to_string()
}

/// A publisher process, killed if the test ends before it does.
struct Publisher(Child);

impl Drop for Publisher {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `drivers/python/publish_obstacles.py --run RUN ARGS`.
fn python_publisher(run: &str, args: &[&str]) -> Publisher {
    let child = Command::new(python::interpreter())
        .arg(repo().join("drivers/python/publish_obstacles.py"))
        .args(["--run", run])
        .args(args)
        .stdin(Stdio::null())
        .spawn()
        .expect("the publisher starts");
    Publisher(child)
}

/// A realtime run of `scenario` on a fresh run id, fed by `publisher(run, dir)` once
/// it cycles (realtime runs take turns: one may wait for another). Returns the run's
/// output and directory.
fn run_fed(
    scenario: &Path,
    tmp: &Path,
    publisher: impl Fn(&str, &Path) -> Option<Publisher>,
) -> (Output, PathBuf) {
    let (run, dir) = (fresh_run(), tmp.join("run"));
    let sup =
        spawn_start(&[&[scenario.to_str().unwrap(), "--run", &run][..], &LOOSEST_TOLERANCE].concat(), &dir);
    assert!(wait_for_rows(&dir, Duration::from_secs(60)), "the run did not start");
    let _publisher = publisher(&run, &dir);
    let output = sup.wait_with_output().unwrap();
    (output, dir)
}

/// The accepted inputs that run.mcap recorded.
fn recorded_inputs(dir: &Path) -> Vec<recording::input::AppliedInput> {
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut inputs = Vec::new();
    read_run(&bytes, 4, |item| {
        if let Recorded::Input(i) = item {
            inputs.push(i)
        }
    })
    .unwrap();
    inputs
}

#[test]
fn three_outside_disks_closing_on_links_1_to_3_abort_at_the_cycle_c_exceeds_r() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("outside-obstacles", 6.0, tmp.path());
    let (o, dir) = run_fed(&scenario, tmp.path(), |run, _| {
        #[rustfmt::skip]
        let args = [
            "--disk", "1", "0.5", "1.0", "0.08", "0.3", "--velocity", "1", "0", "-0.25",
            "--disk", "2", "1.5", "1.0", "0.08", "0.3", "--velocity", "2", "0", "-0.25",
            "--disk", "3", "2.5", "1.0", "0.08", "0.3", "--velocity", "3", "0", "-0.25",
            "--duration", "20",
        ];
        Some(python_publisher(run, &args))
    });
    let err = stderr(&o);
    assert!(!o.status.success(), "an abort exits non-zero");
    assert!(err.contains("c > r: 3 active constraints exceed the redundancy r = 2"), "{err}");
    assert!(err.contains("obstacle input on ccs/"), "the service is said: {err}");
    let s = summary(&dir);
    let input = &s["obstacle_input"];
    assert_eq!(input["rejected"], 0, "{input}");
    let accepted = input["accepted"].as_u64().unwrap();
    assert!(accepted > 10, "{input}");
    // Where c first reached 3 the run aborted: the outside disks were in the sets.
    let t_abort = s["abort_time_s"].as_f64().unwrap();
    let rows = active_by_row(&dir);
    let first = rows.iter().find(|(_, c)| *c >= 3).expect("a row with c = 3");
    assert_eq!(first.0, t_abort, "the abort is at the first cycle with c = 3");
    // Every accepted input is in run.mcap, and replay takes the sets from it.
    let inputs = recorded_inputs(&dir);
    assert_eq!(inputs.len() as u64, accepted);
    assert!(inputs.windows(2).all(|w| w[0].from_cycle <= w[1].from_cycle && w[0].t_s < w[1].t_s));
    assert!(inputs.iter().all(|i| i.obstacles.len() == 3));
    let replay = supervisor::replay::replay(&dir, supervisor::replay::Source::Mcap).unwrap();
    assert_eq!(replay.cycles, rows.len() as u64);
    let csv = supervisor::replay::replay(&dir, supervisor::replay::Source::Csv).unwrap_err().to_string();
    assert!(csv.contains("only run.mcap records"), "{csv}");
}

/// A spatial arm takes outside obstacles as a planar one does: five spheres published
/// beside the Panda's forearm (from (-0.06, 0, 0.65) to (0.32, 0, 0.74) at the start),
/// each with the forearm in its SOI, make c >= 5 > r = 4, and the run aborts at the
/// first cycle whose set holds them; run.mcap records every accepted input, and the
/// replay rebuilds the sets from them.
#[test]
fn published_spheres_abort_a_spatial_run_at_the_cycle_c_exceeds_r() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("panda-sweep", 6.0, tmp.path());
    let text =
        std::fs::read_to_string(&scenario).unwrap() + "\n[obstacle_input]\nids = [9, 10, 11, 12, 13]\n";
    std::fs::write(&scenario, text).unwrap();
    let (o, dir) = run_fed(&scenario, tmp.path(), |run, _| {
        let mut args = vec!["--duration".to_string(), "20".to_string()];
        for (id, x) in [(9, 0.0), (10, 0.07), (11, 0.13), (12, 0.2), (13, 0.26)] {
            let sphere =
                [id.to_string(), x.to_string(), "-0.35".into(), "0.70".into(), "0.03".into(), "0.4".into()];
            args.push("--sphere".into());
            args.extend(sphere);
        }
        Some(python_publisher(run, &args.iter().map(String::as_str).collect::<Vec<_>>()))
    });
    let err = stderr(&o);
    assert!(!o.status.success(), "an abort exits non-zero: {err}");
    assert!(err.contains("active constraints exceed the redundancy r = 4"), "{err}");
    let s = summary(&dir);
    let input = &s["obstacle_input"];
    assert_eq!(input["rejected"], 0, "{input}");
    let accepted = input["accepted"].as_u64().unwrap();
    assert!(accepted >= 1, "{input}");
    let t_abort = s["abort_time_s"].as_f64().unwrap();
    let rows = active_by_row(&dir);
    assert!(rows.iter().take_while(|(t, _)| *t < t_abort).all(|(_, c)| *c <= 4), "c <= r before the sphere");
    assert_eq!(
        rows.iter().find(|(_, c)| *c > 4).map(|r| r.0),
        Some(t_abort),
        "the abort is at the first c > r"
    );
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut inputs = 0;
    read_run(&bytes, 7, |item| inputs += u64::from(matches!(item, Recorded::Input(_)))).unwrap();
    assert_eq!(inputs, accepted);
    let replay = supervisor::replay::replay(&dir, supervisor::replay::Source::Mcap).unwrap();
    assert_eq!(replay.cycles, rows.len() as u64);
    let csv = supervisor::replay::replay(&dir, supervisor::replay::Source::Csv).unwrap_err().to_string();
    assert!(csv.contains("only run.mcap records"), "{csv}");
    // As a planar one: outside obstacles are stamped by the wall clock, so realtime only.
    let o = start(&[scenario.to_str().unwrap(), "--mode", "lockstep"], &tmp.path().join("lockstep"));
    assert!(
        !o.status.success() && stderr(&o).contains("[obstacle_input] needs --mode realtime"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_publisher_that_falls_quiet_aborts_the_run_named() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("outside-obstacles", 6.0, tmp.path());
    let (o, dir) = run_fed(&scenario, tmp.path(), |run, _| {
        // Killed after a second: a perception process that died.
        let args = ["--disk", "1", "0.0", "-3.0", "0.1", "0.3", "--lifetime", "0.1", "--duration", "20"];
        let p = python_publisher(run, &args);
        std::thread::sleep(Duration::from_millis(1000));
        drop(p);
        None
    });
    let err = stderr(&o);
    let s = summary(&dir);
    if o.status.success() {
        panic!("the run must abort when its input falls quiet: {err}");
    }
    let reason = s["abort_reason"].as_str().unwrap();
    assert!(
        reason.starts_with("obstacle input 1 was not refreshed within its lifetime of 0.1 s"),
        "{reason}"
    );
    assert_eq!(s["obstacle_input"]["expired"], 1, "{}", s["obstacle_input"]);
    let last_seen = recorded_inputs(&dir).last().map(|i| i.t_s).expect("inputs were recorded");
    let t_abort = s["abort_time_s"].as_f64().unwrap();
    // Aborted when the sets ran past its lifetime: the sets run 2 cycles ahead, and the
    // supervisor looks every millisecond.
    assert!(t_abort >= last_seen + 0.1 - 0.003 && t_abort <= last_seen + 0.1 + 0.05, "{last_seen} {t_abort}");
}

/// This test's own publisher: real iceoryx2 shared memory to the supervisor's process.
struct RawPublisher {
    out: iceoryx2::port::publisher::Publisher<iceoryx2::prelude::ipc::Service, ObstacleInput, ()>,
    _node: iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
}

impl RawPublisher {
    fn new(run: &str) -> RawPublisher {
        let domain = transport::RunDomain::join(run).unwrap();
        let node = domain.node("obstacle-input-test").unwrap();
        let out = transport::ports::publisher(&node, &domain, service::OBSTACLE_INPUT).unwrap();
        RawPublisher { out, _node: node }
    }

    fn send(&self, m: ObstacleInput) {
        self.out.send_copy(m).unwrap();
    }
}

fn set_of(obstacles: &[InputObstacle]) -> ObstacleInput {
    let mut m = ObstacleInput {
        stamp_ns: transport::clock::now_ns(),
        count: obstacles.len() as u32,
        ..Default::default()
    };
    m.obstacles[..obstacles.len()].copy_from_slice(obstacles);
    m
}

fn disk_at(id: u32, x: f64, y: f64) -> InputObstacle {
    InputObstacle {
        id,
        kind: ObstacleKind::Disk.wire(),
        position: [x, y, 0.0],
        radius: 0.1,
        soi: 0.3,
        lifetime_s: 0.5,
        ..Default::default()
    }
}

#[test]
fn sets_that_cannot_be_trusted_are_refused_counted_and_never_reach_the_arm() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("outside-obstacles", 3.0, tmp.path());
    // Each bad set puts a disk on link 3; had one been merged, the arm's clearance
    // would be below zero.
    let on_arm = disk_at(2, 2.5, 0.35);
    let bad: Vec<(ObstacleInput, &str)> = vec![
        (set_of(&[InputObstacle { radius: f64::NAN, ..on_arm }]), "obstacles[0].radius = NaN"),
        (set_of(&[InputObstacle { id: 9, ..on_arm }]), "obstacles[0].id = 9 is not one of"),
        (ObstacleInput { count: 99, ..set_of(&[on_arm]) }, "count = 99"),
        (set_of(&[InputObstacle { soi: 0.05, ..on_arm }]), "must be larger than the radius"),
        (set_of(&[InputObstacle { kind: 7, ..on_arm }]), "kind = 7"),
        (set_of(&[InputObstacle { lifetime_s: 0.0, ..on_arm }]), "lifetime_s = 0"),
        (set_of(&[on_arm, on_arm]), "is given twice"),
        (ObstacleInput { stamp_ns: u64::MAX, ..set_of(&[on_arm]) }, "later than this machine's clock"),
    ];
    let rounds = 3;
    let (o, dir) = run_fed(&scenario, tmp.path(), |run, dir| {
        let publisher = RawPublisher::new(run);
        let far = disk_at(1, 0.0, -3.0);
        // The supervisor reads its input only once it cycles: rows show it does.
        let until = Instant::now() + Duration::from_secs(20);
        for _ in 0..rounds {
            for (m, _) in &bad {
                publisher.send(set_of(&[far]));
                let mut m = *m;
                if m.stamp_ns != u64::MAX {
                    m.stamp_ns = transport::clock::now_ns();
                }
                publisher.send(m);
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        // Good sets keep the far disk alive until the run ends.
        while !dir.join("summary.json").exists() && Instant::now() < until {
            publisher.send(set_of(&[far]));
            std::thread::sleep(Duration::from_millis(20));
        }
        // No process: this publisher lives in the test's own.
        None
    });
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    let input = &s["obstacle_input"];
    assert_eq!(input["rejected"], rounds * bad.len() as u64, "{input}");
    let first = input["first_rejection"].as_str().unwrap();
    assert!(first.contains(bad[0].1), "{first}");
    assert!(s["min_clearance_m"].as_f64().unwrap() > 2.0, "only the far disk was merged: {s}");
    assert_eq!(s["max_active_constraints"], 0);
    // Every refusal is on /commands, with what was wrong, up to ten.
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let logs: Vec<String> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .flatten()
        .filter(|m| m.channel.topic == "/commands")
        .map(|m| String::from_utf8_lossy(&m.data).into_owned())
        .filter(|l| l.contains("obstacle input rejected"))
        .collect();
    assert_eq!(logs.len(), 10, "the first ten, then only every tenfold count: {logs:?}");
    for (log, (_, says)) in logs.iter().zip(&bad) {
        assert!(log.contains(says), "{log} should say {says}");
    }
}

#[test]
fn outside_obstacles_need_a_realtime_run_and_nothing_is_written_otherwise() {
    let tmp = tempfile::tempdir().unwrap();
    for mode in ["lockstep", "in-process"] {
        let dir = tmp.path().join(mode);
        let o = start(&["outside-obstacles", "--mode", mode], &dir);
        assert!(!o.status.success());
        let err = stderr(&o);
        assert!(err.contains("[obstacle_input] needs --mode realtime"), "{mode}: {err}");
        assert!(!dir.exists(), "{mode}: nothing written");
    }
}
