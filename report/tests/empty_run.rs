//! A run that aborted before its first row (a peer died at start-up) still gets its
//! pictures, in bounded time: with no value to span an axis, plotters' tick search used
//! to loop forever and the supervisor never finished writing the run.

use std::time::{Duration, Instant};

#[test]
fn a_run_with_no_rows_is_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/wrap.toml");
    std::fs::copy(scenario, dir.path().join("scenario.toml")).unwrap();
    let header = "t,theta_1,theta_2,theta_3,theta_4,theta_dot_1,theta_dot_2,theta_dot_3,theta_dot_4,\
                  tau_1,tau_2,tau_3,tau_4,x,y,x_d,y_d,active_constraints,min_clearance_m,min_clearance_link,tracking\n";
    std::fs::write(dir.path().join("trajectory.csv"), header).unwrap();
    let summary = r#"{"scenario": "wrap", "cycles": 0, "aborted": true,
        "abort_reason": "controller died: exited with status 1", "abort_time_s": 0.0}"#;
    std::fs::write(dir.path().join("summary.json"), summary).unwrap();

    // Drawn on a thread so that a hang fails the test instead of hanging it.
    let (done, result) = std::sync::mpsc::channel();
    let path = dir.path().to_path_buf();
    std::thread::spawn(move || {
        let _ = done.send(report::redraw(&path).map_err(|e| e.to_string()));
    });
    let started = Instant::now();
    let written = result.recv_timeout(Duration::from_secs(60)).expect("drawing an empty run never ended");
    let written = written.unwrap();
    for picture in ["configurations.svg", "tracking.svg", "safety.svg", "index.html"] {
        assert!(written.iter().any(|f| f.ends_with(picture)), "{picture} missing: {written:?}");
    }
    assert!(started.elapsed() < Duration::from_secs(60));
}
