//! Reads HdrHistogram percentile-distribution text (`.hgrm`): rows of value,
//! percentile, total count and 1/(1-percentile).

use crate::ReportError;
use std::path::Path;

/// One series: its name and (percentile in [0, 1], value) points, in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct Distribution {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

pub fn parse(name: &str, text: &str) -> Distribution {
    let points = text
        .lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .filter_map(|l| {
            let mut cols = l.split_whitespace();
            let value: f64 = cols.next()?.parse().ok()?;
            let percentile: f64 = cols.next()?.parse().ok()?;
            Some((percentile, value))
        })
        .collect();
    Distribution { name: name.to_string(), points }
}

/// Every `.hgrm` in `dir`, sorted by name; none when the directory does not exist.
pub fn load_dir(dir: &Path) -> Result<Vec<Distribution>, ReportError> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(Vec::new()) };
    let mut files: Vec<_> =
        entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "hgrm")).collect();
    files.sort();
    files
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p)
                .map_err(|e| ReportError::Input { file: p.display().to_string(), message: e.to_string() })?;
            let name = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            Ok(parse(&name, &text))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn reads_value_and_percentile_and_skips_the_footer() {
        let text = "       Value     Percentile TotalCount 1/(1-Percentile)\n\n      10.000 0.000000000000          1           1.00\n      20.000 0.500000000000          5           2.00\n      90.000 1.000000000000         10\n#[Mean    =       30.000, StdDeviation   =        5.000]\n";
        let d = super::parse("rtt", text);
        assert_eq!(d.points, vec![(0.0, 10.0), (0.5, 20.0), (1.0, 90.0)]);
    }
}
