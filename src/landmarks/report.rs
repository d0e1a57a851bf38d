//! The report of `stemmark compare-maps`: `report.json` (versioned, its schema generated from
//! [`ComparisonReport`] and committed as `dataset_schema/v1/map_comparison.schema.json`),
//! `report.csv`, and the figures.

use std::path::Path;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::compare::{Comparison, ErrorStats, Match, SideCounts, Unmatched, WeightedErrors};
use super::io::schema_for;
use super::map::{CoordinateFrame, LandmarkMap};
use super::{CompareError, plot};
use crate::dataset::io::{write_atomic, write_json_atomic};

/// `format` of a comparison report.
pub const REPORT_FORMAT: &str = "stemmark-map-comparison";
/// The report version this build writes.
pub const REPORT_SCHEMA_VERSION: u32 = 1;

/// One of the two maps compared.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MapRef {
    /// The map file as given.
    pub path: String,
    /// `SEQUENCE (source)`, or the path for a map that names no sequence.
    pub label: String,
    pub sequence: String,
    /// `annotations`, `predictions` or `csv`.
    pub source: String,
}

/// The counts of both maps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct ReportCounts {
    pub a: SideCounts,
    pub b: SideCounts,
    pub matches: usize,
}

/// `report.json`: map A is the reference, map B the one scored (see
/// [`compare`](super::compare)'s contract).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ComparisonReport {
    /// Always `stemmark-map-comparison`.
    pub format: String,
    /// Format version; this build writes version 1.
    #[schemars(extend("const" = 1))]
    pub schema_version: u32,
    pub map_a: MapRef,
    pub map_b: MapRef,
    /// Map A's frame (both maps are in it).
    pub coordinate_frame: CoordinateFrame,
    pub match_radius_mm: f64,
    /// matches / (matches + outliers of B).
    pub precision: f64,
    /// matches / (matches + outliers of A).
    pub recall: f64,
    pub counts: ReportCounts,
    /// Errors of the matches (B − A), millimetres.
    pub error_mm: ErrorStats,
    /// The same weighted by each match's `weight` (landmarks placed from more SEPs count more).
    #[serde(default)]
    pub error_mm_weighted: WeightedErrors,
    /// The cumulative distribution of match distances: `[distance_mm, fraction at or below]`,
    /// ascending.
    pub cdf_mm: Vec<(f64, f64)>,
    /// Sorted by A's id.
    pub matches: Vec<Match>,
    pub outliers_a: Vec<Unmatched>,
    pub outliers_b: Vec<Unmatched>,
    /// Unmatched, but within the radius of an uncertain landmark of the other map.
    pub ignored_a: Vec<Unmatched>,
    pub ignored_b: Vec<Unmatched>,
}

/// The JSON Schema (draft 2020-12) of `report.json` version 1.
pub fn comparison_schema() -> Value {
    schema_for::<ComparisonReport>("stemmark map comparison (compare-maps report.json)")
}

fn label(map: &LandmarkMap, path: &Path) -> String {
    if map.sequence.is_empty() {
        path.display().to_string()
    } else {
        format!("{} ({})", map.sequence, map.source.kind)
    }
}

fn map_ref(map: &LandmarkMap, path: &Path) -> MapRef {
    MapRef {
        path: path.display().to_string(),
        label: label(map, path),
        sequence: map.sequence.clone(),
        source: map.source.kind.clone(),
    }
}

/// The comparison as its report: both maps named, the counts, precision, recall, the error
/// statistics in mm, the matches, outliers and the distance CDF.
pub fn report_json(
    a: &LandmarkMap,
    a_path: &Path,
    b: &LandmarkMap,
    b_path: &Path,
    c: &Comparison,
) -> ComparisonReport {
    ComparisonReport {
        format: REPORT_FORMAT.to_owned(),
        schema_version: REPORT_SCHEMA_VERSION,
        map_a: map_ref(a, a_path),
        map_b: map_ref(b, b_path),
        coordinate_frame: a.coordinate_frame.clone(),
        match_radius_mm: c.match_radius_m * 1e3,
        precision: c.precision,
        recall: c.recall,
        counts: ReportCounts {
            a: c.a,
            b: c.b,
            matches: c.matches.len(),
        },
        error_mm: c.errors,
        error_mm_weighted: c.weighted_errors,
        cdf_mm: c.cdf(),
        matches: c.matches.clone(),
        outliers_a: c.outliers_a.clone(),
        outliers_b: c.outliers_b.clone(),
        ignored_a: c.ignored_a.clone(),
        ignored_b: c.ignored_b.clone(),
    }
}

/// One row per landmark involved: `kind,a_id,b_id,a_x_m,a_y_m,b_x_m,b_y_m,dx_mm,dy_mm,distance_mm`
/// (`kind`: match, outlier_a, outlier_b, ignored_a, ignored_b).
pub fn report_csv(c: &Comparison) -> String {
    let mut out =
        String::from("kind,a_id,b_id,a_x_m,a_y_m,b_x_m,b_y_m,dx_mm,dy_mm,distance_mm,weight\n");
    for m in &c.matches {
        out.push_str(&format!(
            "match,{},{},{},{},{},{},{},{},{},{}\n",
            m.a_id,
            m.b_id,
            m.a_m[0],
            m.a_m[1],
            m.b_m[0],
            m.b_m[1],
            m.dx_mm,
            m.dy_mm,
            m.distance_mm,
            m.weight
        ));
    }
    for (kind, list, is_a) in [
        ("outlier_a", &c.outliers_a, true),
        ("outlier_b", &c.outliers_b, false),
        ("ignored_a", &c.ignored_a, true),
        ("ignored_b", &c.ignored_b, false),
    ] {
        for u in list {
            let (x, y) = (u.at_m[0], u.at_m[1]);
            if is_a {
                out.push_str(&format!("{kind},{},,{x},{y},,,,,,\n", u.id));
            } else {
                out.push_str(&format!("{kind},,{},,,{x},{y},,,,\n", u.id));
            }
        }
    }
    out
}

/// Writes `report.json`, `report.csv`, `maps.png`/`.svg` (Fig. 7) and `error_cdf.png`/`.svg`
/// (Fig. 8) into `dir`, which must exist; `report.json` last.
pub fn write_report(
    dir: &Path,
    a: &LandmarkMap,
    a_path: &Path,
    b: &LandmarkMap,
    b_path: &Path,
    c: &Comparison,
) -> Result<(), CompareError> {
    let write = |name: &str, bytes: &[u8]| -> Result<(), CompareError> {
        let path = dir.join(name);
        write_atomic(&path, bytes).map_err(|source| CompareError::Write { path, source })
    };
    write("report.csv", report_csv(c).as_bytes())?;
    let maps = plot::maps_plot(a, b, c).map_err(|message| CompareError::Plot {
        what: "the maps",
        message,
    })?;
    write("maps.png", &maps.png)?;
    write("maps.svg", maps.svg.as_bytes())?;
    let title = format!("{} vs {}", label(a, a_path), label(b, b_path));
    let cdf = plot::cdf_plot(&title, c).map_err(|message| CompareError::Plot {
        what: "the error CDF",
        message,
    })?;
    write("error_cdf.png", &cdf.png)?;
    write("error_cdf.svg", cdf.svg.as_bytes())?;
    let path = dir.join("report.json");
    let report = report_json(a, a_path, b, b_path, c);
    write_json_atomic(&path, &report).map_err(|source| CompareError::Write { path, source })
}
