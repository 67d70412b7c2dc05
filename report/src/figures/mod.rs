//! The SVG pictures of a run. Colours are constants so that tests (and readers of the
//! SVG) can tell the elements apart.

use crate::hgrm::Distribution;
use crate::run_data::{Row, RunData};
use crate::ReportError;
use arm_model::constraints::{link_obstacle_pairs, Pairs, SoiGrowth};
use arm_model::equality::KinematicFunction;
use arm_model::kinematics::{PlanarArm, Pose};
use arm_model::links::Kinematics;
use arm_model::obstacle::{Core, ObstacleList};
use arm_model::{with_links, Joints, Vec2};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

mod clearance;
mod timing;

pub use clearance::{link_clearances, safety};
pub use timing::{latency, timeline, Timeline};

pub const OBSTACLE_FILL: RGBColor = RGBColor(205, 92, 92);
pub const SOI_STROKE: RGBColor = RGBColor(230, 140, 0);
pub const DESIRED_STROKE: RGBColor = RGBColor(0, 150, 60);
pub const ACTUAL_STROKE: RGBColor = RGBColor(30, 80, 200);
pub const ABORT_STROKE: RGBColor = RGBColor(220, 0, 0);
/// Most configurations drawn in one picture.
pub const MAX_CONFIGURATIONS: usize = 30;

/// The arm's colour for configuration `i` of `n`: light at the start, dark at the end.
pub fn arm_color(i: usize, n: usize) -> RGBColor {
    let f = if n <= 1 { 1.0 } else { i as f64 / (n - 1) as f64 };
    let mix = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    RGBColor(mix(170.0, 10.0), mix(190.0, 30.0), mix(230.0, 110.0))
}

/// Line colours for per-link series.
const LINK_COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(23, 190, 207),
];

pub(crate) fn draw_err<E: std::fmt::Debug>(file: &Path) -> impl Fn(E) -> ReportError + '_ {
    move |e| ReportError::Draw { file: file.display().to_string(), message: format!("{e:?}") }
}

/// The series legend every chart uses: a framed, lightly filled box.
pub(crate) fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
    file: &Path,
) -> Result<(), ReportError> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(draw_err(file))
}

/// The rows drawn in the configuration picture: every `stride`-th and the last.
pub fn drawn_rows(rows: &[Row]) -> Vec<&Row> {
    if rows.is_empty() {
        return Vec::new();
    }
    let stride = rows.len().div_ceil(MAX_CONFIGURATIONS - 1).max(1);
    let mut drawn: Vec<&Row> = rows.iter().step_by(stride).collect();
    if drawn.last().map(|r| r.t) != rows.last().map(|r| r.t) {
        drawn.push(&rows[rows.len() - 1]);
    }
    drawn
}

fn joint_points(lengths: &[f64], theta: &[f64]) -> Vec<(f64, f64)> {
    let mut pts = vec![(0.0, 0.0)];
    let (mut x, mut y, mut phi) = (0.0, 0.0, 0.0);
    for (l, th) in lengths.iter().zip(theta) {
        phi += th;
        x += l * phi.cos();
        y += l * phi.sin();
        pts.push((x, y));
    }
    pts
}

pub(crate) fn circle(c: Vec2, r: f64) -> Vec<(f64, f64)> {
    (0..=72)
        .map(|k| k as f64 * std::f64::consts::TAU / 72.0)
        .map(|a| (c.x + r * a.cos(), c.y + r * a.sin()))
        .collect()
}

/// Corners of a box clipped to the view.
pub(crate) fn clipped_box(lo: Vec2, hi: Vec2, view: &Bounds) -> Vec<(f64, f64)> {
    let (x0, x1) = (lo.x.max(view.x.0 - 1.0), hi.x.min(view.x.1 + 1.0));
    let (y0, y1) = (lo.y.max(view.y.0 - 1.0), hi.y.min(view.y.1 + 1.0));
    vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Bounds {
    pub(crate) x: (f64, f64),
    pub(crate) y: (f64, f64),
}

impl Bounds {
    pub(crate) fn around(points: impl Iterator<Item = (f64, f64)>) -> Bounds {
        let mut b = Bounds { x: (f64::INFINITY, f64::NEG_INFINITY), y: (f64::INFINITY, f64::NEG_INFINITY) };
        for (x, y) in points.filter(|(x, y)| plottable(*x) && plottable(*y)) {
            b.x = (b.x.0.min(x), b.x.1.max(x));
            b.y = (b.y.0.min(y), b.y.1.max(y));
        }
        b
    }

    /// Padded, and widened so one metre is as long on both axes of a `w` x `h` plot.
    pub(crate) fn equal_aspect(self, w: f64, h: f64) -> Bounds {
        let pad = 0.08 * (self.x.1 - self.x.0).max(self.y.1 - self.y.0).max(0.5);
        let (mut x, mut y) = ((self.x.0 - pad, self.x.1 + pad), (self.y.0 - pad, self.y.1 + pad));
        let (dx, dy) = (x.1 - x.0, y.1 - y.0);
        if dx / dy < w / h {
            let grow = (dy * w / h - dx) / 2.0;
            x = (x.0 - grow, x.1 + grow);
        } else {
            let grow = (dx * h / w - dy) / 2.0;
            y = (y.0 - grow, y.1 + grow);
        }
        Bounds { x, y }
    }
}

/// The arm every few cycles over the run, like the paper's Figures 4a-7a.
pub fn configurations(run: &RunData, file: &Path) -> Result<PathBuf, ReportError> {
    let s = &run.scenario;
    let lengths: Vec<f64> = s.arm.links.iter().map(|l| l.length_m).collect();
    let drawn = drawn_rows(&run.rows);
    let moving =
        s.disk.iter().any(|d| !d.centre.is_fixed()) || s.rectangle.iter().any(|r| !r.corner.is_fixed());
    let obstacle_times: Vec<f64> = if moving { drawn.iter().map(|r| r.t).collect() } else { vec![0.0] };
    let desired: Vec<(f64, f64)> =
        (0..=400).map(|k| s.desired.sample(s.duration_s * k as f64 / 400.0).p).map(|p| (p.x, p.y)).collect();

    let mut list = ObstacleList::new();
    let mut extent: Vec<(f64, f64)> = desired.clone();
    for r in &drawn {
        extent.extend(joint_points(&lengths, &r.theta));
    }
    for &t in &obstacle_times {
        s.obstacles_at(t, &mut list);
        for o in &list {
            let reach = o.soi.max(o.radius);
            let (lo, hi) = match o.core {
                Core::Point => (o.position, o.position),
                Core::Box { size } => (o.position, o.position + size),
            };
            extent.push((lo.x - reach, lo.y - reach));
            extent.push((hi.x + reach, hi.y + reach));
        }
    }
    let (w, h) = (900u32, 760u32);
    let view = Bounds::around(extent.into_iter()).equal_aspect(f64::from(w - 80), f64::from(h - 90));

    let root = SVGBackend::new(file, (w, h)).into_drawing_area();
    let e = draw_err(file);
    root.fill(&WHITE).map_err(&e)?;
    let every = drawn.get(1).map_or(0.0, |r| r.t - drawn[0].t);
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{}: the arm every {every:.2} s, light to dark", s.name), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(view.x.0..view.x.1, view.y.0..view.y.1)
        .map_err(&e)?;
    chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").light_line_style(WHITE).draw().map_err(&e)?;

    for (k, &t) in obstacle_times.iter().enumerate() {
        s.obstacles_at(t, &mut list);
        let alpha = if moving { 0.15 + 0.5 * k as f64 / obstacle_times.len().max(1) as f64 } else { 0.6 };
        for o in &list {
            let (body, soi) = match o.core {
                Core::Point => (circle(o.position, o.radius), circle(o.position, o.soi)),
                Core::Box { size } => {
                    let (lo, hi) = (o.position, o.position + size);
                    let grow = Vec2::new(o.soi, o.soi);
                    (clipped_box(lo, hi, &view), clipped_box(lo - grow, hi + grow, &view))
                }
            };
            chart
                .draw_series(std::iter::once(Polygon::new(body, OBSTACLE_FILL.mix(alpha).filled())))
                .map_err(&e)?;
            chart.draw_series(DashedLineSeries::new(soi, 6, 4, SOI_STROKE.stroke_width(1))).map_err(&e)?;
        }
    }
    chart
        .draw_series(LineSeries::new(desired, DESIRED_STROKE.stroke_width(2)))
        .map_err(&e)?
        .label("desired end-effector path")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], DESIRED_STROKE.stroke_width(2)));
    for (i, r) in drawn.iter().enumerate() {
        let c = arm_color(i, drawn.len());
        chart
            .draw_series(LineSeries::new(joint_points(&lengths, &r.theta), c.stroke_width(2)))
            .map_err(&e)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft, file)?;
    root.present().map_err(&e)?;
    Ok(file.to_path_buf())
}

/// The centre and radius of the desired path, when it is a circle.
fn circular(run: &RunData) -> Option<(Vec2, f64)> {
    let arm_model::path::Trajectory::Sine(d) = &run.scenario.desired else { return None };
    let (a, b) = (Vec2::from(d.sin_amp), Vec2::from(d.cos_amp));
    let r = a.norm();
    (r > 0.0 && (b.norm() - r).abs() < 1e-9 * r && a.dot(&b).abs() < 1e-9 * r * r)
        .then(|| (Vec2::from(d.offset), r))
}

type TimeChart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn time_chart<'a, 'b: 'a>(
    area: &'a DrawingArea<SVGBackend<'b>, Shift>,
    title: &str,
    y_desc: &str,
    t_end: f64,
    y: (f64, f64),
    file: &Path,
) -> Result<TimeChart<'a, 'b>, ReportError> {
    let e = draw_err(file);
    // No plottable value at all (a run aborted before its first row): an empty axis,
    // not an infinite one, which plotters' tick search never gets to the end of.
    let y = if y.0.is_finite() && y.1.is_finite() && y.0 <= y.1 { y } else { (0.0, 1.0) };
    let pad = ((y.1 - y.0) * 0.08).max(1e-3);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..t_end.max(1e-3), (y.0 - pad)..(y.1 + pad))
        .map_err(&e)?;
    chart.configure_mesh().x_desc("t (s)").y_desc(y_desc).draw().map_err(&e)?;
    Ok(chart)
}

/// Values beyond this never span an axis: plotters' tick search does not end on spans
/// that overflow, and a record may hold anything a faulty driver published.
const PLOTTABLE: f64 = 1e9;

fn plottable(v: f64) -> bool {
    v.is_finite() && v.abs() <= PLOTTABLE
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values
        .filter(|v| plottable(*v))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// (title, y label, actual, desired) of one panel of value against time.
pub type Panel = (String, &'static str, Vec<(f64, f64)>, Vec<(f64, f64)>);

/// Each equality constraint's Z = g(theta) against Z_d(t), from the recorded angles.
fn equality_panels(run: &RunData) -> Vec<Panel> {
    with_links!(run.scenario.links(), N => equality_panels_n::<N>(run)).unwrap_or_default()
}

fn equality_panels_n<const N: usize>(run: &RunData) -> Vec<Panel> {
    let arm = PlanarArm::<N> { lengths: run.scenario.lengths() };
    run.scenario
        .equality_tasks()
        .enumerate()
        .map(|(i, task)| {
            let actual = run
                .rows
                .iter()
                .map(|r| {
                    let q = Joints::<N>::from_column_slice(&r.theta);
                    (r.t, task.function.evaluate(&arm.pose(&q), &q).z)
                })
                .collect();
            let desired = run.rows.iter().map(|r| (r.t, task.desired.sample(r.t).p[0])).collect();
            equality_panel(&run.scenario.name, i, &task.function, actual, desired)
        })
        .collect()
}

/// The panel of a run's equality constraint `i` (0-based): Z against Z_d over time.
pub fn equality_panel(
    scenario: &str,
    i: usize,
    function: &KinematicFunction,
    actual: Vec<(f64, f64)>,
    desired: Vec<(f64, f64)>,
) -> Panel {
    let unit =
        if matches!(function, KinematicFunction::PointCoordinate { .. }) { "Z (m)" } else { "Z (rad)" };
    (format!("{scenario}: equality constraint Z{}, {function}", i + 1), unit, actual, desired)
}

/// The end-effector coordinate (or path radius) against its desired value, like the
/// paper's Figures 4b-7b; then each equality constraint's Z against Z_d.
pub fn tracking(run: &RunData, file: &Path) -> Result<PathBuf, ReportError> {
    let t_end = run.rows.last().map_or(0.0, |r| r.t);
    let name = &run.scenario.name;
    let mut panels: Vec<Panel> = match circular(run) {
        Some((c, _)) => {
            let radius = |p: [f64; 2]| (Vec2::from(p) - c).norm();
            vec![(
                format!("{name}: radius of the end-effector path about ({:.2}, {:.2})", c.x, c.y),
                "radius (m)",
                run.rows.iter().map(|r| (r.t, radius(r.x))).collect(),
                run.rows.iter().map(|r| (r.t, radius(r.x_d))).collect(),
            )]
        }
        None => (0..2)
            .map(|k| {
                (
                    format!("{name}: end-effector X{}", k + 1),
                    if k == 0 { "X1 (m)" } else { "X2 (m)" },
                    run.rows.iter().map(|r| (r.t, r.x[k])).collect(),
                    run.rows.iter().map(|r| (r.t, r.x_d[k])).collect(),
                )
            })
            .collect(),
    };
    panels.extend(equality_panels(run));
    time_panels(panels, t_end, file)
}

/// Panels of values against their desired values over `t_end` seconds, one above the
/// other (at least two panels' height): `tracking.svg`'s, and a spatial run's
/// equality constraints'.
pub fn time_panels(panels: Vec<Panel>, t_end: f64, file: &Path) -> Result<PathBuf, ReportError> {
    let e = draw_err(file);
    let height = 320 * panels.len().max(2) as u32;
    let root = SVGBackend::new(file, (900, height)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (area, (title, y_desc, actual, desired)) in areas.iter().zip(panels) {
        let y = range(actual.iter().chain(&desired).map(|p| p.1));
        let mut chart = time_chart(area, &title, y_desc, t_end, y, file)?;
        chart
            .draw_series(DashedLineSeries::new(desired, 8, 4, DESIRED_STROKE.stroke_width(2)))
            .map_err(&e)?
            .label("desired")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], DESIRED_STROKE.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(actual, ACTUAL_STROKE.stroke_width(1)))
            .map_err(&e)?
            .label("actual")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ACTUAL_STROKE));
        legend(&mut chart, SeriesLabelPosition::MiddleRight, file)?;
    }
    root.present().map_err(&e)?;
    Ok(file.to_path_buf())
}

/// Points drawn per line of [`torques`]: more gains nothing on 900 pixels.
const TORQUE_POINTS: usize = 3000;

/// A replay: each joint's recorded torque (solid) and this build's (dashed) against
/// time, one panel per joint. `recorded` and `replayed` are (t, torque per joint).
pub fn torques(
    recorded: &[(f64, Vec<f64>)],
    replayed: &[(f64, Vec<f64>)],
    title: &str,
    file: &Path,
) -> Result<PathBuf, ReportError> {
    let e = draw_err(file);
    let joints = recorded.first().map_or(0, |r| r.1.len()).max(1);
    let root = SVGBackend::new(file, (900, 180 * joints as u32 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let (head, body) = root.split_vertically(40);
    head.titled(title, ("sans-serif", 20)).map_err(&e)?;
    let t_end = recorded.last().map_or(0.0, |r| r.0);
    let stride = recorded.len().div_ceil(TORQUE_POINTS).max(1);
    let line = |rows: &[(f64, Vec<f64>)], j: usize| -> Vec<(f64, f64)> {
        rows.iter().step_by(stride).filter_map(|(t, tau)| tau.get(j).map(|v| (*t, *v))).collect()
    };
    for (j, area) in body.split_evenly((joints, 1)).iter().enumerate() {
        let (rec, rep) = (line(recorded, j), line(replayed, j));
        let y = range(rec.iter().chain(&rep).map(|p| p.1));
        let mut chart = time_chart(area, &format!("joint {}", j + 1), "tau (N m)", t_end, y, file)?;
        chart
            .draw_series(LineSeries::new(rec, ACTUAL_STROKE.stroke_width(2)))
            .map_err(&e)?
            .label("recorded")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ACTUAL_STROKE.stroke_width(2)));
        chart
            .draw_series(DashedLineSeries::new(rep, 6, 4, DESIRED_STROKE.stroke_width(2)))
            .map_err(&e)?
            .label("replayed")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], DESIRED_STROKE.stroke_width(2)));
        legend(&mut chart, SeriesLabelPosition::UpperRight, file)?;
    }
    root.present().map_err(&e)?;
    Ok(file.to_path_buf())
}
