//! Between the wire types and the model's types: obstacles (supervisor -> controller)
//! and joint vectors. Exact: values cross bit for bit.

use arm_model::bounds::{
    MAX_BOUNDARY_LAYER_M, MAX_OBSTACLE_RADIUS_M, MAX_POSITION_M, MAX_RECTANGLE_SIDE_M, MAX_SPEED_M_S,
};
use arm_model::nalgebra::SVector;
use arm_model::obstacle::{Core, Obstacle};
use arm_model::{Joints, MAX_OBSTACLES};
use arrayvec::ArrayVec;
use ipc_types::{
    InputObstacle, ObstacleInput, ObstacleKind, ObstacleSample, ObstacleSet, MAX_JOINTS, SPACE_DIM,
};

/// The first `D` coordinates of `v` on the wire, the rest 0 (a planar obstacle's z).
fn in_space<const D: usize>(v: &SVector<f64, D>) -> [f64; SPACE_DIM] {
    let mut out = [0.0; SPACE_DIM];
    out[..D].copy_from_slice(v.as_slice());
    out
}

/// The first `D` coordinates of a wire vector.
fn of_space<const D: usize>(v: &[f64; SPACE_DIM]) -> SVector<f64, D> {
    SVector::from_fn(|i, _| v[i])
}

pub fn obstacle_to_wire<const D: usize>(o: &Obstacle<D>) -> ObstacleSample {
    let (kind, size) = match o.core {
        Core::Point => (ObstacleKind::Disk, [0.0; SPACE_DIM]),
        Core::Box { size } => (ObstacleKind::Box, in_space(&size)),
    };
    ObstacleSample {
        kind: kind.wire(),
        _pad: 0,
        position: in_space(&o.position),
        velocity: in_space(&o.velocity),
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
/// a box's sides positive (infinite allowed) and its layer positive. In a planar run
/// (`D = 2`) every z is 0: an obstacle off the plane is no planar arm's.
fn check_obstacle<const D: usize>(s: &ObstacleSample) -> Result<(), &'static str> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !finite(&s.position) || !finite(&s.velocity) || !finite(&[s.radius, s.soi, s.tip_exempt]) {
        return Err("a position, velocity, radius, SOI or exemption that is not finite");
    }
    let off_plane = |v: &[f64; SPACE_DIM]| v[D..].iter().any(|z| *z != 0.0);
    if off_plane(&s.position) || off_plane(&s.velocity) || off_plane(&s.size) {
        return Err("a z coordinate other than 0 in a planar run");
    }
    if s.tip_exempt < 0.0 {
        return Err("a negative tip exemption");
    }
    match ObstacleKind::from_wire(s.kind) {
        Some(ObstacleKind::Disk) if !(s.radius > 0.0 && s.soi > s.radius) => {
            Err("a disk needs 0 < radius < SOI")
        }
        Some(ObstacleKind::Box) if !(s.size[..D].iter().all(|x| *x > 0.0) && s.soi > 0.0) => {
            Err("a box needs positive sides and a positive boundary layer")
        }
        _ => Ok(()),
    }
}

pub fn obstacle_from_wire<const D: usize>(s: &ObstacleSample) -> Option<Obstacle<D>> {
    let core = match ObstacleKind::from_wire(s.kind)? {
        ObstacleKind::Disk => Core::Point,
        ObstacleKind::Box => Core::Box { size: of_space(&s.size) },
    };
    Some(Obstacle {
        core,
        position: of_space(&s.position),
        velocity: of_space(&s.velocity),
        radius: s.radius,
        soi: s.soi,
        tip_exempt: s.tip_exempt,
    })
}

pub fn set_to_wire<const D: usize>(seq: u64, sim_time_s: f64, obstacles: &[Obstacle<D>]) -> ObstacleSet {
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

pub fn set_from_wire<const D: usize>(
    set: &ObstacleSet,
    out: &mut ArrayVec<Obstacle<D>, MAX_OBSTACLES>,
) -> Result<(), ObstacleSetError> {
    out.clear();
    if set.count as usize > MAX_OBSTACLES {
        return Err(ObstacleSetError::Count(set.count));
    }
    for (i, s) in set.obstacles[..set.count as usize].iter().enumerate() {
        let o = obstacle_from_wire(s).ok_or(ObstacleSetError::Kind(i, s.kind))?;
        check_obstacle::<D>(s).map_err(|what| ObstacleSetError::Value(i, what))?;
        out.push(o);
    }
    if !set.sim_time_s.is_finite() {
        out.clear();
        return Err(ObstacleSetError::Value(0, "the set's sim time is not finite"));
    }
    Ok(())
}

/// One obstacle of an outside input, checked: where it was at the input's stamp, and
/// how long that stays good.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting<const D: usize = 2> {
    pub id: u32,
    pub obstacle: Obstacle<D>,
    pub lifetime_s: f64,
}

/// Why an obstacle input was rejected, naming the field as `docs/obstacle-input.md` does.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum InputError {
    #[error("count = {0}; at most {MAX_OBSTACLES}")]
    Count(u32),
    #[error("obstacles[{0}].id = {1} is not one of the scenario's obstacle_input.ids")]
    UnknownId(usize, u32),
    #[error("obstacles[{0}].id = {1} is given twice")]
    DuplicateId(usize, u32),
    #[error("obstacles[{0}].kind = {1}, neither DISK (0) nor BOX (1)")]
    Kind(usize, u32),
    #[error("obstacles[{0}].{1} = {2}: {3}")]
    Value(usize, &'static str, f64, &'static str),
}

/// Checks every field of an outside input and hands over its obstacles. Positions,
/// speeds and sizes are held to the bounds a scenario file's are; a disk's SOI must be
/// larger than the disk, as in the file; boxes are finite; the lifetime is positive and
/// at most `max_lifetime_s`; ids are declared (`known`) and not repeated. The stamp is
/// the caller's to judge: only it knows the clock.
pub fn input_from_wire<const D: usize>(
    input: &ObstacleInput,
    known: &[u32],
    max_lifetime_s: f64,
    out: &mut ArrayVec<Sighting<D>, MAX_OBSTACLES>,
) -> Result<(), InputError> {
    out.clear();
    if input.count as usize > MAX_OBSTACLES {
        return Err(InputError::Count(input.count));
    }
    let result = input.obstacles[..input.count as usize].iter().enumerate().try_for_each(|(i, o)| {
        if !known.contains(&o.id) {
            return Err(InputError::UnknownId(i, o.id));
        }
        if out.iter().any(|s| s.id == o.id) {
            return Err(InputError::DuplicateId(i, o.id));
        }
        let obstacle = input_obstacle(i, o)?;
        if !(o.lifetime_s > 0.0 && o.lifetime_s <= max_lifetime_s) {
            let why = "must be positive and at most the scenario's obstacle_input.max_lifetime_s";
            return Err(InputError::Value(i, "lifetime_s", o.lifetime_s, why));
        }
        out.push(Sighting { id: o.id, obstacle, lifetime_s: o.lifetime_s });
        Ok(())
    });
    if result.is_err() {
        out.clear();
    }
    result
}

// The messages below spell these bounds out.
const _: () = assert!(
    MAX_POSITION_M == 1000.0
        && MAX_SPEED_M_S == 100.0
        && MAX_OBSTACLE_RADIUS_M == 100.0
        && MAX_RECTANGLE_SIDE_M == 1000.0
        && MAX_BOUNDARY_LAYER_M == 10.0
);

fn input_obstacle<const D: usize>(i: usize, o: &InputObstacle) -> Result<Obstacle<D>, InputError> {
    let check = |field: &'static str, v: f64, ok: bool, why: &'static str| {
        if ok && v.is_finite() {
            Ok(())
        } else {
            Err(InputError::Value(i, field, v, why))
        }
    };
    const POSITION: [&str; SPACE_DIM] = ["position[0]", "position[1]", "position[2]"];
    const VELOCITY: [&str; SPACE_DIM] = ["velocity[0]", "velocity[1]", "velocity[2]"];
    const SIZE: [&str; SPACE_DIM] = ["size[0]", "size[1]", "size[2]"];
    for k in 0..D {
        let (p, v) = (o.position[k], o.velocity[k]);
        check(POSITION[k], p, p.abs() <= MAX_POSITION_M, "must be finite and within 1000 m")?;
        check(VELOCITY[k], v, v.abs() <= MAX_SPEED_M_S, "must be finite and within 100 m/s")?;
    }
    // A planar run's obstacles lie in its plane.
    const IN_PLANE: &str = "must be 0: the run is planar";
    for k in D..SPACE_DIM {
        check(POSITION[k], o.position[k], o.position[k] == 0.0, IN_PLANE)?;
        check(VELOCITY[k], o.velocity[k], o.velocity[k] == 0.0, IN_PLANE)?;
        if o.kind == ObstacleKind::Box.wire() {
            check(SIZE[k], o.size[k], o.size[k] == 0.0, IN_PLANE)?;
        }
    }
    let kind = ObstacleKind::from_wire(o.kind).ok_or(InputError::Kind(i, o.kind))?;
    let mut obstacle = match kind {
        ObstacleKind::Disk => {
            let (r, soi) = (o.radius, o.soi);
            check("radius", r, r > 0.0 && r <= MAX_OBSTACLE_RADIUS_M, "must be in (0, 100] m")?;
            check(
                "soi",
                soi,
                soi > r && soi <= MAX_OBSTACLE_RADIUS_M,
                "must be larger than the radius, at most 100 m",
            )?;
            Obstacle::ball(of_space(&o.position), r, soi)
        }
        ObstacleKind::Box => {
            for (field, &s) in SIZE.iter().zip(&o.size).take(D) {
                check(field, s, s > 0.0 && s <= MAX_RECTANGLE_SIDE_M, "must be in (0, 1000] m")?;
            }
            let soi = o.soi;
            check("soi", soi, soi > 0.0 && soi <= MAX_BOUNDARY_LAYER_M, "must be in (0, 10] m")?;
            Obstacle::aligned_box(of_space(&o.position), of_space(&o.size), soi)
        }
    };
    obstacle.velocity = of_space(&o.velocity);
    Ok(obstacle)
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
    use arm_model::Vec2;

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
    fn spatial_obstacles_cross_the_wire_bit_for_bit() {
        use arm_model::nalgebra::Vector3;
        let mut sphere = Obstacle::sphere(Vector3::new(0.4, -0.1, 0.7), 0.05, 0.2);
        sphere.velocity = Vector3::new(0.0, 0.1, -1.0 / 3.0);
        let cuboid = Obstacle::cuboid(Vector3::new(0.3, 0.2, 0.0), Vector3::new(0.1, 0.2, 0.5), 0.08);
        let set = set_to_wire(3, 0.003, &[sphere, cuboid]);
        let mut back = ArrayVec::<Obstacle<3>, MAX_OBSTACLES>::new();
        set_from_wire(&set, &mut back).unwrap();
        assert_eq!(back.as_slice(), &[sphere, cuboid]);
        // The same set is no planar run's: the sphere is off the plane.
        let planar = set_from_wire(&set, &mut ArrayVec::<Obstacle<2>, MAX_OBSTACLES>::new());
        assert!(matches!(planar, Err(ObstacleSetError::Value(0, why)) if why.contains("planar")));
    }

    #[test]
    fn a_planar_obstacle_has_z_zero_on_the_wire() {
        let set = set_to_wire(0, 0.0, &[Obstacle::rectangle(Vec2::new(1.0, 2.0), Vec2::new(3.0, 4.0), 0.1)]);
        let o = &set.obstacles[0];
        assert_eq!((o.position[2], o.velocity[2], o.size[2]), (0.0, 0.0, 0.0));
        for spoil in [
            |s: &mut ObstacleSample| s.position[2] = 1e-9,
            |s: &mut ObstacleSample| s.velocity[2] = -0.5,
            |s: &mut ObstacleSample| s.size[2] = 1.0,
        ] {
            let mut set = set;
            spoil(&mut set.obstacles[0]);
            let planar = set_from_wire(&set, &mut ArrayVec::<Obstacle<2>, MAX_OBSTACLES>::new());
            assert!(matches!(planar, Err(ObstacleSetError::Value(0, _))), "{:?}", set.obstacles[0]);
        }
    }

    #[test]
    fn a_malformed_set_is_an_error() {
        let mut set = set_to_wire::<2>(0, 0.0, &[]);
        set.count = 99;
        assert_eq!(set_from_wire::<2>(&set, &mut ArrayVec::new()), Err(ObstacleSetError::Count(99)));
        let mut set = set_to_wire(0, 0.0, &[Obstacle::disk(Vec2::zeros(), 0.1, 0.2)]);
        set.obstacles[0].kind = 9;
        assert_eq!(set_from_wire::<2>(&set, &mut ArrayVec::new()), Err(ObstacleSetError::Kind(0, 9)));
        for spoil in [
            |s: &mut ObstacleSample| s.position[1] = f64::NAN,
            |s: &mut ObstacleSample| s.soi = s.radius / 2.0,
            |s: &mut ObstacleSample| s.radius = -1.0,
            |s: &mut ObstacleSample| s.velocity[0] = f64::INFINITY,
        ] {
            let mut set = set_to_wire(0, 0.0, &[Obstacle::disk(Vec2::zeros(), 0.1, 0.2)]);
            spoil(&mut set.obstacles[0]);
            assert!(matches!(
                set_from_wire::<2>(&set, &mut ArrayVec::new()),
                Err(ObstacleSetError::Value(0, _))
            ));
        }
    }
}
