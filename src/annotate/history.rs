//! Undo and redo by snapshots of one frame's annotation, and one history per frame of a session.
//!
//! Only the document (the [`FrameAnnotation`]) is kept, never view state such as zoom or the
//! selection. A snapshot is the annotation *before* a change. A drag is one step: between
//! [`History::begin_interaction`] and [`History::end_interaction`] the edits of the drag record
//! nothing, and the end records the state at the start if anything changed.

use std::collections::{HashMap, VecDeque};

use crate::dataset::{DatasetMeta, FrameAnnotation};

use super::FrameKey;
use super::edit::{Applied, Edit, EditError, apply};

/// Undo steps kept per frame unless told otherwise.
pub const DEFAULT_UNDO_LIMIT: usize = 200;

/// At most this much memory of snapshots per frame (estimated): a frame of 170,000 plants is
/// about 30 MB a snapshot, so 200 of them would hold 6 GB. The oldest steps go first; the last
/// step is always kept.
pub const UNDO_BYTES: usize = 256 << 20;

/// The memory an annotation holds, estimated from its plants (their classes, polygons and notes).
pub fn approx_bytes(ann: &FrameAnnotation) -> usize {
    std::mem::size_of::<FrameAnnotation>()
        + ann
            .plants
            .iter()
            .map(|p| {
                std::mem::size_of_val(p)
                    + p.class.capacity()
                    + p.polygon.as_ref().map_or(0, |r| 16 * r.capacity())
                    + p.note.as_ref().map_or(0, String::capacity)
            })
            .sum::<usize>()
}

/// Undo and redo stacks of one frame.
#[derive(Clone, Debug)]
pub struct History {
    /// Oldest first, each with its [`approx_bytes`].
    undos: VecDeque<(FrameAnnotation, usize)>,
    /// The sum of the undo steps' bytes.
    undo_bytes: usize,
    /// Most recently undone last.
    redos: Vec<FrameAnnotation>,
    limit: usize,
    /// At most this many bytes of undo steps ([`UNDO_BYTES`] unless told otherwise).
    byte_limit: usize,
    /// The annotation when the current interaction (a drag) began.
    interaction_start: Option<FrameAnnotation>,
}

impl Default for History {
    fn default() -> Self {
        Self::new(DEFAULT_UNDO_LIMIT)
    }
}

impl History {
    /// A history that keeps at most `limit` undo steps (the oldest are dropped first).
    pub fn new(limit: usize) -> Self {
        Self::with_limits(limit, UNDO_BYTES)
    }

    /// A history that keeps at most `limit` undo steps and `byte_limit` bytes of them (the
    /// oldest dropped first, the last one always kept).
    pub fn with_limits(limit: usize, byte_limit: usize) -> Self {
        Self {
            byte_limit,
            undos: VecDeque::new(),
            undo_bytes: 0,
            redos: Vec::new(),
            limit,
            interaction_start: None,
        }
    }

    /// Records `before`, the annotation as it was before a change, as one undo step, and drops
    /// the redo steps. During an interaction it does nothing: the interaction's start is the
    /// step.
    pub fn record(&mut self, before: FrameAnnotation) {
        if self.interaction_start.is_some() {
            return;
        }
        self.push_undo(before);
        self.redos.clear();
    }

    /// Starts an interaction (e.g. the press of a drag) on `current`. Nested calls are ignored.
    pub fn begin_interaction(&mut self, current: &FrameAnnotation) {
        if self.interaction_start.is_none() {
            self.interaction_start = Some(current.clone());
        }
    }

    /// Ends the interaction: one undo step if `current` differs from the start.
    pub fn end_interaction(&mut self, current: &FrameAnnotation) {
        if let Some(start) = self.interaction_start.take()
            && start != *current
        {
            self.record(start);
        }
    }

    pub fn is_interacting(&self) -> bool {
        self.interaction_start.is_some()
    }

    /// Applies `edit` to `ann` (see [`apply`]) and records an undo step if it changed anything.
    pub fn apply(
        &mut self,
        ann: &mut FrameAnnotation,
        meta: &DatasetMeta,
        edit: &Edit,
    ) -> Result<Applied, EditError> {
        let before = ann.clone();
        let applied = apply(ann, meta, edit)?;
        if applied.changed {
            self.record(before);
        }
        Ok(applied)
    }

    /// The annotation to restore in place of `current`, or `None` when there is nothing to
    /// undo. `current` becomes a redo step. An interaction in progress is ended first, and
    /// steps equal to `current` are skipped.
    pub fn undo(&mut self, current: &FrameAnnotation) -> Option<FrameAnnotation> {
        self.end_interaction(current);
        while let Some((previous, bytes)) = self.undos.pop_back() {
            self.undo_bytes -= bytes;
            if previous != *current {
                self.redos.push(current.clone());
                return Some(previous);
            }
        }
        None
    }

    /// The annotation to restore in place of `current` to redo the last undone step, or `None`.
    pub fn redo(&mut self, current: &FrameAnnotation) -> Option<FrameAnnotation> {
        self.end_interaction(current);
        while let Some(next) = self.redos.pop() {
            if next != *current {
                self.push_undo(current.clone());
                return Some(next);
            }
        }
        None
    }

    /// Undoes into `ann` in place; whether there was a step.
    pub fn undo_in_place(&mut self, ann: &mut FrameAnnotation) -> bool {
        self.undo(ann).map(|previous| *ann = previous).is_some()
    }

    /// Redoes into `ann` in place; whether there was a step.
    pub fn redo_in_place(&mut self, ann: &mut FrameAnnotation) -> bool {
        self.redo(ann).map(|next| *ann = next).is_some()
    }

    pub fn can_undo(&self) -> bool {
        !self.undos.is_empty() || self.interaction_start.is_some()
    }

    pub fn can_redo(&self) -> bool {
        !self.redos.is_empty()
    }

    pub fn undo_steps(&self) -> usize {
        self.undos.len()
    }

    pub fn redo_steps(&self) -> usize {
        self.redos.len()
    }

    /// Forgets every step, e.g. after the frame was reloaded from disk.
    pub fn clear(&mut self) {
        self.undos.clear();
        self.undo_bytes = 0;
        self.redos.clear();
        self.interaction_start = None;
    }

    fn push_undo(&mut self, before: FrameAnnotation) {
        let bytes = approx_bytes(&before);
        self.undos.push_back((before, bytes));
        self.undo_bytes += bytes;
        while self.undos.len() > self.limit
            || (self.undos.len() > 1 && self.undo_bytes > self.byte_limit)
        {
            if let Some((_, bytes)) = self.undos.pop_front() {
                self.undo_bytes -= bytes;
            }
        }
    }
}

/// The histories of every frame touched in one session, so that switching frames keeps them.
#[derive(Clone, Debug)]
pub struct Session {
    histories: HashMap<FrameKey, History>,
    limit: usize,
}

impl Default for Session {
    fn default() -> Self {
        Self::new(DEFAULT_UNDO_LIMIT)
    }
}

impl Session {
    /// A session whose frames keep at most `limit` undo steps each.
    pub fn new(limit: usize) -> Self {
        Self {
            histories: HashMap::new(),
            limit,
        }
    }

    /// The history of a frame, created empty on first use.
    pub fn history(&mut self, key: &FrameKey) -> &mut History {
        let limit = self.limit;
        self.histories
            .entry(key.clone())
            .or_insert_with(|| History::new(limit))
    }

    /// The history of a frame, if it has one.
    pub fn get(&self, key: &FrameKey) -> Option<&History> {
        self.histories.get(key)
    }

    /// Drops a frame's history (e.g. after the user chose to reload it from disk).
    pub fn forget(&mut self, key: &FrameKey) {
        self.histories.remove(key);
    }

    /// Undo steps kept over all frames.
    pub fn total_undo_steps(&self) -> usize {
        self.histories.values().map(History::undo_steps).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::ImageSize;
    use crate::geometry::Point;

    /// A large frame keeps fewer undo steps: their memory stays under the byte limit, the oldest
    /// go first, and the last step is kept even when it alone is over the limit.
    #[test]
    fn large_frames_keep_the_undo_steps_that_fit_their_memory() {
        let meta = meta();
        let mut ann = FrameAnnotation::new(ImageSize {
            width: 1000,
            height: 1000,
        });
        for i in 0..1000 {
            let edit = Edit::AddPoint {
                class: "sugar_beet".into(),
                sep: Point::new(f64::from(i % 1000), 1.0),
            };
            apply(&mut ann, &meta, &edit).unwrap();
        }
        let one = approx_bytes(&ann);
        assert!(one > 1000 * std::mem::size_of::<crate::dataset::Plant>());
        let mut history = History::with_limits(200, 3 * one + one / 2);
        let mut states = Vec::new();
        for i in 0..10 {
            states.push(ann.clone());
            let edit = Edit::AddPoint {
                class: "sugar_beet".into(),
                sep: Point::new(f64::from(i), 500.0),
            };
            history.apply(&mut ann, &meta, &edit).unwrap();
        }
        assert_eq!(history.undo_steps(), 3);
        for expected in states.iter().rev().take(3) {
            assert!(history.undo_in_place(&mut ann));
            assert_eq!(&ann, expected);
        }
        assert!(!history.undo_in_place(&mut ann));
        let mut tight = History::with_limits(200, 1);
        tight.record(ann.clone());
        tight.record(ann.clone());
        assert_eq!(tight.undo_steps(), 1, "the last step stays");
    }

    fn meta() -> DatasetMeta {
        DatasetMeta::new("test")
    }

    fn frame() -> FrameAnnotation {
        FrameAnnotation::new(ImageSize {
            width: 64,
            height: 48,
        })
    }

    fn add(history: &mut History, ann: &mut FrameAnnotation, x: f64) -> u64 {
        let edit = Edit::AddPoint {
            class: "sugar_beet".into(),
            sep: Point::new(x, 1.0),
        };
        history
            .apply(ann, &meta(), &edit)
            .expect("valid")
            .new_plant_id()
            .expect("one plant")
    }

    #[test]
    fn undo_redo_round_trip() {
        let mut history = History::new(10);
        let mut ann = frame();
        let s0 = ann.clone();
        add(&mut history, &mut ann, 1.0);
        let s1 = ann.clone();
        add(&mut history, &mut ann, 2.0);
        let s2 = ann.clone();
        assert!(history.undo_in_place(&mut ann));
        assert_eq!(ann, s1);
        assert!(history.undo_in_place(&mut ann));
        assert_eq!(ann, s0);
        assert!(!history.undo_in_place(&mut ann));
        assert!(history.redo_in_place(&mut ann));
        assert!(history.redo_in_place(&mut ann));
        assert_eq!(ann, s2);
        assert!(!history.redo_in_place(&mut ann));
    }

    #[test]
    fn new_edit_drops_redo_and_unchanged_edits_record_nothing() {
        let mut history = History::new(10);
        let mut ann = frame();
        let id = add(&mut history, &mut ann, 1.0);
        add(&mut history, &mut ann, 2.0);
        assert!(history.undo_in_place(&mut ann));
        assert!(history.can_redo());
        add(&mut history, &mut ann, 3.0);
        assert!(!history.can_redo());
        let steps = history.undo_steps();
        let same = Edit::SetUncertain {
            plant_ids: vec![id],
            uncertain: false,
        };
        let applied = history.apply(&mut ann, &meta(), &same).expect("ok");
        assert!(!applied.changed);
        assert_eq!(history.undo_steps(), steps);
        // A refused edit records nothing either.
        let bad = Edit::DeletePlants {
            plant_ids: vec![99],
        };
        assert!(history.apply(&mut ann, &meta(), &bad).is_err());
        assert_eq!(history.undo_steps(), steps);
    }

    #[test]
    fn a_drag_is_one_step() {
        let mut history = History::new(10);
        let mut ann = frame();
        let id = add(&mut history, &mut ann, 1.0);
        let before_drag = ann.clone();
        history.begin_interaction(&ann);
        for i in 0..20 {
            let edit = Edit::MovePlant {
                plant_id: id,
                to: Point::new(1.0 + f64::from(i), 2.0),
            };
            history.apply(&mut ann, &meta(), &edit).expect("valid");
        }
        history.end_interaction(&ann);
        assert_eq!(history.undo_steps(), 2);
        assert!(history.undo_in_place(&mut ann));
        assert_eq!(ann, before_drag);
        // A press without a move records nothing.
        history.begin_interaction(&ann);
        history.end_interaction(&ann);
        assert_eq!(history.undo_steps(), 1);
    }

    #[test]
    fn undo_during_a_drag_ends_it_first() {
        let mut history = History::new(10);
        let mut ann = frame();
        let id = add(&mut history, &mut ann, 1.0);
        let before_drag = ann.clone();
        history.begin_interaction(&ann);
        let edit = Edit::MovePlant {
            plant_id: id,
            to: Point::new(9.0, 9.0),
        };
        history.apply(&mut ann, &meta(), &edit).expect("valid");
        assert!(history.can_undo());
        assert!(history.undo_in_place(&mut ann));
        assert_eq!(ann, before_drag);
        assert!(!history.is_interacting());
    }

    #[test]
    fn limit_drops_the_oldest() {
        let mut history = History::new(3);
        let mut ann = frame();
        let mut states = vec![ann.clone()];
        for i in 0..5 {
            add(&mut history, &mut ann, f64::from(i));
            states.push(ann.clone());
        }
        assert_eq!(history.undo_steps(), 3);
        while history.undo_in_place(&mut ann) {}
        assert_eq!(ann, states[2]);
    }

    #[test]
    fn session_keeps_a_history_per_frame() {
        let mut session = Session::new(10);
        let a = FrameKey::new("A-W4", "0001");
        let b = FrameKey::new("A-W4", "0002");
        let mut ann_a = frame();
        let mut ann_b = frame();
        let original_a = ann_a.clone();
        add(session.history(&a), &mut ann_a, 1.0);
        add(session.history(&b), &mut ann_b, 2.0);
        add(session.history(&b), &mut ann_b, 3.0);
        assert_eq!(session.total_undo_steps(), 3);
        assert!(session.history(&a).undo_in_place(&mut ann_a));
        assert_eq!(ann_a, original_a);
        assert_eq!(session.get(&b).map(History::undo_steps), Some(2));
        session.forget(&b);
        assert!(session.get(&b).is_none());
    }
}
