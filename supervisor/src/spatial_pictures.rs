//! A spatial run's pictures (`configurations.svg`, and `equalities.svg` for a scenario
//! with equality constraints), drawn from its `trajectory.csv` once the run is over,
//! and again by `supervisor report DIR`: the file holds every angle bit for bit, so
//! both draw the same picture; then `latency.svg` and `index.html`, the `report` crate's
//! as a planar run's. (A planar run's pictures are all the `report` crate's.)

use arm_model::equality::MAX_EQUALITIES;
use arm_model::links::Kinematics;
use arm_model::monitor::{Observation, SafetyMonitor};
use arm_model::obstacle::ObstacleList;
use arm_model::spatial::{SpatialArm, Vec3};
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::{with_links, Joints, MAX_LINKS};
use recording::results::SUMMARY_JSON;
use recording::trajectory::{padded_slice, read_trajectory, TRAJECTORY_CSV};
use report::spatial_figures::SpatialPicture;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    #[error("{0} joints are not supported (4 to 8)")]
    Joints(usize),
    #[error("{0}")]
    Rows(String),
    #[error("drawing the pictures: {0}")]
    Draw(#[from] report::ReportError),
    #[error("{0}")]
    Summary(String),
}

/// Draws the pictures of the spatial run of `s` in `dir` from its `trajectory.csv`
/// (and `latency.svg` from its histograms), then its `index.html` from `summary.json`,
/// as a planar run's; the files written.
pub fn draw(s: &SpatialScenario, dir: &Path) -> Result<Vec<PathBuf>, PictureError> {
    let mut written =
        with_links!(s.joints(), N => draw_n::<N>(s, dir)).unwrap_or(Err(PictureError::Joints(s.joints())))?;
    written.extend(report::latency_picture(dir)?);
    let path = dir.join(SUMMARY_JSON);
    let summary = std::fs::read_to_string(&path)
        .map_err(|e| e.to_string())
        .and_then(|text| serde_json::from_str(&text).map_err(|e| e.to_string()))
        .map_err(|e| PictureError::Summary(format!("{}: {e}", path.display())))?;
    written.push(report::html::index(&s.name, &s.description, &summary, &written, dir)?);
    Ok(written)
}

fn draw_n<const N: usize>(s: &SpatialScenario, dir: &Path) -> Result<Vec<PathBuf>, PictureError> {
    let mut monitor = SafetyMonitor::<N, 3, SpatialArm<N>>::of_spatial(s).ok_or(PictureError::Joints(N))?;
    let mut pictures = Pictures::new(s);
    let path = dir.join(TRAJECTORY_CSV);
    let rows = |e: String| PictureError::Rows(format!("{}: {e}", path.display()));
    let file = std::fs::File::open(&path).map_err(|e| rows(e.to_string()))?;
    let mut wrong = None;
    read_trajectory(std::io::BufReader::new(file), |r| {
        if r.links != N || r.dims != 3 {
            wrong.get_or_insert((r.links, r.dims));
            return;
        }
        let (q, qd) =
            (Joints::<N>::from_column_slice(r.theta()), Joints::<N>::from_column_slice(r.theta_dot()));
        // The equality values are the angles' alone: no obstacle is needed to see them.
        pictures.row(r.t, q.as_slice(), &monitor.observe(r.t, &q, &qd, &[]));
    })
    .map_err(rows)?;
    if let Some((links, dims)) = wrong {
        return Err(rows(format!("rows of {links} joints in {dims} dimensions in a run of {N} in 3")));
    }
    pictures.draw(s, dir)
}

/// What a spatial run's pictures are drawn from, gathered row by row as the run goes or
/// from its `trajectory.csv` afterwards (`report`): room made at the start, so a row
/// allocates nothing.
struct Pictures {
    stride: u64,
    k: u64,
    /// The configurations to draw: time and joint angles (the first `n`).
    drawn: Vec<(f64, [f64; MAX_LINKS])>,
    /// Each equality constraint's Z and Z_d, every `z_stride` rows, for `equalities.svg`.
    z_series: Vec<(f64, [f64; MAX_EQUALITIES], [f64; MAX_EQUALITIES])>,
    z_stride: u64,
    last: Option<(f64, [f64; MAX_LINKS])>,
}

/// A spatial run's picture of its equality constraints, Z against Z_d (when it has any).
pub const EQUALITIES_SVG: &str = "equalities.svg";
/// Points of each equality constraint drawn there.
const Z_POINTS: usize = 2000;

impl Pictures {
    fn new(s: &SpatialScenario) -> Pictures {
        Pictures {
            // Some thirty configurations for the picture, and the last.
            stride: (s.cycles() / 29).max(1),
            k: 0,
            // Thirty over the planned run, a braking tail's and the last: room for all.
            drawn: Vec::with_capacity(64),
            // At most Z_POINTS points of each equality constraint over the planned run,
            // and room now for those and a braking tail's.
            z_series: Vec::with_capacity(if s.equality.is_empty() { 0 } else { Z_POINTS + Z_POINTS / 2 }),
            z_stride: s.cycles().div_ceil(Z_POINTS as u64).max(1),
            last: None,
        }
    }

    /// Takes the row at `t` of angles `q`, where the equality constraints were as `seen` says.
    fn row(&mut self, t: f64, q: &[f64], seen: &Observation) {
        if self.k.is_multiple_of(self.stride) && self.drawn.len() < self.drawn.capacity() {
            self.drawn.push((t, padded_slice(q)));
        }
        if self.k.is_multiple_of(self.z_stride) && self.z_series.len() < self.z_series.capacity() {
            self.z_series.push((t, seen.z, seen.z_d));
        }
        self.last = Some((t, padded_slice(q)));
        self.k += 1;
    }

    /// `configurations.svg`, and `equalities.svg` for a scenario with equality
    /// constraints, in `dir`; the files written.
    fn draw(mut self, s: &SpatialScenario, dir: &Path) -> Result<Vec<PathBuf>, PictureError> {
        let last_t = self.last.map_or(0.0, |l| l.0);
        if let Some((t, q)) = self.last.take() {
            if self.drawn.last().map(|d| d.0) != Some(t) {
                self.drawn.push((t, q));
            }
        }
        let n = s.joints();
        let drawn: Vec<(f64, Vec<Vec3>)> =
            self.drawn.iter().map(|(t, q)| (*t, joint_points(s, &q[..n]))).collect();
        let moving =
            s.sphere.iter().any(|o| !o.centre.is_fixed()) || s.boxes.iter().any(|o| !o.corner.is_fixed());
        let times: Vec<f64> = if moving { drawn.iter().map(|d| d.0).collect() } else { vec![0.0] };
        let obstacles: Vec<ObstacleList<3>> = times
            .iter()
            .map(|&t| {
                let mut list = ObstacleList::new();
                s.obstacles_at(t, &mut list);
                list
            })
            .collect();
        let desired: Vec<Vec3> =
            (0..=400).map(|i| s.desired.sample(s.duration_s * i as f64 / 400.0).p).collect();
        let every = drawn.get(1).map_or(0.0, |d| d.0 - drawn[0].0);
        let title = format!("{}: the arm every {every:.2} s, light to dark", s.name);
        let picture = SpatialPicture {
            title: &title,
            configurations: &drawn,
            obstacles: &obstacles,
            desired: &desired,
        };
        let mut written = vec![dir.join("configurations.svg")];
        report::spatial_figures::projections(&picture, &written[0])?;
        let panels: Vec<_> = s
            .equality_tasks()
            .take(MAX_EQUALITIES)
            .enumerate()
            .map(|(i, task)| {
                let actual = self.z_series.iter().map(|p| (p.0, p.1[i])).collect();
                let desired = self.z_series.iter().map(|p| (p.0, p.2[i])).collect();
                report::figures::equality_panel(&s.name, i, &task.function, actual, desired)
            })
            .collect();
        if !panels.is_empty() {
            written.push(dir.join(EQUALITIES_SVG));
            report::figures::time_panels(panels, last_t, &written[1])?;
        }
        Ok(written)
    }
}

/// The joint origins, base to tip, of configuration `q`.
fn joint_points(s: &SpatialScenario, q: &[f64]) -> Vec<Vec3> {
    with_links!(s.joints(), N => {
        s.spatial_arm::<N>().map(|arm| {
            let pose = arm.pose(&Joints::<N>::from_fn(|i, _| q[i]));
            let mut points: Vec<Vec3> = pose.origin.to_vec();
            points.push(pose.tip);
            points
        })
    })
    .flatten()
    .unwrap_or_default()
}
