//! The picture of a spatial arm's run (docs/architecture.md, "Spatial arms", item 7): its
//! configurations over time, seen from above (x-y) and from the side (x-z), with the
//! obstacles and their SOIs and the desired end-effector path, like the planar
//! configurations picture.

use crate::figures::{
    arm_color, circle, clipped_box, draw_err, legend, Bounds, DESIRED_STROKE, OBSTACLE_FILL, SOI_STROKE,
};
use crate::ReportError;
use arm_model::obstacle::{Core, ObstacleList};
use arm_model::spatial::Vec3;
use arm_model::Vec2;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// What the picture shows.
pub struct SpatialPicture<'a> {
    pub title: &'a str,
    /// Each drawn configuration: the joint origins, base to tip, and its time.
    pub configurations: &'a [(f64, Vec<Vec3>)],
    /// The obstacles at the times they are drawn (one set if they do not move).
    pub obstacles: &'a [ObstacleList<3>],
    /// The desired end-effector path, sampled over the run.
    pub desired: &'a [Vec3],
}

/// The two views: which coordinates each one plots.
const VIEWS: [(&str, usize, usize, &str); 2] = [("top (x-y)", 0, 1, "y (m)"), ("side (x-z)", 0, 2, "z (m)")];

/// Draws both projections side by side in one SVG.
pub fn projections(p: &SpatialPicture, file: &Path) -> Result<PathBuf, ReportError> {
    let e = draw_err(file);
    let (w, h) = (1400u32, 720u32);
    let root = SVGBackend::new(file, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(p.title, ("sans-serif", 20)).map_err(&e)?;
    let panels = root.split_evenly((1, 2));
    for (panel, &(name, a, b, y_desc)) in panels.iter().zip(&VIEWS) {
        let flat = |v: &Vec3| (v[a], v[b]);
        let mut extent: Vec<(f64, f64)> = p.desired.iter().map(flat).collect();
        for (_, joints) in p.configurations {
            extent.extend(joints.iter().map(flat));
        }
        for list in p.obstacles {
            for o in list {
                let (lo, hi) = corners(o.core, o.position);
                let reach = o.soi.max(o.radius);
                extent.push((lo[a] - reach, lo[b] - reach));
                extent.push((hi[a] + reach, hi[b] + reach));
            }
        }
        let view = Bounds::around(extent.into_iter()).equal_aspect(f64::from(w / 2 - 80), f64::from(h - 110));
        let mut chart = ChartBuilder::on(panel)
            .caption(name, ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(view.x.0..view.x.1, view.y.0..view.y.1)
            .map_err(&e)?;
        chart.configure_mesh().x_desc("x (m)").y_desc(y_desc).light_line_style(WHITE).draw().map_err(&e)?;
        for (k, list) in p.obstacles.iter().enumerate() {
            let alpha =
                if p.obstacles.len() > 1 { 0.15 + 0.5 * k as f64 / p.obstacles.len() as f64 } else { 0.6 };
            for o in list {
                let (lo, hi) = corners(o.core, o.position);
                let (lo, hi) = (Vec2::new(lo[a], lo[b]), Vec2::new(hi[a], hi[b]));
                let (body, soi) = match o.core {
                    // A sphere's outline is a circle from every side.
                    Core::Point => (circle(lo, o.radius), circle(lo, o.soi)),
                    Core::Box { .. } => {
                        let grow = Vec2::new(o.soi, o.soi);
                        (clipped_box(lo, hi, &view), clipped_box(lo - grow, hi + grow, &view))
                    }
                };
                chart
                    .draw_series(std::iter::once(Polygon::new(body, OBSTACLE_FILL.mix(alpha).filled())))
                    .map_err(&e)?;
                chart
                    .draw_series(DashedLineSeries::new(soi, 6, 4, SOI_STROKE.stroke_width(1)))
                    .map_err(&e)?;
            }
        }
        chart
            .draw_series(LineSeries::new(p.desired.iter().map(flat), DESIRED_STROKE.stroke_width(2)))
            .map_err(&e)?
            .label("desired end-effector path")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], DESIRED_STROKE.stroke_width(2)));
        let n = p.configurations.len();
        for (i, (_, joints)) in p.configurations.iter().enumerate() {
            chart
                .draw_series(LineSeries::new(joints.iter().map(flat), arm_color(i, n).stroke_width(2)))
                .map_err(&e)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft, file)?;
    }
    root.present().map_err(&e)?;
    Ok(file.to_path_buf())
}

/// A core's lowest and highest corners (a point's are itself).
fn corners(core: Core<3>, position: Vec3) -> (Vec3, Vec3) {
    match core {
        Core::Point => (position, position),
        Core::Box { size } => (position, position + size),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arm_model::obstacle::Obstacle;

    /// Both views are drawn, each with the arm, the path and the obstacles' bodies and SOIs.
    #[test]
    fn both_views_show_the_arm_the_path_and_the_obstacles() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("configurations.svg");
        let arm = vec![Vec3::new(0.0, 0.0, 0.3), Vec3::new(0.2, 0.1, 0.6), Vec3::new(0.5, 0.0, 0.5)];
        let mut list = ObstacleList::<3>::new();
        list.push(Obstacle::sphere(Vec3::new(0.3, 0.3, 0.6), 0.05, 0.15));
        list.push(Obstacle::cuboid(Vec3::new(0.0, -0.5, 0.0), Vec3::new(0.3, 0.3, 0.3), 0.05));
        let desired: Vec<Vec3> = (0..50).map(|k| Vec3::new(0.5, 0.01 * k as f64, 0.5)).collect();
        let picture = SpatialPicture {
            title: "test",
            configurations: &[(0.0, arm.clone()), (1.0, arm)],
            obstacles: &[list],
            desired: &desired,
        };
        projections(&picture, &file).unwrap();
        let svg = std::fs::read_to_string(&file).unwrap();
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let text: Vec<&str> = doc.descendants().filter_map(|n| n.text()).collect();
        assert!(
            text.iter().any(|t| t.contains("top (x-y)")) && text.iter().any(|t| t.contains("side (x-z)"))
        );
        let fill = format!("#{:02X}{:02X}{:02X}", OBSTACLE_FILL.0, OBSTACLE_FILL.1, OBSTACLE_FILL.2);
        let bodies = doc
            .descendants()
            .filter(|n| n.attribute("fill").is_some_and(|f| f.eq_ignore_ascii_case(&fill)))
            .count();
        assert_eq!(bodies, 4, "a sphere and a box in each view");
        let green = format!("#{:02X}{:02X}{:02X}", DESIRED_STROKE.0, DESIRED_STROKE.1, DESIRED_STROKE.2);
        let paths = doc
            .descendants()
            .filter(|n| n.attribute("stroke").is_some_and(|f| f.eq_ignore_ascii_case(&green)))
            .count();
        assert!(paths >= 2, "the desired path in both views");
    }
}
