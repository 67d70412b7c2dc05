//! One fixed-size row per cycle, kept in a buffer allocated before the run starts.

use arm_model::{Joints, MAX_LINKS};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    pub t: f64,
    pub links: usize,
    pub theta: [f64; MAX_LINKS],
    pub theta_dot: [f64; MAX_LINKS],
    pub tau: [f64; MAX_LINKS],
    pub x: [f64; 2],
    pub x_d: [f64; 2],
    pub active: usize,
    /// Smallest link-to-surface distance this cycle (infinite without obstacles).
    pub min_clearance: f64,
    /// Its 0-based link.
    pub min_clearance_link: usize,
    /// Whether the task was running (false while braking after an abort).
    pub tracking: bool,
}

pub fn padded<const N: usize>(v: &Joints<N>) -> [f64; MAX_LINKS] {
    let mut out = [0.0; MAX_LINKS];
    out[..N].copy_from_slice(v.as_slice());
    out
}

impl CycleRecord {
    pub fn theta(&self) -> &[f64] {
        &self.theta[..self.links]
    }
    pub fn theta_dot(&self) -> &[f64] {
        &self.theta_dot[..self.links]
    }
    pub fn tau(&self) -> &[f64] {
        &self.tau[..self.links]
    }
    pub fn tracking_error(&self) -> f64 {
        (self.x[0] - self.x_d[0]).hypot(self.x[1] - self.x_d[1])
    }
}
