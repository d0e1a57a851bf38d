//! The predictions folder that `detect`, `predict`, `eval` and the GUI share.
//!
//! Layout: `<dir>/<sequence>/<frame>.json`, one predictions file (schema v1) per frame, with
//! SEPs in full-resolution pixels; `<dir>/<sequence>/<frame>.npy` beside it where the likelihood
//! map was kept (float32 (H, W) at the map's downsampling, DESIGN §2); and at the top a marker
//! file naming the command that wrote the folder (`detect.json` or `predict.json`), which is no
//! predictions file.

pub mod cache;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::dataset::io::write_json_atomic;
use crate::dataset::{Dataset, DatasetError, Predictions};

/// The marker `stemmark detect` writes.
pub const DETECT_MARKER: &str = "detect.json";
/// The marker `stemmark predict` writes.
pub const PREDICT_MARKER: &str = "predict.json";
const MARKERS: [&str; 2] = [DETECT_MARKER, PREDICT_MARKER];

/// Every predictions file of a folder, keyed by (the dataset's sequence id, frame name).
pub type PredictionIndex = BTreeMap<(String, String), Predictions>;

#[derive(Debug, thiserror::Error)]
pub enum PredictionsError {
    #[error("no predictions folder: {}", .0.display())]
    NoFolder(PathBuf),
    #[error("cannot list {}: {source}", path.display())]
    List {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Load(#[from] DatasetError),
    #[error("two predictions files are both sequence {sequence} frame {frame} (one of them is {})", path.display())]
    Duplicate {
        sequence: String,
        frame: String,
        path: PathBuf,
    },
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Map(#[from] crate::map_io::MapIoError),
    #[error(
        "{} is marked unfinished ({mark}): the `stemmark {command}` run writing it was cut short, \
         so it lacks frames; run `stemmark {command}` again with --out {} to finish it",
        dir.display(),
        dir.display()
    )]
    Unfinished {
        dir: PathBuf,
        mark: String,
        command: &'static str,
    },
}

/// The commands that write predictions folders; while one runs, its folder holds the mark
/// `.stemmark-<command>-unfinished`, removed once the folder is complete.
const WRITERS: [&str; 2] = ["predict", "detect"];

/// The mark a predictions folder holds while `stemmark <command>` is writing it.
pub fn unfinished_mark(command: &str) -> String {
    format!(".stemmark-{command}-unfinished")
}

/// The score cut-off of the model that wrote a predictions folder, as `stemmark predict` records
/// it in its marker (the model card's); `None` for a folder of `detect`, or of a model without
/// one.
pub fn model_cut_off(dir: &Path) -> Option<crate::network::ScoreCutOff> {
    let marker: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join(PREDICT_MARKER)).ok()?).ok()?;
    let score = marker.get("score_cut_off")?.as_f64()?;
    let from = marker
        .get("score_cut_off_from")
        .and_then(serde_json::Value::as_str)
        .unwrap_or("the model's card");
    (0.0..=1.0)
        .contains(&score)
        .then(|| crate::network::ScoreCutOff {
            score,
            from: from.to_owned(),
        })
}

/// Where the predictions file of a frame goes.
pub fn predictions_path(dir: &Path, sequence: &str, frame: &str) -> PathBuf {
    dir.join(sequence).join(format!("{frame}.json"))
}

/// Where the likelihood map of a frame goes, relative to the folder (`/`-separated), as a
/// predictions file's `source` names it.
pub fn map_name(sequence: &str, frame: &str) -> String {
    format!("{sequence}/{frame}.npy")
}

/// Writes one frame's predictions atomically, creating its sequence folder.
pub fn write_predictions(
    dir: &Path,
    predictions: &Predictions,
) -> Result<PathBuf, PredictionsError> {
    let path = predictions_path(dir, &predictions.sequence, &predictions.frame);
    create_parent(&path)?;
    write_json_atomic(&path, predictions).map_err(|source| PredictionsError::Write {
        path: path.clone(),
        source,
    })?;
    Ok(path)
}

/// Writes one frame's likelihood map atomically, creating its sequence folder; returns its
/// [`map_name`].
pub fn write_map(
    dir: &Path,
    sequence: &str,
    frame: &str,
    map: &ndarray::Array2<f32>,
) -> Result<String, PredictionsError> {
    let name = map_name(sequence, frame);
    let path = dir.join(&name);
    create_parent(&path)?;
    crate::map_io::write_map(&path, map)?;
    Ok(name)
}

fn create_parent(path: &Path) -> Result<(), PredictionsError> {
    match path.parent() {
        Some(parent) => std::fs::create_dir_all(parent).map_err(|source| PredictionsError::Write {
            path: parent.to_owned(),
            source,
        }),
        None => Ok(()),
    }
}

/// Writes the marker file of a finished run.
pub fn write_marker(
    dir: &Path,
    marker: &str,
    content: &serde_json::Value,
) -> Result<(), PredictionsError> {
    let path = dir.join(marker);
    write_json_atomic(&path, content).map_err(|source| PredictionsError::Write { path, source })
}

/// Appends every file under `dir` (recursively) whose extension is `ext` to `out`, except files
/// at the top of `dir` named in `skip`.
pub fn files_with_extension(
    dir: &Path,
    ext: &str,
    skip: &[&str],
    out: &mut Vec<PathBuf>,
) -> Result<(), PredictionsError> {
    let list_error = |source| PredictionsError::List {
        path: dir.to_owned(),
        source,
    };
    for entry in std::fs::read_dir(dir).map_err(list_error)? {
        let path = entry.map_err(list_error)?.path();
        if path.is_dir() {
            files_with_extension(&path, ext, &[], out)?;
        } else if path.extension().is_some_and(|e| e == ext)
            && path
                .file_name()
                .is_none_or(|n| !skip.contains(&n.to_string_lossy().as_ref()))
        {
            out.push(path);
        }
    }
    Ok(())
}

/// Reads every predictions file under `dir`, keyed by (dataset sequence id, frame), and counts
/// the files naming a sequence the dataset does not have (left out).
pub fn load_index(
    dataset: &Dataset,
    dir: &Path,
) -> Result<(PredictionIndex, usize), PredictionsError> {
    if !dir.is_dir() {
        return Err(PredictionsError::NoFolder(dir.to_owned()));
    }
    // A folder a killed run left would be scored as if the missing frames had no plants.
    if let Some(command) = WRITERS
        .into_iter()
        .find(|c| dir.join(unfinished_mark(c)).exists())
    {
        return Err(PredictionsError::Unfinished {
            dir: dir.to_owned(),
            mark: unfinished_mark(command),
            command,
        });
    }
    let mut files = Vec::new();
    files_with_extension(dir, "json", &MARKERS, &mut files)?;
    files.sort();
    let loaded: Vec<Predictions> = files
        .par_iter()
        .map(|path| crate::dataset::load_predictions(path))
        .collect::<Result<_, _>>()?;
    let mut index = BTreeMap::new();
    let mut unknown = 0usize;
    for (predictions, path) in loaded.into_iter().zip(&files) {
        let Some(seq) = dataset.sequence(&predictions.sequence) else {
            unknown += 1;
            tracing::debug!("predictions for an unknown sequence: {}", path.display());
            continue;
        };
        let key = (seq.meta.id.clone(), predictions.frame.clone());
        if index.insert(key.clone(), predictions).is_some() {
            return Err(PredictionsError::Duplicate {
                sequence: key.0,
                frame: key.1,
                path: path.clone(),
            });
        }
    }
    Ok((index, unknown))
}
