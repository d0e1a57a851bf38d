//! Landmark maps (DESIGN §4.6, the paper's section IV-B): SEPs of single frames put on the ground
//! with the camera poses, merged across overlapping frames into plants that stay put, and two
//! such maps compared.
//!
//! - [`georef`]: image ↔ ground for a nadir pinhole camera (the exact formula of §4.6).
//! - [`merge`]: order-free clustering of georeferenced SEPs within the merge radius.
//! - [`map`]: the map file's types and [`build_landmarks`].
//! - [`compare`]: optimal one-to-one matching of two maps, precision, recall, errors.
//! - [`io`]: `map.json` (versioned), `map.csv`, `map.geojson`; reading maps and CSV files.
//! - [`plot`]: the comparison's figures (the paper's Fig. 7 and 8), PNG and SVG.
//! - [`sequence`]: a sequence's SEPs as the builder takes them, its map, a frame's footprint.

pub mod compare;
pub mod georef;
pub mod io;
pub mod map;
pub mod merge;
pub mod plot;
pub mod sequence;

use std::path::{Path, PathBuf};

use serde_json::json;

pub use compare::{Comparison, compare_maps};
pub use georef::{ground_from_image, image_from_ground};
pub use io::{MapError, read_map, write_map_files};
pub use map::{
    BuildOptions, CoordinateFrame, FrameInput, Landmark, LandmarkMap, METRES, SepInput,
    build_landmarks,
};

use crate::dataset::io::{write_atomic, write_json_atomic};

/// Default merge radius: the GNSS 95 % error (the paper).
pub const DEFAULT_MERGE_RADIUS_MM: f64 = 7.9;
/// Default match radius: the paper's 3σ range.
pub const DEFAULT_MATCH_RADIUS_MM: f64 = 70.0;

/// Why two maps cannot be compared, or a report not written.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error(
        "the maps are in different coordinate frames ({a:?} in {}, {b:?} in {}): landmarks of \
         different fields cannot be matched",
        a_path.display(), b_path.display()
    )]
    DifferentFrames {
        a: String,
        b: String,
        a_path: PathBuf,
        b_path: PathBuf,
    },
    #[error("the map's units are {units:?}; only metres (\"m\") are understood: {}", path.display())]
    Units { units: String, path: PathBuf },
    #[error("cannot write: {source}: {}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot draw {what}: {message}")]
    Plot { what: &'static str, message: String },
}

/// Refuses maps in units other than metres or in different named frames.
pub fn check_comparable(
    a: &LandmarkMap,
    a_path: &Path,
    b: &LandmarkMap,
    b_path: &Path,
) -> Result<(), CompareError> {
    for (map, path) in [(a, a_path), (b, b_path)] {
        if map.coordinate_frame.units != METRES {
            return Err(CompareError::Units {
                units: map.coordinate_frame.units.clone(),
                path: path.to_owned(),
            });
        }
    }
    if a.coordinate_frame.name != b.coordinate_frame.name {
        return Err(CompareError::DifferentFrames {
            a: a.coordinate_frame.name.clone(),
            b: b.coordinate_frame.name.clone(),
            a_path: a_path.to_owned(),
            b_path: b_path.to_owned(),
        });
    }
    Ok(())
}

fn label(map: &LandmarkMap, path: &Path) -> String {
    if map.sequence.is_empty() {
        path.display().to_string()
    } else {
        format!("{} ({})", map.sequence, map.source.kind)
    }
}

/// The comparison as JSON: both maps named, the counts, precision, recall, the error statistics
/// in mm, the matches, outliers and the distance CDF.
pub fn report_json(
    a: &LandmarkMap,
    a_path: &Path,
    b: &LandmarkMap,
    b_path: &Path,
    c: &Comparison,
) -> serde_json::Value {
    json!({
        "format": "stemmark-map-comparison",
        "schema_version": 1,
        "map_a": {"path": a_path.display().to_string(), "label": label(a, a_path),
                   "sequence": a.sequence, "source": a.source.kind},
        "map_b": {"path": b_path.display().to_string(), "label": label(b, b_path),
                   "sequence": b.sequence, "source": b.source.kind},
        "coordinate_frame": a.coordinate_frame,
        "match_radius_mm": c.match_radius_m * 1e3,
        "precision": c.precision,
        "recall": c.recall,
        "counts": {"a": c.a, "b": c.b, "matches": c.matches.len()},
        "error_mm": c.errors,
        "cdf_mm": c.cdf(),
        "matches": c.matches,
        "outliers_a": c.outliers_a,
        "outliers_b": c.outliers_b,
        "ignored_a": c.ignored_a,
        "ignored_b": c.ignored_b,
    })
}

/// One row per landmark involved: `kind,a_id,b_id,a_x_m,a_y_m,b_x_m,b_y_m,dx_mm,dy_mm,distance_mm`
/// (`kind`: match, outlier_a, outlier_b, ignored_a, ignored_b).
pub fn report_csv(c: &Comparison) -> String {
    let mut out = String::from("kind,a_id,b_id,a_x_m,a_y_m,b_x_m,b_y_m,dx_mm,dy_mm,distance_mm\n");
    for m in &c.matches {
        out.push_str(&format!(
            "match,{},{},{},{},{},{},{},{},{}\n",
            m.a_id, m.b_id, m.a_m[0], m.a_m[1], m.b_m[0], m.b_m[1], m.dx_mm, m.dy_mm, m.distance_mm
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
                out.push_str(&format!("{kind},{},,{x},{y},,,,,\n", u.id));
            } else {
                out.push_str(&format!("{kind},,{},,,{x},{y},,,\n", u.id));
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
    write_json_atomic(&path, &report_json(a, a_path, b, b_path, c))
        .map_err(|source| CompareError::Write { path, source })
}
