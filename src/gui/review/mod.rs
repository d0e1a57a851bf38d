//! Review mode: where the model goes wrong, frame by frame (DESIGN §4.4's rule, from
//! [`crate::evaluation::Review`]), and turning good predictions into annotations.
//!
//! The predictions reviewed come from a [`SourceChoice`]: the model in use (what "Run model"
//! predicted in this session) or a predictions folder written by `stemmark predict` or
//! `stemmark detect` and opened here. The sequence on screen is ranked once per change of its
//! annotations or predictions ([`SequenceReview`]); a move of the distance or score slider is one
//! pass over that ranking ([`Outcomes`]), cheap enough to redo in the frame. The per-sequence
//! table (the paper's Table I) comes from [`crate::report::build_report`], the code behind
//! `stemmark eval`, so both give the same numbers. Under the outcomes, the predicted likelihood
//! map, the ground truth or their difference ([`MapChoice`]).

mod accept;
mod canvas;
mod compare;
mod current;
mod curves;
mod folder;
mod gallery;
mod maps;
mod overlays;
mod panel;
mod sources;

use std::collections::HashMap;
use std::path::PathBuf;

use crate::annotate::FrameKey;
use crate::dataset::ScoredSep;
use crate::evaluation::{Evaluation, FrameCounts, FrameInput, Outcome, Review};
use crate::geometry::Point;

use super::actions::JobKey;
use super::app::Workbench;

pub(super) use canvas::paint_review;
pub use compare::Comparison;
pub use curves::PR_PLOT_LABEL;
pub(super) use folder::PredictionSet;
pub(super) use gallery::gallery_window;
pub use gallery::{CROP_PX, Gallery, gallery_label, maybe_missed};
pub use maps::{MapChoice, ReviewMap, colorize_difference, difference_colour};
pub(super) use overlays::paint_review_map;
pub(super) use panel::review_panel;
pub use sources::{CompareCandidate, RECENT_KEPT, ReviewAction, ReviewDone, list_candidates};

/// Which predictions the review shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SourceChoice {
    /// The model in use, on the frames it was run on in this session.
    #[default]
    Model,
    /// A predictions folder opened in review mode (index into the opened ones).
    Folder(usize),
}

/// What a review panel too narrow for its three columns shows beside its controls.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NarrowTab {
    #[default]
    Curves,
    Table,
}

/// Which frames the frame list of the review shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ErrorFilter {
    #[default]
    All,
    FalseNegatives,
    FalsePositives,
}

impl ErrorFilter {
    pub fn label(self) -> &'static str {
        match self {
            Self::All => "All frames, most errors first",
            Self::FalseNegatives => "Only frames with false negatives",
            Self::FalsePositives => "Only frames with false positives",
        }
    }

    fn keeps(self, c: &FrameCounts) -> bool {
        match self {
            Self::All => true,
            Self::FalseNegatives => c.fn_count > 0,
            Self::FalsePositives => c.fp > 0,
        }
    }
}

/// What identifies the inputs of a ranking: when any of it changes, the sequence is ranked again.
#[derive(Clone, Debug, PartialEq)]
struct InputKey {
    source: SourceChoice,
    source_revision: u64,
    sequence: usize,
    annotations_revision: u64,
    all_frames: bool,
}

/// The sequence on screen, ranked.
pub struct SequenceReview {
    key: InputKey,
    pub review: Review,
    /// For each frame of the review, its index in the sequence.
    pub frames: Vec<usize>,
    /// Frames of the sequence.
    pub n_frames: usize,
    /// Frames left out because they are not done (without "All frames").
    pub not_annotated: usize,
    /// Frames left out because the source has no predictions for them.
    pub not_predicted: usize,
}

/// The frames of a sequence that a review counts ([`Workbench::counted_frames`]).
#[derive(Default)]
struct CountedFrames {
    /// Index in the sequence and evaluation input of each counted frame, in frame order.
    frames: Vec<(usize, FrameInput)>,
    /// Left out: not loaded, or not done or reviewed (without "All frames").
    not_annotated: usize,
    /// Left out: the source has no predictions for them.
    not_predicted: usize,
}

/// One PR curve of the panel.
pub struct CurveAt {
    pub label: String,
    pub threshold_px: f64,
    pub evaluation: Evaluation,
}

/// The review's outcomes at the chosen threshold and cut-off.
pub struct Outcomes {
    at: (f64, f64),
    /// Of the ranking it was computed from.
    key: InputKey,
    pub evaluation: Evaluation,
    /// Per frame of the sequence (by index in the sequence), for the frames in the review.
    pub counts: HashMap<usize, FrameCounts>,
    /// The curves of the panel: the default thresholds and the chosen one, without cut-off.
    pub curves: Vec<CurveAt>,
}

/// The per-sequence table, like the paper's Table I.
pub struct TableRow {
    pub sequence: String,
    pub n_frames: usize,
    pub n_gt: usize,
    /// Annotated frames left out for want of predictions.
    pub n_not_predicted: usize,
    pub ap: f64,
    pub mad_px: Option<f64>,
    pub mad_mm: Option<f64>,
}

/// What identifies the inputs of a table: source, its revision, the annotations' revision and
/// "All frames".
type TableKey = (SourceChoice, u64, u64, bool);

struct Table {
    key: TableKey,
    rows: Result<Vec<TableRow>, String>,
    threshold: String,
}

/// An error of the sequence, for walking through them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorRef {
    /// Index of the frame in the sequence.
    pub frame: usize,
    pub at: Point,
    /// The prediction's score for a false positive; `None` for a false negative.
    pub score: Option<f64>,
    /// Distance to the nearest annotated SEP, for a false positive.
    pub distance_px: Option<f64>,
}

/// Review mode's state.
pub struct ReviewState {
    /// The review panel is shown (and the canvas draws outcomes instead of plain predictions).
    pub open: bool,
    /// The review panel shows only its header row.
    pub folded: bool,
    /// What a narrow review panel shows beside its controls.
    pub narrow_tab: NarrowTab,
    pub source: SourceChoice,
    /// Distance threshold, full-resolution px (inclusive).
    pub threshold_px: f64,
    /// Score cut-off: predictions scored below it are left out.
    pub min_score: f64,
    /// Evaluate every frame, not only those marked done or reviewed.
    pub all_frames: bool,
    pub filter: ErrorFilter,
    /// The predictions folder typed in the panel.
    pub folder_input: String,
    pub folders: Vec<PredictionSet>,
    /// The predictions compared with the reviewed ones, when a comparison is chosen.
    pub compare: Option<SourceChoice>,
    /// What "Compare with" offers that is not open yet.
    pub candidates: sources::Candidates,
    comparison: Option<Comparison>,
    /// The error the walk is at (index into [`Workbench::review_errors`]).
    pub walk: Option<usize>,
    pub gallery: Gallery,
    /// The map under the outcomes: prediction, ground truth or their difference.
    pub maps: overlays::ReviewMaps,
    /// The defaults were set for this dataset (by its root).
    defaults_for: Option<PathBuf>,
    sequence: Option<SequenceReview>,
    outcomes: Option<Outcomes>,
    table: Option<Table>,
}

impl Default for ReviewState {
    fn default() -> Self {
        Self {
            open: false,
            folded: false,
            narrow_tab: NarrowTab::Curves,
            source: SourceChoice::Model,
            threshold_px: 40.0,
            min_score: 0.0,
            all_frames: false,
            filter: ErrorFilter::All,
            folder_input: String::new(),
            folders: Vec::new(),
            compare: None,
            candidates: sources::Candidates::default(),
            comparison: None,
            walk: None,
            gallery: Gallery::default(),
            maps: overlays::ReviewMaps::default(),
            defaults_for: None,
            sequence: None,
            outcomes: None,
            table: None,
        }
    }
}

impl ReviewState {
    /// Forgets what belongs to the dataset that was open.
    pub fn forget_dataset(&mut self) {
        self.folders.clear();
        self.source = SourceChoice::Model;
        self.compare = None;
        self.comparison = None;
        self.sequence = None;
        self.outcomes = None;
        self.table = None;
        self.walk = None;
        self.gallery.forget();
        self.maps.forget();
    }
}

/// The (x, y) of a scored SEP.
fn point_of(sep: &ScoredSep) -> Point {
    Point::new(sep.x, sep.y)
}

impl Workbench {
    // ---- Queries (also used by the tests) ----

    /// Whether review mode is on.
    pub fn review_open(&self) -> bool {
        self.review.open
    }

    /// The review of the sequence on screen, as last computed.
    pub fn sequence_review(&self) -> Option<&SequenceReview> {
        self.review.sequence.as_ref()
    }

    /// The outcomes at the chosen threshold and cut-off, as last computed.
    pub fn review_outcomes(&self) -> Option<&Outcomes> {
        self.review.outcomes.as_ref()
    }

    /// The per-sequence table, as last computed.
    pub fn review_table(&self) -> Option<Result<&[TableRow], &str>> {
        self.review
            .table
            .as_ref()
            .map(|t| t.rows.as_deref().map_err(String::as_str))
    }

    /// Sets the distance threshold (px) and the score cut-off, as the sliders do.
    pub fn set_review_cut(&mut self, threshold_px: f64, min_score: f64) {
        self.review.threshold_px = threshold_px;
        self.review.min_score = min_score;
    }

    /// The distance threshold (px) and the score cut-off in use.
    pub fn review_cut(&self) -> (f64, f64) {
        (self.review.threshold_px, self.review.min_score)
    }

    /// Chooses the predictions to review.
    pub fn set_review_source(&mut self, source: SourceChoice) {
        self.review.source = source;
    }

    /// Types a predictions folder into the review panel.
    pub fn set_review_folder(&mut self, path: &str) {
        path.clone_into(&mut self.review.folder_input);
    }

    /// The opened predictions folders.
    pub fn review_folders(&self) -> &[PredictionSet] {
        &self.review.folders
    }

    /// Whether a predictions folder is being read.
    pub fn is_reading_predictions(&self) -> bool {
        self.jobs
            .any_running(|key| matches!(key, JobKey::ReviewFolder | JobKey::CompareFolder))
    }

    /// How the review names a predictions source.
    pub fn source_label(&self, source: SourceChoice) -> String {
        match source {
            SourceChoice::Model => match self.model() {
                Some(m) => format!("Model in use: {}", m.origin),
                None => "Model in use (not run yet)".to_owned(),
            },
            SourceChoice::Folder(i) => self
                .review
                .folders
                .get(i)
                .map_or_else(|| "?".to_owned(), |f| format!("Folder: {}", f.name)),
        }
    }

    /// The predicted SEPs of a frame from the review's source.
    pub fn review_seps(&self, key: &FrameKey) -> Option<Vec<ScoredSep>> {
        self.review_seps_of(self.review.source, key)
    }

    /// The predicted SEPs of a frame from `source`.
    pub fn review_seps_of(&self, source: SourceChoice, key: &FrameKey) -> Option<Vec<ScoredSep>> {
        match source {
            SourceChoice::Model => self
                .model
                .prediction(key)
                .map(|p| p.seps.iter().map(|d| d.scored_sep()).collect()),
            SourceChoice::Folder(i) => self.review.folders.get(i)?.seps.get(key).cloned(),
        }
    }

    /// The errors of the sequence on screen at the chosen threshold and cut-off: false positives
    /// by score (highest first), then false negatives in frame order.
    pub fn review_errors(&self) -> Vec<ErrorRef> {
        let (Some(seq), Some(out)) = (&self.review.sequence, &self.review.outcomes) else {
            return Vec::new();
        };
        let frames = seq.review.frames();
        let mut errors: Vec<ErrorRef> = out
            .evaluation
            .outcomes
            .iter()
            .filter(|o| o.kind == Outcome::FalsePositive)
            .filter_map(|o| {
                let det = frames.get(o.frame)?.detections.get(o.detection)?;
                Some(ErrorRef {
                    frame: *seq.frames.get(o.frame)?,
                    at: point_of(det),
                    score: Some(det.score),
                    distance_px: o.distance_px,
                })
            })
            .collect();
        errors.extend(out.evaluation.missed.iter().filter_map(|&(f, i)| {
            Some(ErrorRef {
                frame: *seq.frames.get(f)?,
                at: *frames.get(f)?.gt.get(i)?,
                score: None,
                distance_px: None,
            })
        }));
        errors
    }

    /// The counts of a frame of the sequence on screen, when it is in the review.
    pub fn review_counts(&self, frame: usize) -> Option<FrameCounts> {
        self.review.outcomes.as_ref()?.counts.get(&frame).copied()
    }

    /// The frames of the sequence on screen that the filter keeps, most errors first.
    pub fn review_frame_list(&self) -> Vec<(usize, FrameCounts)> {
        let Some(out) = &self.review.outcomes else {
            return Vec::new();
        };
        let mut list: Vec<(usize, FrameCounts)> = out
            .counts
            .iter()
            .filter(|(_, c)| self.review.filter.keeps(c))
            .map(|(&f, &c)| (f, c))
            .collect();
        list.sort_by_key(|&(f, c)| (std::cmp::Reverse(c.errors()), f));
        list
    }
    // ---- Commands ----

    /// "Open predictions…": the folder typed in the review panel, else a folder dialog.
    pub(super) fn open_predictions(&mut self) {
        self.review.open = true;
        let typed = self.review.folder_input.trim();
        if typed.is_empty() {
            self.pick_path(
                super::transfer::PickFor::Predictions,
                true,
                "A predictions folder",
            );
        } else {
            let dir = PathBuf::from(typed);
            self.open_predictions_folder(dir);
        }
    }

    /// Opens or closes the error gallery (and review mode with it).
    pub(super) fn toggle_gallery(&mut self) {
        self.review.gallery.open = !self.review.gallery.open;
        if self.review.gallery.open {
            self.review.open = true;
        }
    }

    /// Whether the error gallery is open, and how many crops it has cut.
    pub fn gallery_state(&self) -> (bool, usize, bool) {
        let g = &self.review.gallery;
        (g.open, g.crop_count(), g.is_complete())
    }

    /// Where the error gallery's window was last drawn.
    pub fn gallery_window_rect(&self) -> Option<egui::Rect> {
        self.review
            .gallery
            .open
            .then_some(self.review.gallery.window?)
    }

    /// The error the walk (or the gallery) is at.
    pub fn walked_error(&self) -> Option<usize> {
        self.review.walk
    }

    /// Turns review mode on or off.
    pub(super) fn toggle_review(&mut self) {
        self.review.open = !self.review.open;
    }

    /// The score cut-off with the highest F1 at the chosen threshold (ties: the highest
    /// cut-off), from the curve without cut-off.
    pub(super) fn best_f1_cut_off(&mut self) {
        let Some(out) = &self.review.outcomes else {
            return;
        };
        let Some(curve) = out
            .curves
            .iter()
            .find(|c| c.threshold_px == self.review.threshold_px)
        else {
            return;
        };
        let f1 = |p: &crate::evaluation::PrPoint| {
            let s = p.precision + p.recall;
            if s > 0.0 {
                2.0 * p.precision * p.recall / s
            } else {
                0.0
            }
        };
        if let Some(best) = curve
            .evaluation
            .curve
            .iter()
            .max_by(|a, b| f1(a).total_cmp(&f1(b)).then(a.score.total_cmp(&b.score)))
        {
            self.review.min_score = best.score;
        }
    }
}
