//! The plant's last line of defence: a torque that is NaN, infinite or over the
//! configured limit is never applied.

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TorqueFault {
    #[error("joint {joint}: torque is not finite ({value})")]
    NotFinite { joint: usize, value: f64 },
    #[error("joint {joint}: torque {value} N m exceeds the limit {limit} N m")]
    OverLimit { joint: usize, value: f64, limit: f64 },
}

/// Checks every joint's torque against finiteness and its limit (`limits[joint]`, N m,
/// absolute).
pub fn check_torque(tau: &[f64], limits: &[f64]) -> Result<(), TorqueFault> {
    for (joint, (&value, &limit)) in tau.iter().zip(limits).enumerate() {
        if !value.is_finite() {
            return Err(TorqueFault::NotFinite { joint: joint + 1, value });
        }
        if value.abs() > limit {
            return Err(TorqueFault::OverLimit { joint: joint + 1, value, limit });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_nan_infinite_and_over_limit() {
        assert!(check_torque(&[1.0, -2.0, 3.0], &[10.0; 3]).is_ok());
        assert!(check_torque(&[1.0, f64::NAN], &[10.0; 2]).unwrap_err().to_string().contains("joint 2"));
        assert!(matches!(
            check_torque(&[f64::NEG_INFINITY], &[10.0]),
            Err(TorqueFault::NotFinite { joint: 1, .. })
        ));
        assert!(matches!(
            check_torque(&[0.0, 0.0, -10.5], &[10.0; 3]),
            Err(TorqueFault::OverLimit { joint: 3, .. })
        ));
        assert!(check_torque(&[10.0, -10.0], &[10.0; 2]).is_ok(), "the limit itself is allowed");
        // Each joint against its own limit: a wrist's is lower than a shoulder's.
        assert!(check_torque(&[50.0, 11.0], &[87.0, 12.0]).is_ok());
        assert!(matches!(
            check_torque(&[50.0, 13.0], &[87.0, 12.0]),
            Err(TorqueFault::OverLimit { joint: 2, limit: 12.0, .. })
        ));
    }
}
