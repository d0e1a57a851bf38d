//! What review mode can compare with, listed in its "Compare with" drop-down before anything is
//! opened: the predictions the dataset's cache keeps for each model run on it, the predictions
//! folders opened before (kept between launches), and a folder picker. The list is read in a
//! job (a folder listing and a small marker file per cached model) when review mode opens, when
//! another dataset opens and when a model run ends; choosing an entry reads it as B.

use std::path::{Path, PathBuf};

use super::super::actions::{Action, JobKey};
use super::super::app::Workbench;
use super::super::messages::Level;
use super::PredictionSet;
use super::SourceChoice;
use crate::predictions::PREDICT_MARKER;

/// Predictions folders remembered as recently opened.
pub const RECENT_KEPT: usize = 8;

/// One thing the drop-down offers that is not open yet.
#[derive(Clone, Debug, PartialEq)]
pub struct CompareCandidate {
    /// What the drop-down shows.
    pub label: String,
    /// The name the review's lists give it once opened.
    pub name: String,
    /// Canonical, as an opened set's folder is.
    pub dir: PathBuf,
    /// The model cache key, for a cached model's predictions.
    pub cache_key: Option<String>,
}

/// What a review panel widget asks for; applied by [`Workbench::apply_review`].
#[derive(Clone, Debug, PartialEq)]
pub enum ReviewAction {
    /// Review these predictions.
    Source(SourceChoice),
    /// Compare with these (`None`: nothing).
    Compare(Option<SourceChoice>),
    /// Read a folder (a cached model's, a recent one) and compare with it.
    CompareFolder { dir: PathBuf, name: String },
    /// Pick a predictions folder to compare with.
    PickCompareFolder,
    /// The distance within which a prediction finds an annotated SEP, in pixels.
    Threshold(f64),
    /// The score cut-off.
    CutOff(f64),
    /// Count the frames not done or reviewed too.
    AllFrames(bool),
    /// Which frames the frame list shows.
    Filter(super::ErrorFilter),
    /// What a narrow panel shows beside its controls.
    Tab(super::NarrowTab),
    /// The predictions folder typed in the panel.
    FolderInput(String),
    /// The map under the outcomes.
    Map(super::MapChoice),
    /// Where the error gallery was drawn.
    GalleryShown(Option<egui::Rect>),
    /// The error gallery's window was closed.
    CloseGallery,
}

/// What the candidates were listed for: the dataset, the model's revision and the recent list.
type ListedFor = (PathBuf, u64, Vec<PathBuf>);

/// What a review job ended with, applied by [`Workbench::apply_review_done`].
pub enum ReviewDone {
    /// A predictions folder to review, read.
    Folder(Result<Box<PredictionSet>, String>),
    /// A predictions folder to compare with, read.
    CompareFolder(Result<Box<PredictionSet>, String>),
    /// What Compare with can offer, listed.
    Candidates(Result<Vec<CompareCandidate>, String>),
    /// The error gallery's crops are cut.
    Gallery(Result<(), String>),
}

impl From<ReviewDone> for Action {
    fn from(done: ReviewDone) -> Self {
        Self::ReviewDone(done)
    }
}

/// The drop-down's candidates (listed in the job [`JobKey::CompareCandidates`]).
#[derive(Default)]
pub struct Candidates {
    pub listed: Vec<CompareCandidate>,
    listed_for: Option<ListedFor>,
    /// Folders opened in review mode, most recent first (kept in the view settings).
    pub recent: Vec<PathBuf>,
}

impl Candidates {
    /// Puts `dir` first in the recent folders.
    /// `dir` is an opened set's folder, canonical already ([`super::folder::read`]).
    pub fn remember(&mut self, dir: &Path) {
        self.recent.retain(|d| d != dir);
        self.recent.insert(0, dir.to_owned());
        self.recent.truncate(RECENT_KEPT);
    }
}

/// The cached models' predictions in the dataset at `root`, then the `recent` folders that
/// still exist and are not among them, each labelled with where it comes from. Every folder is
/// made canonical here, in the job, so that the UI compares them by equality.
pub fn list_candidates(root: &Path, recent: &[PathBuf]) -> Vec<CompareCandidate> {
    let cache = root
        .join(crate::annotate::changes::STATE_DIR)
        .join(crate::predictions::cache::CACHE_DIR);
    let mut cached: Vec<(String, PathBuf)> = std::fs::read_dir(&cache)
        .into_iter()
        .flatten()
        .flatten()
        .map(|entry| entry.path())
        .filter(|dir| dir.join(PREDICT_MARKER).is_file())
        .filter_map(|dir| std::fs::canonicalize(dir).ok())
        .map(|dir| (cached_model_name(&dir), dir))
        .collect();
    cached.sort();
    let mut out: Vec<CompareCandidate> = cached
        .into_iter()
        .map(|(model, dir)| {
            let frames = predicted_frames(&dir);
            CompareCandidate {
                label: format!("Cached: {model} ({frames} frames)"),
                name: format!("cached {model}"),
                cache_key: dir.file_name().map(|n| n.to_string_lossy().into_owned()),
                dir,
            }
        })
        .collect();
    for dir in recent {
        let Ok(dir) = std::fs::canonicalize(dir) else {
            continue; // Gone.
        };
        if out.iter().any(|c| c.dir == dir) || !dir.is_dir() {
            continue;
        }
        let name = dir
            .file_name()
            .map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into());
        out.push(CompareCandidate {
            label: format!("Recent: {name} ({})", dir.display()),
            name,
            dir,
            cache_key: None,
        });
    }
    out
}

/// The model a cache folder's marker names (its file's stem, or "the built-in model").
fn cached_model_name(dir: &Path) -> String {
    let model = std::fs::read(dir.join(PREDICT_MARKER))
        .ok()
        .and_then(|bytes| serde_json::from_slice::<serde_json::Value>(&bytes).ok())
        .and_then(|marker| marker.get("model")?.as_str().map(str::to_owned));
    match model {
        Some(m) if Path::new(&m).extension().is_some_and(|e| e == "onnx") => Path::new(&m)
            .file_stem()
            .map_or(m.clone(), |s| s.to_string_lossy().into_owned()),
        Some(m) => m,
        None => dir
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
    }
}

/// The predictions files of a folder: `<sequence>/<frame>.json`.
fn predicted_frames(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .flat_map(|e| std::fs::read_dir(e.path()).into_iter().flatten().flatten())
        .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
        .count()
}

impl Workbench {
    /// Applies what a review panel widget asked for.
    pub(in crate::gui) fn apply_review(&mut self, action: ReviewAction) {
        match action {
            ReviewAction::Source(source) => self.review.source = source,
            ReviewAction::Compare(source) => self.review.compare = source,
            ReviewAction::CompareFolder { dir, name } => {
                let open = self.review.folders.iter().position(|f| f.dir == dir);
                match open {
                    Some(i) => self.review.compare = Some(SourceChoice::Folder(i)),
                    None => self.open_predictions_to_compare(dir, name),
                }
            }
            ReviewAction::PickCompareFolder => self.pick_path(
                super::super::transfer::PickFor::ComparePredictions,
                true,
                "Predictions to compare with",
            ),
            ReviewAction::Threshold(px) => self.review.threshold_px = px,
            ReviewAction::CutOff(score) => self.review.min_score = score,
            ReviewAction::AllFrames(all) => self.review.all_frames = all,
            ReviewAction::Filter(filter) => self.review.filter = filter,
            ReviewAction::Tab(tab) => self.review.narrow_tab = tab,
            ReviewAction::FolderInput(text) => self.review.folder_input = text,
            ReviewAction::Map(choice) => self.set_review_map(choice),
            ReviewAction::GalleryShown(rect) => self.review.gallery.window = rect,
            ReviewAction::CloseGallery => self.review.gallery.open = false,
        }
    }

    /// Lists the candidates again in a job when the dataset, the model's predictions or the
    /// recent folders changed; takes the list when the job is done. Called while review mode
    /// is open.
    pub(super) fn update_compare_candidates(&mut self) {
        let Some(doc) = &self.doc else {
            return;
        };
        let root = doc.dataset.root.clone();
        let recent = self.review.candidates.recent.clone();
        let wanted = (root.clone(), self.model.revision(), recent.clone());
        let idle = !self.jobs.is_running(JobKey::CompareCandidates) && !self.model.is_busy();
        if idle && self.review.candidates.listed_for.as_ref() != Some(&wanted) {
            let job = self.jobs.spawn(
                JobKey::CompareCandidates,
                "Listing predictions to compare",
                move |_| list_candidates(&root, &recent),
                |outcome| ReviewDone::Candidates(outcome).into(),
            );
            match job {
                Ok(()) => self.review.candidates.listed_for = Some(wanted),
                Err(e) => self.message(Level::Warning, e),
            }
        }
    }

    /// Applies what a review job ended with.
    pub(in crate::gui) fn apply_review_done(&mut self, done: ReviewDone) {
        match done {
            ReviewDone::Folder(outcome) => self.folder_read(outcome.map(|set| *set)),
            ReviewDone::CompareFolder(outcome) => self.compare_folder_read(outcome.map(|set| *set)),
            ReviewDone::Candidates(Ok(listed)) => self.review.candidates.listed = listed,
            ReviewDone::Candidates(Err(e)) => self.message(Level::Warning, e),
            ReviewDone::Gallery(outcome) => self.gallery_done(outcome),
        }
    }

    /// What "Compare with" offers beyond the open predictions: the candidates not open yet
    /// (and not the cache of the model in use, which is "Model in use").
    pub fn compare_candidates(&self) -> Vec<&CompareCandidate> {
        let in_use = self.model().map(|m| m.cache_key.as_str());
        self.review
            .candidates
            .listed
            .iter()
            .filter(|c| in_use.is_none() || c.cache_key.as_deref() != in_use)
            .filter(|c| !self.review.folders.iter().any(|f| f.dir == c.dir))
            .collect()
    }

    /// The predictions folders remembered as recently opened, most recent first.
    pub fn recent_prediction_folders(&self) -> &[PathBuf] {
        &self.review.candidates.recent
    }

    /// Sets the remembered folders (from the view settings).
    pub fn set_recent_prediction_folders(&mut self, recent: Vec<PathBuf>) {
        self.review.candidates.recent = recent;
        self.review.candidates.recent.truncate(RECENT_KEPT);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)] // Tests may panic.
mod tests {
    use super::*;

    #[test]
    fn cached_models_then_recent_folders_that_exist() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("data");
        let cache = crate::predictions::cache::model_cache_dir(&root, "0123abcd");
        std::fs::create_dir_all(cache.join("A-W4")).unwrap();
        std::fs::write(
            cache.join(PREDICT_MARKER),
            br#"{"kind": "stemmark-gui-cache", "model": "/models/field-b.onnx"}"#,
        )
        .unwrap();
        for f in ["a", "b"] {
            std::fs::write(cache.join("A-W4").join(format!("{f}.json")), b"{}").unwrap();
        }
        // A cache folder without its marker is not a model's predictions.
        std::fs::create_dir_all(crate::predictions::cache::model_cache_dir(&root, "x")).unwrap();
        let recent = dir.path().join("pred-old");
        std::fs::create_dir_all(&recent).unwrap();
        let gone = dir.path().join("deleted");
        let listed = list_candidates(&root, &[recent.clone(), gone, cache.clone()]);
        let labels: Vec<&str> = listed.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "Cached: field-b (2 frames)".to_owned(),
                format!("Recent: pred-old ({})", recent.display())
            ]
        );
        assert_eq!(listed[0].dir, std::fs::canonicalize(&cache).unwrap());
        assert_eq!(listed[0].cache_key.as_deref(), Some("0123abcd"));
        assert_eq!(listed[1].dir, std::fs::canonicalize(&recent).unwrap());
    }

    #[test]
    fn the_recent_list_keeps_the_newest_first_without_repeats() {
        let mut c = Candidates::default();
        for i in 0..10 {
            c.remember(Path::new(&format!("/nowhere/{i}")));
        }
        c.remember(Path::new("/nowhere/5"));
        assert_eq!(c.recent.len(), RECENT_KEPT);
        assert_eq!(c.recent[0], Path::new("/nowhere/5"));
        assert_eq!(c.recent[1], Path::new("/nowhere/9"));
    }
}
