//! The `/scene` channel: the arm, the obstacles with their SOIs and the target as
//! Foxglove scene entities, refilled in place every [`super::SCENE_PERIOD_NS`] of sim
//! time.

use super::*;

pub(super) const FRAME: &str = "world";

pub(super) fn rgba(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

pub(super) fn at(x: f64, y: f64, z: f64) -> Option<Pose> {
    Some(Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
    })
}

/// An infinite side (a quadrant) is drawn this long.
const DRAWN_INFINITY_M: f64 = 20.0;

impl Encoder {
    /// The arm as a line strip with its joints, the obstacles, their SOIs and the target:
    /// refilled in place, so a scene allocates nothing once the first is built.
    pub(super) fn scene(&mut self, c: &Cycle, ns: u64, out: &mut impl FnMut(Topic, u64, &[u8])) {
        let r = &c.record;
        let mut scene = std::mem::take(&mut self.scene);
        if scene.entities.is_empty() {
            scene.entities = ["arm", "target", "obstacles", "soi"]
                .map(|id| SceneEntity { frame_id: FRAME.into(), id: id.into(), ..Default::default() })
                .into();
            scene.entities[0].lines.push(LinePrimitive {
                r#type: line_primitive::Type::LineStrip as i32,
                pose: at(0.0, 0.0, 0.0),
                thickness: 6.0,
                scale_invariant: true,
                ..Default::default()
            });
        }
        for e in &mut scene.entities {
            e.timestamp = stamp(ns);
            e.spheres.clear();
            e.cylinders.clear();
            e.cubes.clear();
        }
        if let [arm, target, obstacles, soi] = scene.entities.as_mut_slice() {
            let points = &c.points[..=r.links];
            let line = &mut arm.lines[0];
            line.points.clear();
            line.points.extend(points.iter().map(|p| Point3 { x: p[0], y: p[1], z: p[2] }));
            line.color = if r.tracking { rgba(0.2, 0.4, 0.9, 1.0) } else { rgba(0.9, 0.2, 0.2, 1.0) };
            arm.spheres.extend(points.iter().map(|p| SpherePrimitive {
                pose: at(p[0], p[1], p[2]),
                size: Some(Vector3 { x: 0.06, y: 0.06, z: 0.06 }),
                color: rgba(0.1, 0.1, 0.1, 1.0),
            }));
            target.spheres.push(SpherePrimitive {
                pose: at(r.x_d[0], r.x_d[1], r.x_d[2]),
                size: Some(Vector3 { x: 0.08, y: 0.08, z: 0.08 }),
                color: rgba(0.1, 0.7, 0.2, 1.0),
            });
            let (solid, zone) = (rgba(0.8, 0.2, 0.1, 0.9), rgba(1.0, 0.6, 0.1, 0.25));
            // The obstacles of this instant, as the controller was given them.
            for o in c.obstacles() {
                match o.core {
                    Core::Point if self.spatial => {
                        obstacles.spheres.push(ball(o, o.radius, solid));
                        soi.spheres.push(ball(o, o.soi, zone));
                    }
                    Core::Box { size } if self.spatial => {
                        obstacles.cubes.push(solid_box(o, size.into(), 0.0, solid));
                        soi.cubes.push(solid_box(o, size.into(), o.soi, zone));
                    }
                    Core::Point => {
                        obstacles.cylinders.push(disk(o, o.radius, -0.01, solid));
                        soi.cylinders.push(disk(o, o.soi, -0.02, zone));
                    }
                    Core::Box { size } => {
                        obstacles.cubes.push(rectangle(o, [size.x, size.y], 0.0, solid));
                        soi.cubes.push(rectangle(o, [size.x, size.y], o.soi, zone));
                    }
                }
            }
        }
        self.emit(Topic::Scene, ns, &scene, out);
        self.scene = scene;
    }
}

/// A sphere of `radius` about a spatial obstacle's centre.
fn ball(o: &Obstacle<3>, radius: f64, color: Option<Color>) -> SpherePrimitive {
    let d = 2.0 * radius;
    SpherePrimitive {
        pose: at(o.position.x, o.position.y, o.position.z),
        size: Some(Vector3 { x: d, y: d, z: d }),
        color,
    }
}

/// A box (grown by `by` on every side); infinite sides drawn long.
fn solid_box(o: &Obstacle<3>, size: [f64; 3], by: f64, color: Option<Color>) -> CubePrimitive {
    let side = |s: f64| if s.is_finite() { s } else { DRAWN_INFINITY_M } + 2.0 * by;
    let [w, h, d] = size.map(side);
    let p = o.position;
    CubePrimitive {
        pose: at(p.x - by + w / 2.0, p.y - by + h / 2.0, p.z - by + d / 2.0),
        size: Some(Vector3 { x: w, y: h, z: d }),
        color,
    }
}

/// A disk as a flat cylinder, below the arm's plane so the arm stays visible.
fn disk(o: &Obstacle<3>, radius: f64, z: f64, color: Option<Color>) -> CylinderPrimitive {
    let d = 2.0 * radius;
    CylinderPrimitive {
        pose: at(o.position.x, o.position.y, z),
        size: Some(Vector3 { x: d, y: d, z: 0.005 }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color,
    }
}

/// A rectangle (grown by `by` on every side) as a flat box; infinite sides drawn long.
fn rectangle(o: &Obstacle<3>, size: [f64; 2], by: f64, color: Option<Color>) -> CubePrimitive {
    let side = |s: f64| if s.is_finite() { s } else { DRAWN_INFINITY_M } + 2.0 * by;
    let (w, h) = (side(size[0]), side(size[1]));
    CubePrimitive {
        pose: at(o.position.x - by + w / 2.0, o.position.y - by + h / 2.0, -0.01 - by.min(0.01)),
        size: Some(Vector3 { x: w, y: h, z: 0.005 }),
        color,
    }
}
