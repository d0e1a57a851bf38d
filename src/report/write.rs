//! Writing a report's files: JSON, CSV, PR curves and the summary table, each atomically.

use std::path::{Path, PathBuf};

use super::{Report, ReportError, SequenceReport, Summary, plot};
use crate::dataset::io::write_atomic;

/// Names of the files [`write_report`] writes.
pub const REPORT_JSON: &str = "report.json";
pub const REPORT_CSV: &str = "report.csv";
pub const PR_CURVES_PNG: &str = "pr_curves.png";
pub const PR_CURVES_SVG: &str = "pr_curves.svg";
pub const TABLE_PNG: &str = "table.png";
pub const TABLE_SVG: &str = "table.svg";

/// Column names of `report.csv`.
pub const CSV_HEADER: [&str; 15] = [
    "sequence",
    "role",
    "threshold",
    "threshold_px",
    "threshold_mm",
    "ap",
    "mad_px",
    "mad_mm",
    "tp",
    "fp",
    "fn",
    "ignored",
    "n_gt",
    "n_detections",
    "merged",
];

/// Writes `report.json`, `report.csv`, `pr_curves.png`, `pr_curves.svg`, `table.png` and
/// `table.svg` into `out_dir` (created if missing), each atomically, and returns their paths.
///
/// `report.csv` has one row per sequence (then `overall`) and threshold: the table threshold
/// first (`role` = `table`, with the merged count), then each curve threshold (`role` =
/// `curve`, `merged` empty). Empty cells stand for values that do not exist (MAD without a true
/// positive, millimetres without a ground sampling distance).
pub fn write_report(report: &Report, out_dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    std::fs::create_dir_all(out_dir).map_err(|source| ReportError::Write {
        what: "the report folder",
        path: out_dir.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();
    let mut put = |name: &str, what: &'static str, bytes: &[u8]| -> Result<(), ReportError> {
        let path = out_dir.join(name);
        write_atomic(&path, bytes).map_err(|source| ReportError::Write {
            what,
            path: path.clone(),
            source,
        })?;
        written.push(path);
        Ok(())
    };

    let value = serde_json::to_value(report).map_err(|e| ReportError::Serialize(e.to_string()))?;
    let mut json = String::new();
    json_lines(&value, 0, &mut json);
    json.push('\n');
    put(REPORT_JSON, "the report", json.as_bytes())?;
    put(REPORT_CSV, "the report table", &csv_bytes(report)?)?;

    let curves = plot::pr_curves(report)?;
    put(PR_CURVES_PNG, "the PR curves", &curves.png)?;
    put(PR_CURVES_SVG, "the PR curves", curves.svg.as_bytes())?;
    let table = plot::table(report)?;
    put(TABLE_PNG, "the summary table", &table.png)?;
    put(TABLE_SVG, "the summary table", table.svg.as_bytes())?;
    Ok(written)
}

fn csv_bytes(report: &Report) -> Result<Vec<u8>, ReportError> {
    let serialize = |e: csv::Error| ReportError::Serialize(e.to_string());
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer.write_record(CSV_HEADER).map_err(serialize)?;
    let rows = report
        .sequences
        .iter()
        .chain(std::iter::once(&report.overall));
    for sequence in rows {
        let table = csv_row(
            sequence,
            "table",
            &sequence.table,
            Some(sequence.merged_count),
        );
        writer.write_record(&table).map_err(serialize)?;
        for curve in &sequence.curves {
            let row = csv_row(sequence, "curve", &curve.summary, None);
            writer.write_record(&row).map_err(serialize)?;
        }
    }
    writer
        .into_inner()
        .map_err(|e| ReportError::Serialize(e.to_string()))
}

fn csv_row(
    sequence: &SequenceReport,
    role: &str,
    s: &Summary,
    merged: Option<usize>,
) -> Vec<String> {
    let opt = |v: Option<f64>| v.map(number).unwrap_or_default();
    vec![
        sequence.sequence.clone(),
        role.to_owned(),
        s.threshold.distance.to_string(),
        number(s.threshold.px),
        opt(s.threshold.mm),
        number(s.ap),
        opt(s.mad_px),
        opt(s.mad_mm),
        s.tp.to_string(),
        s.fp.to_string(),
        s.fn_count.to_string(),
        s.ignored.to_string(),
        s.n_gt.to_string(),
        s.n_detections.to_string(),
        merged.map(|m| m.to_string()).unwrap_or_default(),
    ]
}

/// A number for the CSV: at most 6 decimals, trailing zeros dropped (`12`, `0.812345`), so that
/// 3.6 mm / 0.3 mm/px reads `12` rather than `12.000000000000002`. The JSON keeps full precision.
pub(crate) fn number(v: f64) -> String {
    let text = format!("{v:.6}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    if text == "-0" {
        "0".to_owned()
    } else {
        text.to_owned()
    }
}

/// Pretty JSON that keeps small flat objects and arrays on one line.
///
/// Written by hand because serde_json's pretty printer puts every PR point's three numbers on
/// lines of their own: a 300-frame report then runs to tens of megabytes, one number per line.
/// Here an object or array whose members are all scalars and that has at most
/// [`INLINE_MEMBERS`] of them is written on one line (`{"score": 0.9, "precision": 1, ...}`);
/// the rest is indented by two spaces per level.
fn json_lines(value: &serde_json::Value, depth: usize, out: &mut String) {
    use serde_json::Value;
    let scalar = |v: &Value| !matches!(v, Value::Array(_) | Value::Object(_));
    let indent = |out: &mut String, depth: usize| out.extend(std::iter::repeat_n("  ", depth));
    match value {
        Value::Array(items) if items.is_empty() => out.push_str("[]"),
        Value::Object(members) if members.is_empty() => out.push_str("{}"),
        Value::Array(items) if items.len() <= INLINE_MEMBERS && items.iter().all(scalar) => {
            out.push('[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                out.push_str(&item.to_string());
            }
            out.push(']');
        }
        Value::Object(members)
            if members.len() <= INLINE_MEMBERS && members.values().all(scalar) =>
        {
            out.push('{');
            for (i, (key, member)) in members.iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                out.push_str(&Value::String(key.clone()).to_string());
                out.push_str(": ");
                out.push_str(&member.to_string());
            }
            out.push('}');
        }
        Value::Array(items) => {
            out.push_str("[\n");
            for (i, item) in items.iter().enumerate() {
                indent(out, depth + 1);
                json_lines(item, depth + 1, out);
                out.push_str(if i + 1 < items.len() { ",\n" } else { "\n" });
            }
            indent(out, depth);
            out.push(']');
        }
        Value::Object(members) => {
            out.push_str("{\n");
            for (i, (key, member)) in members.iter().enumerate() {
                indent(out, depth + 1);
                out.push_str(&Value::String(key.clone()).to_string());
                out.push_str(": ");
                json_lines(member, depth + 1, out);
                out.push_str(if i + 1 < members.len() { ",\n" } else { "\n" });
            }
            indent(out, depth);
            out.push('}');
        }
        scalar => out.push_str(&scalar.to_string()),
    }
}

/// The most members a flat object or array may have to stay on one line.
const INLINE_MEMBERS: usize = 6;

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)] // Tests may panic.
mod tests {
    use super::*;

    #[test]
    fn numbers_for_the_csv() {
        assert_eq!(number(3.6 / 0.3), "12");
        assert_eq!(number(0.8123456789), "0.812346");
        assert_eq!(number(0.0), "0");
        assert_eq!(number(-0.0000001), "0");
        assert_eq!(number(2.5), "2.5");
    }

    #[test]
    fn json_lines_round_trips_and_keeps_points_on_one_line() {
        let value = serde_json::json!({
            "name": "A \"quoted\" name",
            "empty": [],
            "nothing": {},
            "points": [{"score": 0.9, "precision": 1.0, "recall": 0.5}],
            "nested": {"a": [1, 2, 3], "b": [[1, 2], [3, 4]], "c": null},
            "long": [1, 2, 3, 4, 5, 6, 7]
        });
        let mut text = String::new();
        json_lines(&value, 0, &mut text);
        let back: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
        assert_eq!(back, value);
        assert!(
            text.contains(r#"{"score": 0.9, "precision": 1.0, "recall": 0.5}"#),
            "{text}"
        );
        assert!(text.contains(r#""a": [1, 2, 3]"#), "{text}");
    }
}
