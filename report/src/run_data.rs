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
    let mut lines = complete.lines();
    let header: Vec<&str> = lines.next().ok_or("empty file")?.split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).ok_or(format!("no column `{name}`"));
    let (t, x, y, xd, yd, active) =
        (col("t")?, col("x")?, col("y")?, col("x_d")?, col("y_d")?, col("active_constraints")?);
    let theta: Vec<usize> = (1..=links).map(|i| col(&format!("theta_{i}"))).collect::<Result<_, _>>()?;
    // One cell buffer for every line; the error text is only made for a bad cell.
    let mut cells: Vec<&str> = Vec::with_capacity(header.len());
    lines
        .enumerate()
        .map(|(i, line)| {
            cells.clear();
            cells.extend(line.split(','));
            let num = |c: usize| -> Result<f64, String> {
                cells
                    .get(c)
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| format!("row {}: column {} is not a number", i + 2, header[c]))
            };
            Ok(Row {
                t: num(t)?,
                theta: theta.iter().map(|&c| num(c)).collect::<Result<_, _>>()?,
                x: [num(x)?, num(y)?],
                x_d: [num(xd)?, num(yd)?],
                active: num(active)? as u32,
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
    fn an_unfinished_last_line_is_left_out() {
        let csv = "t,theta_1,theta_2,theta_3,x,y,x_d,y_d,active_constraints,tracking\n0,0,0,0,1,1,1,1,0,1\n0.001,0,0";
        let rows = super::parse_trajectory(csv, 3).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].t, 0.0);
        // A header cut short is no trajectory.
        assert!(super::parse_trajectory("t,theta_1", 3).is_err());
    }
}
