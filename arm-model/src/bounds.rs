//! The bounds on a scenario's values, and the checks that hold a value to them and name
//! its field when it is out (planar and spatial scenarios, equality constraints and
//! joint limits alike).
//!
//! Each bound is far beyond anything the paper or the shipped scenarios use, and tight
//! enough that no value inside them can make a run hang, a buffer sized from the
//! scenario exhaust memory, or the geometry overflow f64.

use crate::path::Trajectory;

/// Longest run: an hour.
pub const MAX_DURATION_S: f64 = 3600.0;
/// Shortest control period: 10 kHz.
pub const MIN_PERIOD_S: f64 = 1e-4;
/// Longest control period: 100 Hz; slower and the discrete adaptive law is not the paper's.
pub const MAX_PERIOD_S: f64 = 1e-2;
/// Most control cycles in one run: an hour at the stack's 1 kHz. Records are kept per
/// cycle, so this bounds every buffer sized from the scenario.
pub const MAX_CYCLES: u64 = 3_600_000;
/// Shortest link: below a millimetre the mass matrix is numerically singular.
pub const MIN_LINK_LENGTH_M: f64 = 1e-3;
/// Longest link; an arm of 8 such links still spans only 80 m.
pub const MAX_LINK_LENGTH_M: f64 = 10.0;
/// Lightest link (a gram), for the same reason as the shortest.
pub const MIN_LINK_MASS_KG: f64 = 1e-3;
pub const MAX_LINK_MASS_KG: f64 = 1000.0;
/// Joint viscous friction and brake damping, N m per rad/s.
pub const MAX_FRICTION_NMS: f64 = 1e4;
pub const MAX_BRAKE_DAMPING_NMS: f64 = 1e4;
pub const MAX_TORQUE_LIMIT_NM: f64 = 1e5;
/// Initial joint angles, two turns either way; more is the same pose with less precision.
pub const MAX_ABS_THETA0_RAD: f64 = 4.0 * std::f64::consts::PI;
/// The adaptation gains k_i, h_i of (10) (the paper uses at most 2).
pub const MAX_ADAPTATION_GAIN: f64 = 1e3;
/// The weights W_p, W_v of (10) (the paper uses at most 6000).
pub const MAX_WEIGHT: f64 = 1e6;
pub const MAX_SOI_GROWTH_GAIN_S: f64 = 10.0;
pub const MAX_SOI_GROWTH_M: f64 = 10.0;
/// Every offset and amplitude of a path, per axis: obstacles may be far from the arm,
/// but not so far that distances lose all precision.
pub const MAX_POSITION_M: f64 = 1000.0;
/// Angular rate of a path; 100 rad/s is well under the Nyquist rate of the slowest period.
pub const MAX_OMEGA_RAD_S: f64 = 100.0;
/// A constant-velocity path's speed per axis, m/s.
pub const MAX_SPEED_M_S: f64 = 100.0;
/// Disk radius and SOI radius.
pub const MAX_OBSTACLE_RADIUS_M: f64 = 100.0;
/// A finite rectangle side (`inf` is allowed as well).
pub const MAX_RECTANGLE_SIDE_M: f64 = 1000.0;
pub const MAX_BOUNDARY_LAYER_M: f64 = 10.0;
/// Longest lifetime an outside sighting may be given: a minute.
pub const MAX_INPUT_LIFETIME_S: f64 = 60.0;

/// The loosest miss tolerance a scenario may declare, cycles. It equals the wire
/// contract's `ipc_types::contract::MAX_MISSED_LIMIT` (a supervisor test keeps them
/// equal; this crate has no IPC in it).
pub const MAX_MISSED_CYCLES: u32 = 100;

/// The run's length and period: at least one cycle, at most [`MAX_CYCLES`].
pub(crate) fn check_timing(duration: f64, period: f64) -> Check {
    positive("duration_s".into(), duration, MAX_DURATION_S, " s")?;
    within("period_s".into(), period, MIN_PERIOD_S, MAX_PERIOD_S, false, " s")?;
    // Both are finite and positive here, so the quotient is too.
    let cycles = (duration / period).round();
    if cycles < 1.0 {
        return bad(
            "duration_s".into(),
            &format!("{} s is shorter than one period (period_s = {})", duration, period),
        );
    }
    if cycles > MAX_CYCLES as f64 {
        return bad(
            "duration_s".into(),
            &format!(
                "{} s at period_s = {} is {cycles} cycles; a run has at most {MAX_CYCLES}",
                duration, period
            ),
        );
    }
    Ok(())
}

/// The torque guard's limit and the safe stop's damping, planar or spatial.
pub(crate) fn check_guard(torque_limit: f64, brake_damping: f64) -> Check {
    positive("arm.torque_limit_nm".into(), torque_limit, MAX_TORQUE_LIMIT_NM, " N m")?;
    nonneg("arm.brake_damping_nms".into(), brake_damping, MAX_BRAKE_DAMPING_NMS, " N m s/rad")
}

/// What a check says: `Err((field, problem))`.
pub(crate) type Check = Result<(), (String, String)>;

pub(crate) fn bad(field: String, problem: &str) -> Check {
    Err((field, problem.to_string()))
}

/// Every number must be finite and inside [lo, hi] (or (lo, hi] when `open_low`);
/// NaN fails every comparison, so it is caught here too.
pub(crate) fn within(field: String, v: f64, lo: f64, hi: f64, open_low: bool, unit: &str) -> Check {
    let above = if open_low { v > lo } else { v >= lo };
    if v.is_finite() && above && v <= hi {
        Ok(())
    } else {
        let range = match (lo == 0.0, open_low) {
            (true, true) => format!("positive and at most {hi}{unit}"),
            (true, false) => format!("zero or more and at most {hi}{unit}"),
            (false, _) => format!("in [{lo}, {hi}]{unit}"),
        };
        bad(field, &format!("must be {range}, is {}", Num(v)))
    }
}

pub(crate) fn positive(field: String, v: f64, hi: f64, unit: &str) -> Check {
    within(field, v, 0.0, hi, true, unit)
}

pub(crate) fn nonneg(field: String, v: f64, hi: f64, unit: &str) -> Check {
    within(field, v, 0.0, hi, false, unit)
}

pub(crate) fn symmetric(field: String, v: &[f64], max: f64, unit: &str) -> Check {
    match v.iter().find(|x| x.is_nan() || x.abs() > max) {
        Some(x) => bad(field, &format!("every entry must be in [-{max}, {max}]{unit}, holds {}", Num(*x))),
        None => Ok(()),
    }
}

/// A path's numbers are bounded, and so is where it goes within `duration` seconds.
pub(crate) fn check_path<const D: usize>(field: &str, p: &Trajectory<D>, duration: f64) -> Check {
    match p {
        Trajectory::Sine(p) => {
            symmetric(format!("{field}.offset"), &p.offset, MAX_POSITION_M, " m")?;
            symmetric(format!("{field}.sin_amp"), &p.sin_amp, MAX_POSITION_M, " m")?;
            symmetric(format!("{field}.cos_amp"), &p.cos_amp, MAX_POSITION_M, " m")?;
            symmetric(format!("{field}.omega"), &[p.omega], MAX_OMEGA_RAD_S, " rad/s")
        }
        Trajectory::Linear { start, velocity } => {
            symmetric(format!("{field}.start"), start, MAX_POSITION_M, " m")?;
            symmetric(format!("{field}.velocity"), velocity, MAX_SPEED_M_S, " m/s")?;
            // Both bounded: so is the end, and it must stay in the bounds too.
            let end: [f64; D] = core::array::from_fn(|a| start[a] + velocity[a] * duration);
            if end.iter().any(|x| x.abs() > MAX_POSITION_M) {
                let shown: Vec<String> = end.iter().map(|x| Num(*x).to_string()).collect();
                return bad(
                    format!("{field}.velocity"),
                    &format!(
                        "takes the path to [{}] by the end of the run (duration_s = {duration}), beyond {MAX_POSITION_M} m",
                        shown.join(", ")
                    ),
                );
            }
            Ok(())
        }
        Trajectory::Waypoints { .. } => {
            let mut last_t = None::<f64>;
            for (i, (t, w)) in p.waypoints().enumerate() {
                let at = format!("{field}.waypoints[{i}]");
                nonneg(format!("{at}[0]"), t, MAX_DURATION_S, " s")?;
                symmetric(at.clone(), &w, MAX_POSITION_M, " m")?;
                if let Some(before) = last_t.filter(|&before| t <= before) {
                    return bad(at, &format!("times must increase: t = {t} s after t = {before} s"));
                }
                last_t = Some(t);
            }
            Ok(())
        }
    }
}

/// A number as an error shows it: `1e308`, not three hundred digits.
pub(crate) struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && a != 0.0 && !(1e-4..1e6).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}
