//! `index.html`: every picture and the summary of the run on one page, opened
//! straight from disk (relative links, no scripts).

use crate::{ReportError, RunData};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn cell(v: &Value) -> String {
    match v {
        Value::Null => "-".into(),
        Value::Number(n) => n.as_f64().map_or(n.to_string(), |f| {
            if f.fract() == 0.0 {
                format!("{f}")
            } else {
                format!("{f:.6}")
            }
        }),
        Value::String(s) => escape(s),
        other => escape(&other.to_string()),
    }
}

pub fn index(run: &RunData, pictures: &[PathBuf], dir: &Path) -> Result<PathBuf, ReportError> {
    let name = escape(&run.scenario.name);
    let mut html = String::new();
    let _ = write!(
        html,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head><meta charset=\"utf-8\"><title>{name}</title>\n<style>body{{font-family:sans-serif;margin:2em;max-width:960px}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 8px;text-align:left}}img{{max-width:100%;border:1px solid #eee;margin:1em 0}}</style></head>\n<body>\n<h1>{name}</h1>\n<p>{}</p>\n<h2>Summary</h2>\n<table>\n",
        escape(&run.scenario.description)
    );
    if let Value::Object(map) = &run.summary {
        for (k, v) in map {
            if k == "latency_us" {
                continue;
            }
            let _ = writeln!(html, "<tr><th>{}</th><td>{}</td></tr>", escape(k), cell(v));
        }
    }
    html.push_str("</table>\n");
    if let Value::Object(lat) = &run.summary["latency_us"] {
        html.push_str("<h2>Latency (us)</h2>\n<table>\n<tr><th>series</th><th>p50</th><th>p90</th><th>p99</th><th>p99.9</th><th>max</th><th>count</th></tr>\n");
        for (series, p) in lat {
            let _ = write!(html, "<tr><th>{}</th>", escape(series));
            for key in ["p50", "p90", "p99", "p999", "max", "count"] {
                let _ = write!(html, "<td>{}</td>", cell(&p[key]));
            }
            html.push_str("</tr>\n");
        }
        html.push_str("</table>\n");
    }
    html.push_str("<h2>Pictures</h2>\n");
    for p in pictures {
        if let Some(file) = p.file_name().map(|f| f.to_string_lossy().into_owned()) {
            let _ = writeln!(
                html,
                "<figure><img src=\"{0}\" alt=\"{0}\"><figcaption>{0}</figcaption></figure>",
                escape(&file)
            );
        }
    }
    html.push_str("</body>\n</html>\n");
    let file = dir.join("index.html");
    std::fs::write(&file, html)
        .map_err(|source| ReportError::Write { file: file.display().to_string(), source })?;
    Ok(file)
}
