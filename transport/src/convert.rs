//! Between the wire types and the model's types: obstacles (supervisor -> controller)
//! and joint vectors. Exact: values cross bit for bit.

use arm_model::obstacle::{Core, Obstacle};
use arm_model::{Joints, Vec2, MAX_OBSTACLES};
use arrayvec::ArrayVec;
use ipc_types::{obstacle_kind, ObstacleSample, ObstacleSet, MAX_JOINTS};

pub fn obstacle_to_wire(o: &Obstacle) -> ObstacleSample {
    let (kind, size) = match o.core {
        Core::Point => (obstacle_kind::DISK, [0.0; 2]),
        Core::Box { size } => (obstacle_kind::BOX, size.into()),
    };
    ObstacleSample {
        kind,
        _pad: 0,
        position: o.position.into(),
        velocity: o.velocity.into(),
        size,
        radius: o.radius,
        soi: o.soi,
        tip_exempt: o.tip_exempt,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ObstacleSetError {
    #[error("obstacle set claims {0} obstacles; at most {MAX_OBSTACLES}")]
    Count(u32),
    #[error("obstacle {0} has an unknown kind {1}")]
    Kind(usize, u32),
    #[error("obstacle {0}: {1}")]
    Value(usize, &'static str),
}

/// Finite position, velocity and extents; a disk's radius positive and its SOI larger;
/// a box's sides positive (infinite allowed) and its layer positive.
fn check_obstacle(s: &ObstacleSample) -> Result<(), &'static str> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !finite(&s.position) || !finite(&s.velocity) || !finite(&[s.radius, s.soi, s.tip_exempt]) {
        return Err("a position, velocity, radius, SOI or exemption that is not finite");
    }
    if s.tip_exempt < 0.0 {
        return Err("a negative tip exemption");
    }
    match s.kind {
        obstacle_kind::DISK if !(s.radius > 0.0 && s.soi > s.radius) => Err("a disk needs 0 < radius < SOI"),
        obstacle_kind::BOX if !(s.size.iter().all(|x| *x > 0.0) && s.soi > 0.0) => {
            Err("a box needs positive sides and a positive boundary layer")
        }
        _ => Ok(()),
    }
}

pub fn obstacle_from_wire(s: &ObstacleSample) -> Option<Obstacle> {
    let core = match s.kind {
        obstacle_kind::DISK => Core::Point,
        obstacle_kind::BOX => Core::Box { size: Vec2::from(s.size) },
        _ => return None,
    };
    Some(Obstacle {
        core,
        position: Vec2::from(s.position),
        velocity: Vec2::from(s.velocity),
        radius: s.radius,
        soi: s.soi,
        tip_exempt: s.tip_exempt,
    })
}

pub fn set_to_wire(seq: u64, sim_time_s: f64, obstacles: &[Obstacle]) -> ObstacleSet {
    let mut set = ObstacleSet {
        seq,
        sim_time_s,
        count: obstacles.len().min(MAX_OBSTACLES) as u32,
        ..Default::default()
    };
    for (slot, o) in set.obstacles.iter_mut().zip(obstacles) {
        *slot = obstacle_to_wire(o);
    }
    set
}

pub fn set_from_wire(
    set: &ObstacleSet,
    out: &mut ArrayVec<Obstacle, MAX_OBSTACLES>,
) -> Result<(), ObstacleSetError> {
    out.clear();
    if set.count as usize > MAX_OBSTACLES {
        return Err(ObstacleSetError::Count(set.count));
    }
    for (i, s) in set.obstacles[..set.count as usize].iter().enumerate() {
        let o = obstacle_from_wire(s).ok_or(ObstacleSetError::Kind(i, s.kind))?;
        check_obstacle(s).map_err(|what| ObstacleSetError::Value(i, what))?;
        out.push(o);
    }
    if !set.sim_time_s.is_finite() {
        out.clear();
        return Err(ObstacleSetError::Value(0, "the set's sim time is not finite"));
    }
    Ok(())
}

/// The first `N` joints of a wire vector.
pub fn joints<const N: usize>(v: &[f64; MAX_JOINTS]) -> Joints<N> {
    Joints::<N>::from_fn(|i, _| v[i])
}

/// A joint vector padded to the wire's capacity with zeros.
pub fn to_wire<const N: usize>(v: &Joints<N>) -> [f64; MAX_JOINTS] {
    let mut out = [0.0; MAX_JOINTS];
    out[..N].copy_from_slice(v.as_slice());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obstacles_cross_the_wire_bit_for_bit() {
        let mut disk = Obstacle::disk(Vec2::new(0.1, 1.0 / 3.0), 0.2, 0.225);
        disk.velocity = Vec2::new(-0.35355339059327373, 0.0);
        let mut quad =
            Obstacle::rectangle(Vec2::new(2f64.sqrt(), 0.9), Vec2::new(f64::INFINITY, f64::INFINITY), 0.05);
        quad.tip_exempt = 0.1;
        let set = set_to_wire(7, 0.007, &[disk, quad]);
        let mut back = ArrayVec::new();
        set_from_wire(&set, &mut back).unwrap();
        assert_eq!(back.as_slice(), &[disk, quad]);
    }

    #[test]
    fn a_malformed_set_is_an_error() {
        let mut set = set_to_wire(0, 0.0, &[]);
        set.count = 99;
        assert_eq!(set_from_wire(&set, &mut ArrayVec::new()), Err(ObstacleSetError::Count(99)));
        let mut set = set_to_wire(0, 0.0, &[Obstacle::disk(Vec2::zeros(), 0.1, 0.2)]);
        set.obstacles[0].kind = 9;
        assert_eq!(set_from_wire(&set, &mut ArrayVec::new()), Err(ObstacleSetError::Kind(0, 9)));
        for spoil in [
            |s: &mut ObstacleSample| s.position[1] = f64::NAN,
            |s: &mut ObstacleSample| s.soi = s.radius / 2.0,
            |s: &mut ObstacleSample| s.radius = -1.0,
            |s: &mut ObstacleSample| s.velocity[0] = f64::INFINITY,
        ] {
            let mut set = set_to_wire(0, 0.0, &[Obstacle::disk(Vec2::zeros(), 0.1, 0.2)]);
            spoil(&mut set.obstacles[0]);
            assert!(matches!(set_from_wire(&set, &mut ArrayVec::new()), Err(ObstacleSetError::Value(0, _))));
        }
    }
}
