//! The timing pictures: latency distributions (`latency.svg`, the latency tool's
//! comparison) and per-cycle timelines.

use super::*;

/// Percentile distributions, log scale on both axes: x is 1/(1 - percentile).
///
/// A name "series metric" (the latency tool's "stack_hybrid rtt") takes its colour
/// from the series and its dash from the metric, so that fifteen lines stay apart; the
/// key sits beside the plot, not over it.
pub fn latency(series: &[Distribution], title: &str, file: &Path) -> Result<PathBuf, ReportError> {
    let e = draw_err(file);
    let root = SVGBackend::new(file, (1100, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let (plot, key) = root.split_horizontally(850);
    let nines = |p: f64| -(1.0 - p).max(1e-9).log10();
    // A distribution's last point is its max (p = 1): drawn at the right edge, the
    // finest percentile measured.
    let finest = series
        .iter()
        .flat_map(|s| s.points.iter().filter(|p| p.0 < 1.0).map(|p| nines(p.0)))
        .fold(1.0, f64::max);
    let x_max = finest.ceil();
    let values = series.iter().flat_map(|s| s.points.iter().map(|p| p.1)).filter(|v| *v > 0.0);
    let (lo, hi) = range(values);
    let (lo, hi) = if lo.is_finite() { (lo * 0.8, hi * 1.25) } else { (0.1, 10.0) };
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x_max, (lo.max(1e-3)..hi.max(lo * 10.0)).log_scale())
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc("latency (us)")
        .x_labels(x_max as usize + 1)
        .x_label_formatter(&|x| percentile_label(x.round() as usize))
        .draw()
        .map_err(&e)?;
    let styles = line_styles(series);
    for (s, (color, dash)) in series.iter().zip(&styles) {
        let pts: Vec<(f64, f64)> =
            s.points.iter().filter(|p| p.1 > 0.0).map(|p| (nines(p.0).min(x_max), p.1)).collect();
        let style = color.stroke_width(2);
        match dash {
            0 => chart.draw_series(LineSeries::new(pts, style)).map(|_| ()),
            d => chart.draw_series(DashedLineSeries::new(pts, 3 * d, 4, style)).map(|_| ()),
        }
        .map_err(&e)?;
    }
    for (i, (s, (color, dash))) in series.iter().zip(&styles).enumerate() {
        let y = 60 + 20 * i as i32;
        let style = color.stroke_width(2);
        let sample = [(8, y), (48, y)];
        match dash {
            0 => key.draw(&PathElement::new(sample, style)),
            d => DashedLineSeries::new(sample, 3 * *d as i32, 4, style)
                .into_iter()
                .try_for_each(|p| key.draw(&p)),
        }
        .map_err(&e)?;
        key.draw(&Text::new(s.name.clone(), (56, y - 7), ("sans-serif", 14))).map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(file.to_path_buf())
}

/// "90%", "99%", "99.9%", ... for x = 1/(1 - p) = 10^n.
fn percentile_label(n: usize) -> String {
    let p = 100.0 * (1.0 - 10f64.powi(-(n as i32)));
    format!("{p:.*}%", n.saturating_sub(2))
}

/// (colour, dash: 0 solid, else longer dashes) per distribution: by series and metric
/// when the names say "series metric", else a colour each.
fn line_styles(series: &[Distribution]) -> Vec<(RGBColor, u32)> {
    fn split(name: &str) -> (&str, String) {
        name.split_once(' ').map_or(("", name.to_string()), |(a, b)| (a, b.to_string()))
    }
    let mut groups: Vec<&str> = Vec::new();
    let mut metrics: Vec<String> = Vec::new();
    for s in series {
        let (g, m) = split(&s.name);
        if !groups.contains(&g) {
            groups.push(g);
        }
        if !metrics.contains(&m) {
            metrics.push(m);
        }
    }
    series
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let (g, m) = split(&s.name);
            if groups.len() > 1 {
                let gi = groups.iter().position(|x| *x == g).unwrap_or(0);
                let mi = metrics.iter().position(|x| *x == m).unwrap_or(0);
                (LINK_COLORS[gi % LINK_COLORS.len()], mi as u32)
            } else {
                (LINK_COLORS[i % LINK_COLORS.len()], 0)
            }
        })
        .collect()
}

/// One panel of [`timeline`]: one series' per-cycle values against time.
#[derive(Debug, Clone, Default)]
pub struct Timeline {
    pub name: String,
    /// (label, points as (time s, value us)), e.g. ("wake lateness", ...), ("rtt", ...).
    pub metrics: Vec<(String, Vec<(f64, f64)>)>,
    /// Times at which a new slice of the series starts (drawn as thin grey lines).
    pub breaks: Vec<f64>,
}

/// Buckets across a panel: finer than this gains nothing on 900 pixels, and keeps the
/// SVG small whatever the number of cycles.
const TIMELINE_BUCKETS: usize = 600;

/// Per time bucket of `points` (sorted by time, over [0, t_end]): (bucket start, max,
/// median). Empty buckets are left out.
fn bucketed(points: &[(f64, f64)], t_end: f64) -> Vec<(f64, f64, f64)> {
    let width = (t_end / TIMELINE_BUCKETS as f64).max(1e-9);
    let mut out = Vec::new();
    let mut bucket: Vec<f64> = Vec::new();
    let mut current = None;
    let flush = |b: &mut Vec<f64>, at: Option<usize>, out: &mut Vec<(f64, f64, f64)>| {
        if let (Some(i), false) = (at, b.is_empty()) {
            b.sort_by(f64::total_cmp);
            // The lower median: one stalled cycle of two is not the typical one.
            out.push((i as f64 * width, b[b.len() - 1], b[(b.len() - 1) / 2]));
        }
        b.clear();
    };
    for &(t, v) in points.iter().filter(|(t, v)| plottable(*t) && plottable(*v)) {
        let i = ((t / width) as usize).min(TIMELINE_BUCKETS - 1);
        if current != Some(i) {
            flush(&mut bucket, current, &mut out);
            current = Some(i);
        }
        bucket.push(v);
    }
    flush(&mut bucket, current, &mut out);
    out
}

/// Per-cycle latency against time, one panel per series, log scale: the max of each
/// time bucket (so a single stalled cycle shows) and, lighter, its median. A metric
/// without points is left out of its panel.
pub fn timeline(panels: &[Timeline], title: &str, file: &Path) -> Result<PathBuf, ReportError> {
    let e = draw_err(file);
    let height = 60 + 220 * panels.len().max(1) as u32;
    let root = SVGBackend::new(file, (1000, height)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let all = || panels.iter().flat_map(|p| p.metrics.iter().flat_map(|(_, pts)| pts.iter()));
    let t_end = all().map(|p| p.0).filter(|t| plottable(*t)).fold(1e-3, f64::max);
    let (lo, hi) = range(all().map(|p| p.1).filter(|v| *v > 0.0));
    let (lo, hi) = if lo.is_finite() { ((lo * 0.8).max(0.1), hi * 1.25) } else { (0.1, 10.0) };
    let hi = hi.max(lo * 10.0);
    let width_ms = 1e3 * t_end / TIMELINE_BUCKETS as f64;
    let title = format!("{title}; dark: max per {width_ms:.0} ms, light: median");
    let body = root.titled(&title, ("sans-serif", 18)).map_err(&e)?;
    for (area, panel) in body.split_evenly((panels.len().max(1), 1)).iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.name, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..t_end, (lo..hi).log_scale())
            .map_err(&e)?;
        chart.configure_mesh().x_desc("time measured (s)").y_desc("us").draw().map_err(&e)?;
        for &t in panel.breaks.iter().filter(|t| plottable(**t)) {
            chart
                .draw_series(LineSeries::new([(t, lo), (t, hi)], RGBColor(190, 190, 190).stroke_width(1)))
                .map_err(&e)?;
        }
        for (i, (label, pts)) in panel.metrics.iter().enumerate().filter(|(_, (_, pts))| !pts.is_empty()) {
            let c = LINK_COLORS[i % LINK_COLORS.len()];
            let b = bucketed(pts, t_end);
            chart
                .draw_series(LineSeries::new(
                    b.iter().map(|p| (p.0, p.2.max(lo))),
                    c.mix(0.4).stroke_width(1),
                ))
                .map_err(&e)?;
            chart
                .draw_series(LineSeries::new(b.iter().map(|p| (p.0, p.1.max(lo))), c.stroke_width(1)))
                .map_err(&e)?
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight, file)?;
    }
    root.present().map_err(&e)?;
    Ok(file.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_keep_each_bucket_s_max_and_median() {
        let pts: Vec<(f64, f64)> =
            (0..1200).map(|k| (k as f64 * 1e-3, if k == 7 { 90e3 } else { 5.0 })).collect();
        let b = bucketed(&pts, 1.2);
        assert_eq!(b.len(), TIMELINE_BUCKETS);
        assert_eq!(b[3].1, 90e3, "the stalled cycle is the max of its bucket");
        assert!(b.iter().all(|p| p.2 == 5.0));
        assert!(bucketed(&[], 1.0).is_empty());
    }

    #[test]
    fn a_timeline_names_every_panel() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("t.svg");
        let pts: Vec<(f64, f64)> = (0..3000).map(|k| (k as f64 * 1e-3, 20.0 + (k % 7) as f64)).collect();
        let panels = ["stack_hybrid", "empty_loop"].map(|n| Timeline {
            name: n.into(),
            metrics: vec![("wake lateness".into(), pts.clone()), ("rtt".into(), pts.clone())],
            breaks: vec![1.5],
        });
        timeline(&panels, "per cycle", &file).unwrap();
        let svg = std::fs::read_to_string(&file).unwrap();
        assert!(svg.contains("stack_hybrid") && svg.contains("empty_loop") && svg.contains("rtt"));
    }
}
