//! A finished run as its results directory holds it.

use crate::ReportError;
use arm_model::scenario::Scenario;
use serde_json::Value;
use std::path::Path;

/// One row of `trajectory.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub t: f64,
    pub theta: Vec<f64>,
    pub x: [f64; 2],
    pub x_d: [f64; 2],
    pub active: u32,
}

#[derive(Debug, Clone)]
pub struct RunData {
    pub scenario: Scenario,
    pub summary: Value,
    pub rows: Vec<Row>,
}

impl RunData {
    pub fn load(dir: &Path) -> Result<RunData, ReportError> {
        let scenario = Scenario::load(&dir.join("scenario.toml"))?;
        let summary_file = dir.join("summary.json");
        let input =
            |file: &Path, message: String| ReportError::Input { file: file.display().to_string(), message };
        let text = std::fs::read_to_string(&summary_file).map_err(|e| input(&summary_file, e.to_string()))?;
        let summary: Value = serde_json::from_str(&text).map_err(|e| input(&summary_file, e.to_string()))?;
        let csv_file = dir.join("trajectory.csv");
        let csv = std::fs::read_to_string(&csv_file).map_err(|e| input(&csv_file, e.to_string()))?;
        let rows = parse_trajectory(&csv, scenario.links()).map_err(|m| input(&csv_file, m))?;
        Ok(RunData { scenario, summary, rows })
    }

    /// Seconds at which the run aborted, if it did.
    pub fn abort_time(&self) -> Option<f64> {
        self.summary["abort_time_s"].as_f64()
    }
}

/// The rows of a `trajectory.csv`, columns found by name. A last line without its
/// newline is a row the writer did not finish (its process was killed): it is left
/// out, so a run's record can be drawn up to its last complete row.
fn parse_trajectory(csv: &str, links: usize) -> Result<Vec<Row>, String> {
    let complete = csv.rfind('\n').map_or("", |end| &csv[..=end]);
    let (header, body) = complete.split_once('\n').ok_or("empty file")?;
    let header: Vec<&str> = header.trim_end_matches('\r').split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).ok_or(format!("no column `{name}`"));
    // The drawn columns in file order, each with where its value goes: (column, slot).
    let named = [("t", 0), ("x", 1), ("y", 2), ("x_d", 3), ("y_d", 4), ("active_constraints", 5)];
    let mut wanted: Vec<(usize, usize)> =
        named.iter().map(|&(n, slot)| Ok((col(n)?, slot))).collect::<Result<_, String>>()?;
    for i in 1..=links {
        wanted.push((col(&format!("theta_{i}"))?, 5 + i));
    }
    wanted.sort_unstable();
    // Splitting and parsing are most of what drawing a run costs: the two halves of
    // the file go on two threads (the run's own processes have left the cores by now).
    let mid = body[body.len() / 2..].find('\n').map_or(body.len(), |i| body.len() / 2 + i + 1);
    let (first, second) = body.split_at(mid);
    let (first, second) = std::thread::scope(|s| {
        let second = s.spawn(|| rows_of(second, &wanted, links));
        let first = rows_of(first, &wanted, links);
        (first, second.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
    });
    // A bad cell is named by its line in the file (the header is line 1).
    let bad = |(line, c): (usize, usize)| format!("row {}: column {} is not a number", line + 2, header[c]);
    let mut rows = first.map_err(bad)?;
    let offset = rows.len();
    rows.extend(second.map_err(|(line, c)| bad((offset + line, c)))?);
    Ok(rows)
}

/// The rows of whole lines of `text`, reading the `wanted` (column, slot) cells of each
/// in one pass; a bad cell as (0-based line in `text`, column).
fn rows_of(text: &str, wanted: &[(usize, usize)], links: usize) -> Result<Vec<Row>, (usize, usize)> {
    let mut values = vec![0.0; 6 + links];
    text.lines()
        .enumerate()
        .map(|(i, line)| {
            let mut cells = line.split(',').enumerate();
            for &(c, slot) in wanted {
                let cell = cells.find(|(k, _)| *k == c).map(|(_, v)| v);
                values[slot] = cell.and_then(|v| v.parse().ok()).ok_or((i, c))?;
            }
            Ok(Row {
                t: values[0],
                theta: values[6..].to_vec(),
                x: [values[1], values[2]],
                x_d: [values[3], values[4]],
                active: values[5] as u32,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_row_with_a_bad_number_names_its_line() {
        let csv = "t,theta_1,theta_2,theta_3,x,y,x_d,y_d,active_constraints\n0,0,0,0,1,1,1,1,0\n0.001,0,oops,0,1,1,1,1,0\n";
        let err = super::parse_trajectory(csv, 3).unwrap_err();
        assert!(err.contains("row 3") && err.contains("theta_2"), "{err}");
        let good = "t,theta_1,theta_2,theta_3,x,y,x_d,y_d,active_constraints\n0,0,0,0,1,1,1,1,0\n";
        assert_eq!(super::parse_trajectory(good, 3).unwrap().len(), 1);
    }

    #[test]
    fn every_row_keeps_its_place_and_a_bad_cell_is_named_by_its_line() {
        let header = "t,theta_1,theta_2,theta_3,x,y,x_d,y_d,active_constraints\n";
        let line = |k: usize| format!("{},{k},0,0,1,1,1,1,{}\n", k as f64 * 1e-3, k % 3);
        let csv: String = std::iter::once(header.to_string()).chain((0..101).map(line)).collect();
        let rows = super::parse_trajectory(&csv, 3).unwrap();
        assert_eq!(rows.len(), 101);
        assert!(rows.iter().enumerate().all(|(k, r)| r.theta[0] == k as f64 && r.active == (k % 3) as u32));
        for bad in [0, 49, 50, 51, 100] {
            let csv: String = std::iter::once(header.to_string())
                .chain((0..101).map(|k| {
                    if k == bad {
                        line(k).replace(",1,1,1,1,", ",1,x,1,1,")
                    } else {
                        line(k)
                    }
                }))
                .collect();
            let err = super::parse_trajectory(&csv, 3).unwrap_err();
            assert_eq!(err, format!("row {}: column y is not a number", bad + 2));
        }
    }

    #[test]
    fn an_unfinished_last_line_is_left_out() {
        let csv = "t,theta_1,theta_2,theta_3,x,y,x_d,y_d,active_constraints,tracking\n0,0,0,0,1,1,1,1,0,1\n0.001,0,0";
        let rows = super::parse_trajectory(csv, 3).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].t, 0.0);
        // A header cut short is no trajectory.
        assert!(super::parse_trajectory("t,theta_1", 3).is_err());
    }
}
