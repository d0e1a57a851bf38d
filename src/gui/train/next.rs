//! What to annotate next, in the workbench: the unfinished frames of the sequence on screen that
//! the model in use predicted, ranked by how unsure it is of them ([`crate::training::suggest`],
//! what `stemmark suggest` ranks with), at the review's cut-off (0.5 until one is set). The frame
//! list marks the first of them; "Frame to annotate next" goes to the first one.

use std::collections::HashMap;

use crate::annotate::FrameKey;
use crate::dataset::FrameStatus;
use crate::training::suggest::{DEFAULT_BAND, DEFAULT_CUT_OFF, Unsureness, rank};

use super::super::app::Workbench;
use super::super::messages::Level;

/// Frames the frame list marks as the ones to annotate next.
pub const MARKED: usize = 5;

/// An unfinished frame's place in the ranking.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Suggestion {
    /// 0: the frame to annotate first.
    pub rank: usize,
    pub unsure: usize,
}

impl Workbench {
    /// The cut-off the ranking centres on: the review's, once one is set.
    fn suggest_cut_off(&self) -> f64 {
        if self.review.min_score > 0.0 {
            self.review.min_score
        } else {
            DEFAULT_CUT_OFF
        }
    }

    /// The unfinished frames of the sequence on screen that the model in use predicted, the
    /// one it is least sure of first: (frame index, unsureness).
    pub fn unsure_frames(&self) -> Vec<(usize, Unsureness)> {
        let (Some(doc), Some(predictions)) = (&self.doc, self.model.predictions_in_use()) else {
            return Vec::new();
        };
        let Some(seq) = doc.dataset.sequences.get(self.current.0) else {
            return Vec::new();
        };
        let mut frames = Vec::new();
        let mut scores = Vec::new();
        for (i, frame) in seq.frames.iter().enumerate() {
            let key = FrameKey::new(seq.id(), &frame.name);
            if matches!(
                doc.status(&key),
                Some(FrameStatus::Done | FrameStatus::Reviewed)
            ) {
                continue;
            }
            if let Some(p) = predictions.get(&key) {
                frames.push(i);
                scores.push(p.seps.iter().map(|d| d.score).collect::<Vec<f64>>());
            }
        }
        rank(&scores, self.suggest_cut_off(), DEFAULT_BAND)
            .into_iter()
            .filter_map(|u| Some((*frames.get(u.index)?, u)))
            .collect()
    }

    /// The frame list's marks: frame index → its rank and unsure detections, for ranked frames
    /// with at least one unsure detection.
    pub fn suggestions(&self) -> HashMap<usize, Suggestion> {
        self.unsure_frames()
            .into_iter()
            .filter(|(_, u)| u.unsure > 0)
            .enumerate()
            .map(|(rank, (frame, u))| {
                (
                    frame,
                    Suggestion {
                        rank,
                        unsure: u.unsure,
                    },
                )
            })
            .collect()
    }

    /// "Frame to annotate next": the first of the ranking other than the frame on screen.
    pub(in crate::gui) fn go_to_next_unsure(&mut self) {
        let ranked = self.unsure_frames();
        let next = ranked
            .iter()
            .find(|(f, _)| *f != self.current.1)
            .map(|(f, _)| *f);
        match next {
            Some(frame) => self.go_to(self.current.0, frame),
            None if self.model.predictions_in_use().is_none_or(|p| p.is_empty()) => self.message(
                Level::Info,
                "Run the model on the sequence first (Shift+R): its unsure detections say which \
                 frame to annotate next"
                    .into(),
            ),
            None => self.message(
                Level::Info,
                "No other unfinished frame of this sequence has predictions (run the model on \
                 the sequence: Shift+R)"
                    .into(),
            ),
        }
    }
}
