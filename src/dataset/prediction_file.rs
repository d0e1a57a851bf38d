//! Predictions files (the v1 predictions schema): loading with the schema and value checks,
//! saving atomically.

use std::path::Path;

use crate::dataset::document;
use crate::dataset::error::{DatasetError, Violation, Violations};
use crate::dataset::io::write_file;
use crate::dataset::model::Predictions;

/// Loads a predictions file: checked against the schema of its version, every number finite.
pub fn load_predictions(path: &Path) -> Result<Predictions, DatasetError> {
    let predictions: Predictions = document::parse_file(path)?;
    let violations = check_predictions(&predictions);
    if violations.is_empty() {
        Ok(predictions)
    } else {
        Err(DatasetError::Invalid {
            path: path.to_owned(),
            violations: Violations(violations),
        })
    }
}

/// Saves a predictions file atomically, creating its folder; refuses (writing nothing) when a
/// number is not finite or the schema is not met.
pub fn save_predictions(path: &Path, predictions: &Predictions) -> Result<(), DatasetError> {
    let violations = check_predictions(predictions);
    if !violations.is_empty() {
        return Err(DatasetError::Invalid {
            path: path.to_owned(),
            violations: Violations(violations),
        });
    }
    let bytes = document::checked_bytes(path, predictions)?;
    write_file(path, &bytes)
}

/// Every number of a predictions file is finite and the downsampling factor is positive.
pub fn check_predictions(predictions: &Predictions) -> Vec<Violation> {
    let mut violations = Vec::new();
    if !(predictions.downsample.is_finite() && predictions.downsample > 0.0) {
        violations.push(Violation::new(
            "/downsample",
            format!(
                "the downsampling factor must be a finite number above 0, not {}",
                predictions.downsample
            ),
        ));
    }
    for (i, sep) in predictions.seps.iter().enumerate() {
        for (key, v) in [("x", sep.x), ("y", sep.y), ("score", sep.score)] {
            if !v.is_finite() {
                violations.push(Violation::new(
                    format!("/seps/{i}/{key}"),
                    format!("{v} is not a finite number"),
                ));
            }
        }
    }
    violations
}
