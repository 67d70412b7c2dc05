//! One cycle of a run as it is recorded ([`CycleRecord`], the same for a planar and a
//! spatial arm) and its file, `trajectory.csv`: the header, a row, and a reader that
//! hands back each row in bounded memory. The recorder writes it, the summary, replay,
//! pictures and `report DIR` read it; this module depends on none of them.

use arm_model::{Joints, MAX_LINKS};
use std::fmt::Write as _;
use std::io::BufRead;

pub const TRAJECTORY_CSV: &str = "trajectory.csv";

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    pub t: f64,
    pub links: usize,
    /// 2 for a planar arm, 3 for a spatial one: the coordinates of `x` and `x_d` that
    /// `trajectory.csv` carries.
    pub dims: usize,
    pub theta: [f64; MAX_LINKS],
    pub theta_dot: [f64; MAX_LINKS],
    pub tau: [f64; MAX_LINKS],
    /// End-effector and desired position (a planar arm's z is 0).
    pub x: [f64; 3],
    pub x_d: [f64; 3],
    pub active: usize,
    /// Smallest link-to-surface distance this cycle (infinite without obstacles).
    pub min_clearance: f64,
    /// Its 0-based link.
    pub min_clearance_link: usize,
    /// Whether the task was running (false while braking after an abort or fault).
    pub tracking: bool,
}

pub fn padded<const N: usize>(v: &Joints<N>) -> [f64; MAX_LINKS] {
    padded_slice(v.as_slice())
}

/// A row's joint values (at most [`MAX_LINKS`]) in a fixed-size array: no allocation.
pub fn padded_slice(v: &[f64]) -> [f64; MAX_LINKS] {
    let mut out = [0.0; MAX_LINKS];
    out[..v.len()].copy_from_slice(v);
    out
}

impl CycleRecord {
    /// A row of `links` links in `dims` dimensions with every value at zero (no
    /// clearance: infinite), for a reader to fill.
    pub fn empty(links: usize, dims: usize) -> CycleRecord {
        CycleRecord {
            t: 0.0,
            links,
            dims,
            theta: [0.0; MAX_LINKS],
            theta_dot: [0.0; MAX_LINKS],
            tau: [0.0; MAX_LINKS],
            x: [0.0; 3],
            x_d: [0.0; 3],
            active: 0,
            min_clearance: f64::INFINITY,
            min_clearance_link: 0,
            tracking: false,
        }
    }

    pub fn theta(&self) -> &[f64] {
        &self.theta[..self.links]
    }
    pub fn theta_dot(&self) -> &[f64] {
        &self.theta_dot[..self.links]
    }
    pub fn tau(&self) -> &[f64] {
        &self.tau[..self.links]
    }
    /// |X - X_d|: in the plane by `hypot`, in space as the root of the sum of squares,
    /// as each kind's summaries have always had it (the two differ in the last bit).
    pub fn tracking_error(&self) -> f64 {
        let d = |i: usize| self.x[i] - self.x_d[i];
        if self.dims == 2 {
            d(0).hypot(d(1))
        } else {
            (d(0) * d(0) + d(1) * d(1) + d(2) * d(2)).sqrt()
        }
    }
}

/// The header of `trajectory.csv` for an arm of `links` links (joints) in `dims`
/// dimensions: a planar arm's end-effector has x, y; a spatial arm's x, y, z.
pub fn csv_header(links: usize, dims: usize) -> String {
    let mut out = String::from("t");
    for name in ["theta", "theta_dot", "tau"] {
        for i in 1..=links {
            let _ = write!(out, ",{name}_{i}");
        }
    }
    out.push_str(if dims == 3 { ",x,y,z,x_d,y_d,z_d" } else { ",x,y,x_d,y_d" });
    out.push_str(",active_constraints,min_clearance_m,min_clearance_link,tracking\n");
    out
}

/// Appends one row, newline included: t, theta, theta_dot, tau, X, X_d (each in the
/// row's dimensions), active
/// constraints, min clearance and its 1-based link (empty without obstacles), and
/// whether the task was running (1/0). Floats print in their shortest round-trip form
/// (zmij: a quarter of the cost of `{}`, which was a third of the supervisor's time in a
/// lockstep run), so equal files mean bit-identical trajectories.
pub fn csv_row(out: &mut String, r: &CycleRecord) {
    let mut num = zmij::Buffer::new();
    out.push_str(num.format(r.t));
    for v in
        r.theta().iter().chain(r.theta_dot()).chain(r.tau()).chain(&r.x[..r.dims]).chain(&r.x_d[..r.dims])
    {
        out.push(',');
        out.push_str(num.format(*v));
    }
    let _ = write!(out, ",{}", r.active);
    if r.min_clearance.is_finite() {
        out.push(',');
        out.push_str(num.format(r.min_clearance));
        let _ = write!(out, ",{}", r.min_clearance_link + 1);
    } else {
        out.push_str(",,");
    }
    out.push_str(if r.tracking { ",1\n" } else { ",0\n" });
}

/// A whole `trajectory.csv` in memory (tests; runs stream theirs).
pub fn trajectory_csv(records: &[CycleRecord]) -> String {
    let mut out = csv_header(records.first().map_or(0, |r| r.links), records.first().map_or(2, |r| r.dims));
    for r in records {
        csv_row(&mut out, r);
    }
    out
}

/// What reading a `trajectory.csv` found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CsvScan {
    /// Complete rows read.
    pub rows: u64,
    /// The file ended in a line without its newline (the writer was killed mid-row);
    /// it was ignored.
    pub truncated_tail: bool,
}

/// The columns of a `trajectory.csv` header.
struct Columns {
    links: usize,
    dims: usize,
    count: usize,
}

impl Columns {
    fn parse(header: &str) -> Result<Columns, String> {
        let names: Vec<&str> = header.trim_end_matches('\n').split(',').collect();
        let links = names.iter().filter(|n| n.starts_with("theta_") && !n.starts_with("theta_dot")).count();
        if !(1..=MAX_LINKS).contains(&links) {
            return Err(format!("header has {links} theta columns (1 to {MAX_LINKS})"));
        }
        let dims = if names.contains(&"z") { 3 } else { 2 };
        let expected = csv_header(links, dims);
        if header.trim_end_matches('\n') != expected.trim_end_matches('\n') {
            let arm = if dims == 3 { "spatial" } else { "planar" };
            return Err(format!("header is not that of a {links}-link {arm} trajectory: {expected}"));
        }
        Ok(Columns { links, dims, count: names.len() })
    }

    fn row(&self, line: &str) -> Result<CycleRecord, String> {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != self.count {
            return Err(format!("{} cells, expected {}", cells.len(), self.count));
        }
        let n = self.links;
        let num = |i: usize| -> Result<f64, String> {
            cells[i].parse().map_err(|_| format!("cell {} is not a number: `{}`", i + 1, cells[i]))
        };
        let int = |i: usize| -> Result<usize, String> {
            cells[i].parse().map_err(|_| format!("cell {} is not a count: `{}`", i + 1, cells[i]))
        };
        let d = self.dims;
        let mut r = CycleRecord { t: num(0)?, ..CycleRecord::empty(n, d) };
        for j in 0..n {
            r.theta[j] = num(1 + j)?;
            r.theta_dot[j] = num(1 + n + j)?;
            r.tau[j] = num(1 + 2 * n + j)?;
        }
        let mut c = 1 + 3 * n;
        for i in 0..d {
            (r.x[i], r.x_d[i]) = (num(c + i)?, num(c + d + i)?);
        }
        c += 2 * d;
        r.active = int(c)?;
        match (cells[c + 1], cells[c + 2]) {
            ("", "") => {}
            _ => {
                r.min_clearance = num(c + 1)?;
                let link = int(c + 2)?;
                if !(1..=n).contains(&link) {
                    return Err(format!("min_clearance_link {link} is not a link (1 to {n})"));
                }
                r.min_clearance_link = link - 1;
            }
        }
        r.tracking = match cells[c + 3] {
            "1" => true,
            "0" => false,
            other => return Err(format!("tracking is `{other}`, not 1 or 0")),
        };
        Ok(r)
    }
}

/// Reads a `trajectory.csv` row by row, in bounded memory, handing each complete row
/// to `each`. A last line without its newline is a row the writer did not finish: it
/// is ignored and reported. Any other bad line is an error naming its line.
pub fn read_trajectory(input: impl BufRead, mut each: impl FnMut(&CycleRecord)) -> Result<CsvScan, String> {
    read_csv(input, Columns::parse, |columns, text| {
        each(&columns.row(text)?);
        Ok(())
    })
}

/// The rows of a CSV file in order: `header` reads its first line, `row` each complete
/// line after it with what `header` made of it (their errors are given the line's
/// number). A last line without its newline (a writer killed mid-row) is left out, and
/// the scan says so.
pub fn read_csv<H>(
    mut input: impl BufRead,
    header: impl FnOnce(&str) -> Result<H, String>,
    mut row: impl FnMut(&H, &str) -> Result<(), String>,
) -> Result<CsvScan, String> {
    let mut line = String::new();
    let mut read_line = |line: &mut String| {
        line.clear();
        input.read_line(line).map_err(|e| e.to_string())
    };
    read_line(&mut line)?;
    let Some(first) = line.strip_suffix('\n') else {
        return Err("no complete header line".into());
    };
    let header = header(first).map_err(|e| format!("line 1: {e}"))?;
    let mut scan = CsvScan { rows: 0, truncated_tail: false };
    loop {
        if read_line(&mut line)? == 0 {
            return Ok(scan);
        }
        let Some(text) = line.strip_suffix('\n') else {
            scan.truncated_tail = true;
            return Ok(scan);
        };
        row(&header, text).map_err(|e| format!("line {}: {e}", scan.rows + 2))?;
        scan.rows += 1;
    }
}
