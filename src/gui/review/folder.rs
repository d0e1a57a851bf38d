//! A predictions folder opened for review: the SEPs of every frame it has and where its
//! likelihood map is (when the folder was written with `--save-maps`), read in a job, and the
//! job that reads it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::annotate::FrameKey;
use crate::dataset::{Dataset, ScoredSep};

use super::super::actions::JobKey;
use super::super::app::Workbench;
use super::super::messages::Level;
use super::ReviewDone;
use super::SourceChoice;

/// The predictions of one folder, by frame.
pub struct PredictionSet {
    /// What the review's source list shows: the folder's name.
    pub name: String,
    pub dir: PathBuf,
    pub seps: HashMap<FrameKey, Vec<ScoredSep>>,
    /// The map of every frame: the downsampling its SEPs were found at and its `.npy` file.
    pub maps: HashMap<FrameKey, FrameMap>,
    /// The model's score cut-off that `stemmark predict` recorded in the folder, read with it.
    pub cut_off: Option<crate::network::ScoreCutOff>,
}

/// Where a frame's likelihood map is.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameMap {
    /// Factor from the full-resolution frame to the map (the predictions file's `downsample`).
    pub downsample: f64,
    /// The `.npy` file its predictions file names as `source`, when there is one.
    pub path: Option<PathBuf>,
}

/// The file a predictions file's `source` names: relative to the folder (as `stemmark predict
/// --save-maps` writes it), else as given (`stemmark detect` records the map's path as it was
/// typed). Only `.npy` files count.
fn map_path(dir: &Path, source: Option<&str>) -> Option<PathBuf> {
    let source = Path::new(source?);
    if source.extension().is_none_or(|e| e != "npy") {
        return None;
    }
    let inside = dir.join(source);
    if inside.is_file() {
        Some(inside)
    } else {
        source.is_file().then(|| source.to_owned())
    }
}

/// Reads every predictions file of `dir` (the layout `stemmark predict` and `detect` write) for
/// the frames of `dataset`. Files naming frames the dataset does not have are left out and
/// counted in the log; a folder with none of the dataset's frames is an error.
/// The set's `dir` is canonical, so that the UI can tell folders apart by equality.
pub fn read(dataset: &Dataset, dir: &Path) -> Result<PredictionSet, String> {
    let canonical = std::fs::canonicalize(dir);
    let dir = canonical.as_deref().unwrap_or(dir);
    let (index, unknown_sequences) =
        crate::predictions::load_index(dataset, dir).map_err(|e| e.to_string())?;
    let mut seps = HashMap::new();
    let mut maps = HashMap::new();
    let mut unknown_frames = 0usize;
    for ((sequence, frame), predictions) in index {
        let known = dataset
            .sequence(&sequence)
            .is_some_and(|s| s.frame(&frame).is_some());
        if known {
            let key = FrameKey::new(&sequence, &frame);
            let map = FrameMap {
                downsample: predictions.downsample,
                path: map_path(dir, predictions.source.as_deref()),
            };
            maps.insert(key.clone(), map);
            seps.insert(key, predictions.seps);
        } else {
            unknown_frames += 1;
        }
    }
    if unknown_sequences + unknown_frames > 0 {
        tracing::warn!(
            "{}: {} predictions files name frames this dataset does not have; left out",
            dir.display(),
            unknown_sequences + unknown_frames
        );
    }
    if seps.is_empty() {
        return Err(format!(
            "no predictions for a frame of {} in {}",
            dataset.meta.name,
            dir.display()
        ));
    }
    let name = dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    Ok(PredictionSet {
        name,
        dir: dir.to_owned(),
        seps,
        maps,
        cut_off: crate::predictions::model_cut_off(dir),
    })
}

impl Workbench {
    /// Opens the predictions folder typed in the panel (or picked) in a job.
    pub(in crate::gui) fn open_predictions_folder(&mut self, dir: PathBuf) {
        let Some(doc) = &self.doc else {
            self.message(Level::Info, "Open a dataset first".into());
            return;
        };
        let dataset = doc.dataset.clone();
        let job = self.jobs.spawn(
            JobKey::ReviewFolder,
            "Reading predictions",
            move |_| read(&dataset, &dir),
            |outcome| ReviewDone::Folder(outcome.and_then(|r| r).map(Box::new)).into(),
        );
        if let Err(e) = job {
            self.message(Level::Error, e);
        }
    }

    /// Opens a predictions folder in a job as the comparison (B) of the review, named `name`
    /// in the review's lists.
    pub(in crate::gui) fn open_predictions_to_compare(&mut self, dir: PathBuf, name: String) {
        let Some(doc) = &self.doc else {
            return;
        };
        let dataset = doc.dataset.clone();
        let job = self.jobs.spawn(
            JobKey::CompareFolder,
            "Reading predictions",
            move |_| {
                read(&dataset, &dir).map(|mut set| {
                    set.name = name;
                    set
                })
            },
            |outcome| ReviewDone::CompareFolder(outcome.and_then(|r| r).map(Box::new)).into(),
        );
        if let Err(e) = job {
            self.message(Level::Error, e);
        }
    }

    /// A predictions folder to compare with is read.
    pub(super) fn compare_folder_read(&mut self, outcome: Result<PredictionSet, String>) {
        match outcome {
            Ok(set) => {
                let text = format!(
                    "Comparing with {} ({} predictions files)",
                    set.name,
                    set.seps.len()
                );
                self.review.candidates.remember(&set.dir);
                self.review.folders.push(set);
                self.review.compare = Some(SourceChoice::Folder(self.review.folders.len() - 1));
                self.message(Level::Info, text);
            }
            Err(e) => self.message(Level::Error, e),
        }
    }

    /// A predictions folder to review is read.
    pub(super) fn folder_read(&mut self, outcome: Result<PredictionSet, String>) {
        match outcome {
            Ok(set) => {
                let text = format!(
                    "Read {} predictions files from {}",
                    set.seps.len(),
                    set.dir.display()
                );
                self.review.candidates.remember(&set.dir);
                self.review.folders.push(set);
                self.review.source = SourceChoice::Folder(self.review.folders.len() - 1);
                self.review.open = true;
                self.message(Level::Info, text);
            }
            Err(e) => self.message(Level::Error, e),
        }
    }
}
