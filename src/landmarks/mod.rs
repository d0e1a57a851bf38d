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
//! - [`report`]: the comparison report (`report.json`, versioned, with its schema; `report.csv`).
//! - [`sequence`]: a sequence's SEPs as the builder takes them, its map, a frame's footprint.

pub mod compare;
pub mod georef;
pub mod io;
pub mod map;
pub mod merge;
pub mod plot;
pub mod report;
pub mod sequence;

use std::path::{Path, PathBuf};

pub use compare::{Comparison, compare_maps};
pub use georef::{ground_from_image, image_from_ground};
pub use io::{MapError, read_map, write_map_files};
pub use map::{
    BuildOptions, CoordinateFrame, FrameInput, Landmark, LandmarkMap, METRES, SepInput,
    build_landmarks,
};
pub use report::{ComparisonReport, comparison_schema, report_csv, report_json, write_report};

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
