//! `safety.svg`: each link's clearance to the nearest obstacle, and the active
//! constraints c against the redundancy r, over the run.

use super::*;

/// Clearance of every link to the nearest true obstacle surface, per row.
pub fn link_clearances(run: &RunData) -> Vec<(f64, Vec<f64>)> {
    with_links!(run.scenario.links(), N => link_clearances_n::<N>(run)).unwrap_or_default()
}

fn link_clearances_n<const N: usize>(run: &RunData) -> Vec<(f64, Vec<f64>)> {
    let lengths: [f64; N] = run.scenario.lengths();
    let mut obstacles = ObstacleList::new();
    let mut pairs = Pairs::<N>::new();
    let stride = run.rows.len().div_ceil(3000).max(1);
    run.rows
        .iter()
        .step_by(stride)
        .map(|r| {
            run.scenario.obstacles_at(r.t, &mut obstacles);
            let q = Joints::<N>::from_column_slice(&r.theta);
            link_obstacle_pairs(
                &Pose::new(&lengths, &q),
                &Joints::zeros(),
                &obstacles,
                SoiGrowth::NONE,
                &mut pairs,
            );
            let per_link = (0..N)
                .map(|i| {
                    pairs.iter().filter(|p| p.link == i).map(|p| p.clearance).fold(f64::INFINITY, f64::min)
                })
                .collect();
            (r.t, per_link)
        })
        .collect()
}

/// Clearance per link with the zero line; active constraints with the r line; the abort
/// time marked on both.
pub fn safety(run: &RunData, file: &Path) -> Result<PathBuf, ReportError> {
    let e = draw_err(file);
    let root = SVGBackend::new(file, (900, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let (top, bottom) = root.split_vertically(420);
    let t_end = run.rows.last().map_or(0.0, |r| r.t);
    let name = &run.scenario.name;
    let abort = run.abort_time();

    let clear = link_clearances(run);
    let links = run.scenario.links();
    let y = range(clear.iter().flat_map(|(_, c)| c.iter().copied()).chain([0.0]));
    let y = (y.0, y.1.min(y.0.max(0.0) + 3.0));
    let mut chart = time_chart(
        &top,
        &format!("{name}: clearance of each link to the obstacles"),
        "clearance (m)",
        t_end,
        y,
        file,
    )?;
    for link in 0..links {
        let c = LINK_COLORS[link % LINK_COLORS.len()];
        let pts: Vec<(f64, f64)> =
            clear.iter().map(|(t, v)| (*t, v[link].min(y.1))).filter(|p| p.1.is_finite()).collect();
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(&e)?
            .label(format!("link {}", link + 1))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart.draw_series(LineSeries::new([(0.0, 0.0), (t_end, 0.0)], BLACK.stroke_width(1))).map_err(&e)?;
    if let Some(t) = abort {
        chart.draw_series(LineSeries::new([(t, y.0), (t, y.1)], ABORT_STROKE.stroke_width(2))).map_err(&e)?;
    }
    legend(&mut chart, SeriesLabelPosition::MiddleRight, file)?;

    let r = run.scenario.redundancy() as f64;
    let c_max = run.rows.iter().map(|x| x.active).max().unwrap_or(0) as f64;
    let mut chart = time_chart(
        &bottom,
        "active constraints c, and the redundancy r",
        "c",
        t_end,
        (0.0, c_max.max(r) + 0.5),
        file,
    )?;
    let steps: Vec<(f64, f64)> = run.rows.iter().map(|x| (x.t, f64::from(x.active))).collect();
    chart
        .draw_series(LineSeries::new(steps, ACTUAL_STROKE.stroke_width(2)))
        .map_err(&e)?
        .label("active constraints c")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ACTUAL_STROKE.stroke_width(2)));
    chart
        .draw_series(DashedLineSeries::new([(0.0, r), (t_end, r)], 8, 4, ABORT_STROKE.stroke_width(1)))
        .map_err(&e)?
        .label(format!("r = {r}"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ABORT_STROKE));
    if let Some(t) = abort {
        chart
            .draw_series(LineSeries::new([(t, 0.0), (t, c_max.max(r) + 0.5)], ABORT_STROKE.stroke_width(2)))
            .map_err(&e)?
            .label(format!("abort at {t:.3} s"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ABORT_STROKE.stroke_width(2)));
    }
    legend(&mut chart, SeriesLabelPosition::MiddleRight, file)?;
    root.present().map_err(&e)?;
    Ok(file.to_path_buf())
}
