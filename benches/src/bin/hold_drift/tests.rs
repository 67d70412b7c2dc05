//! The study's own checks: the record and the holds against the in-process loop.

use super::*;
use recording::record::RecordTo;
use transport::signals::Interrupt;

fn wrap() -> Scenario {
    Scenario::resolve("wrap").expect("built-in scenario")
}

/// The fastest cycle's held arm after each of `holds` cycles, and the controlled one.
fn held_at_fastest(holds: &[u32]) -> Vec<(Seen<2>, Seen<2>)> {
    let s = wrap();
    let mut arm = planar::<4>(&s);
    let rec = arm.record().unwrap();
    let fastest = (0..rec.tau.len() - 100).max_by(|a, b| rec.qd[*a].norm().total_cmp(&rec.qd[*b].norm()));
    let k = fastest.unwrap();
    let mut pairs = Pairs::new();
    let mut out = vec![];
    arm.hold(&rec, k, *holds.iter().max().unwrap(), &mut pairs, |n, held| {
        if holds.contains(&n) {
            let j = k + 1 + n as usize;
            out.push((*held, arm.see(j, &rec.q[j], &rec.qd[j], &mut Pairs::new())));
        }
    })
    .unwrap();
    out
}

#[test]
fn no_held_cycle_is_the_controlled_arm() {
    let [(held, controlled)] = held_at_fastest(&[0])[..] else { panic!("one hold") };
    assert_eq!(held, controlled);
    assert_eq!(held.drift(&controlled), 0.0);
}

#[test]
fn drift_grows_with_the_hold() {
    let drifts: Vec<f64> = held_at_fastest(&[1, 3, 10, 20, 50]).iter().map(|(h, c)| h.drift(c)).collect();
    assert!(drifts[0] > 0.0, "{drifts:?}");
    assert!(drifts.windows(2).all(|w| w[0] < w[1]), "{drifts:?}");
}

#[test]
fn the_record_is_the_in_process_run() {
    let s = wrap();
    let rec = planar::<4>(&s).record().unwrap();
    let (_, recorded) =
        supervisor::in_process::run(&s, &RecordTo::Nowhere, &Interrupt::manual(), None).unwrap();
    assert_eq!(rec.aborted_at, None);
    assert_eq!(recorded.stats.cycles, rec.tau.len() as u64);
    let peak = rec.tau.iter().flat_map(|t| t.iter()).fold(0.0_f64, |m, t| m.max(t.abs()));
    assert_eq!(recorded.stats.peak_torque, peak);
}

#[test]
fn the_spatial_record_is_the_in_process_run() {
    let s = SpatialScenario::resolve("panda-wrap").expect("built-in scenario");
    let rec = spatial::<7>(&s).expect("7 joints").record().unwrap();
    // The run's own record: trajectory.csv holds every angle and torque bit for bit.
    let dir = tempfile::tempdir().unwrap();
    let to = RecordTo::Dir(dir.path().to_path_buf());
    supervisor::in_process::run_spatial(&s, &to, &Interrupt::manual(), None).unwrap();
    let csv = std::fs::File::open(dir.path().join(recording::trajectory::TRAJECTORY_CSV)).unwrap();
    let mut k = 0;
    recording::trajectory::read_trajectory(std::io::BufReader::new(csv), |row| {
        if k < rec.tau.len() {
            assert_eq!((row.theta(), row.tau()), (rec.q[k].as_slice(), rec.tau[k].as_slice()), "cycle {k}");
        }
        k += 1;
    })
    .unwrap();
    assert_eq!(k, rec.tau.len());
}
