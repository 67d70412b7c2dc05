//! Arbitrary bytes into the scenario parser: `Scenario::from_toml` must never panic,
//! and whatever it accepts must be inside the documented bounds (docs/architecture.md,
//! "Faults and bad input").
#![no_main]

use arm_model::bounds::MAX_CYCLES;
use arm_model::scenario::Scenario;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // `from_toml` takes text: invalid UTF-8 is rejected before it, as a file read would.
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(s) = Scenario::from_toml(text, "fuzz.toml") {
        // What sizes buffers and loops downstream must be bounded for every accepted file.
        assert!((1..=MAX_CYCLES).contains(&s.cycles()), "cycles {}", s.cycles());
        assert!(s.arm.links.iter().all(|l| l.length_m.is_finite() && l.length_m > 0.0));
        assert_eq!(s.arm.theta0.len(), s.links());
        // Equality constraints: no more than r, each one's function evaluable on the arm
        // (its indices the arm's), and the limits, if given, one range per joint.
        let tasks: Vec<_> = s.equality_tasks().collect();
        assert_eq!(tasks.len(), s.equality.len());
        assert!(tasks.len() <= s.redundancy());
        arm_model::with_links!(s.links(), N => {
            let q = arm_model::Joints::<N>::from_column_slice(&s.arm.theta0);
            let pose = arm_model::kinematics::Pose::new(&s.lengths::<N>(), &q);
            for t in &tasks {
                assert!(t.function.evaluate(&pose, &q).z.is_finite());
            }
            if s.joint_limits.is_some() {
                let limits = s.joint_limits::<N>().expect("one range per joint");
                assert!(limits.margins(&q).iter().all(|m| *m >= 0.0), "the start is inside");
            }
        });
    }
});
