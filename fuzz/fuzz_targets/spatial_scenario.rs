//! Arbitrary bytes into the spatial scenario parser and the URDF reader
//! (docs/architecture.md, "Spatial arms"): `SpatialScenario::from_toml` must never
//! panic, and whatever it accepts must be an arm the stack can build and run: its joint
//! count supported, every per-joint list as long as the chain, the start inside the
//! joint limits, every torque limit positive.
//!
//! The input is the scenario's TOML, then optionally a NUL byte and a URDF; without one
//! the shipped Panda is read, so mutations of a scenario file alone go deep.
#![no_main]

use arm_model::bounds::MAX_CYCLES;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::with_links;
use libfuzzer_sys::fuzz_target;

const PANDA: &str = include_str!("../../scenarios/arms/panda.urdf");

fuzz_target!(|data: &[u8]| {
    let (scenario, urdf) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, PANDA.as_bytes()),
    };
    // Text in, as a file read would give: invalid UTF-8 is rejected before the parser.
    let (Ok(text), Ok(urdf)) = (std::str::from_utf8(scenario), std::str::from_utf8(urdf)) else {
        return;
    };
    let Ok(s) = SpatialScenario::from_toml(text, "fuzz.toml", |_| Some(urdf.to_string())) else {
        return;
    };
    assert!((1..=MAX_CYCLES).contains(&s.cycles()), "cycles {}", s.cycles());
    let n = s.joints();
    assert!((4..=8).contains(&n), "{n} joints");
    assert_eq!((s.arm.radii_m.len(), s.arm.friction_nms.len(), s.arm.theta0.len()), (n, n, n));
    for (k, q) in s.arm.theta0.iter().enumerate() {
        let [lo, hi] = s.model.limits[k];
        assert!((lo..=hi).contains(q), "theta0[{k}] = {q} outside [{lo}, {hi}]");
    }
    let built = with_links!(n, N => {
        let limits = s.torque_limits::<N>();
        assert!(limits.iter().all(|l| l.is_finite() && *l > 0.0), "{limits:?}");
        s.spatial_arm::<N>().is_some()
    });
    assert_eq!(built, Some(true), "an accepted arm of {n} joints must build");
});
