//! Where a click becomes an edit: tool effects, edits, undo and redo, classes and tools, the
//! proposals copied from the previous frame, and the resolution of save conflicts. Every change
//! goes to the editing service ([`crate::annotate::Document`]); a refusal is shown over the
//! canvas.

use std::collections::BTreeSet;

use crate::annotate::{
    Applied, DiskVersion, DocumentError, Edit, FrameKey, Resolution, proposals_from_previous,
    without_duplicates,
};
use crate::dataset::{GeometryKind, Plant};
use crate::registration::{Shift, estimate_shift};

use super::actions::JobKey;
use super::app::{Proposals, Workbench};
use super::background::Finished;
use super::messages::Level;
use super::tools::{ToolEffect, ToolKind};

/// How a refusal of the editing service reads on the canvas.
fn refusal(e: &DocumentError) -> String {
    match e {
        DocumentError::ReadOnly { reason } => format!("Not changed: {reason}"),
        DocumentError::NotLoaded { message, .. } => {
            format!("This frame's annotation file did not load, so it is not edited: {message}")
        }
        DocumentError::Refused(e) => format!("Refused: {e}"),
        other => format!("Not changed: {other}"),
    }
}

impl Workbench {
    /// Applies one tool effect.
    pub(super) fn apply_effect(&mut self, effect: ToolEffect) {
        match effect {
            ToolEffect::Edit(edit) => {
                let closes_polygon = matches!(edit, Edit::AddPolygon { .. });
                if let Some(applied) = self.apply_edit(&edit)
                    && closes_polygon
                    && let Some(id) = applied.new_plant_id()
                {
                    self.tools.polygon_accepted(id);
                }
            }
            ToolEffect::BeginInteraction => {
                if let (Some(key), Some(doc)) = (self.current_key(), &mut self.doc) {
                    doc.begin_interaction(&key);
                }
            }
            ToolEffect::EndInteraction => {
                if let (Some(key), Some(doc)) = (self.current_key(), &mut self.doc) {
                    doc.end_interaction(&key);
                }
            }
            ToolEffect::Select(selection) => self.tools.selection = selection,
            ToolEffect::Message(text) => self.messages.canvas_info(text),
        }
    }

    /// Applies an edit to the frame on screen through the editing service; a refusal is shown on
    /// the canvas.
    pub(super) fn apply_edit(&mut self, edit: &Edit) -> Option<Applied> {
        let key = self.current_key()?;
        let doc = self.doc.as_mut()?;
        match doc.apply(&key, edit) {
            Ok(applied) => {
                self.messages.clear_canvas();
                Some(applied)
            }
            Err(DocumentError::UnknownFrame(_)) => None,
            Err(e) => {
                self.canvas_error(refusal(&e));
                None
            }
        }
    }

    pub(super) fn undo_redo(&mut self, redo: bool) {
        let (Some(key), Some(doc)) = (self.current_key(), &mut self.doc) else {
            return;
        };
        let done = if redo { doc.redo(&key) } else { doc.undo(&key) };
        match done {
            Ok(true) => {
                let ids: BTreeSet<u64> = doc
                    .loaded_annotation(&key)
                    .map(|a| a.plants.iter().map(|p| p.id).collect())
                    .unwrap_or_default();
                self.keep_selection(&ids);
                self.messages.clear_canvas();
            }
            Ok(false) => self.messages.canvas_info(
                if redo {
                    "Nothing to redo"
                } else {
                    "Nothing to undo"
                }
                .into(),
            ),
            // Read-only datasets and frames that did not load have nothing to undo.
            Err(_) => {}
        }
    }

    pub(super) fn pick_class(&mut self, n: u8) {
        let index = usize::from(n).saturating_sub(1);
        let Some(class) = self.classes().get(index).cloned() else {
            self.canvas_error(format!("This dataset has no class {n}"));
            return;
        };
        self.class_index = index;
        match (class.geometry, self.tools.kind) {
            (GeometryKind::Point, ToolKind::Polygon) => self.tools.set_kind(ToolKind::Point),
            (GeometryKind::Polygon, ToolKind::Point) => self.tools.set_kind(ToolKind::Polygon),
            _ => {}
        }
        if !self.tools.selection.is_empty() {
            let plant_ids: Vec<u64> = self.tools.selection.iter().copied().collect();
            self.apply_edit(&Edit::SetClass {
                plant_ids,
                class: class.name,
            });
        }
    }

    pub(super) fn set_tool(&mut self, kind: ToolKind) {
        self.tools.set_kind(kind);
        let wanted = match kind {
            ToolKind::Point => GeometryKind::Point,
            ToolKind::Polygon => GeometryKind::Polygon,
            ToolKind::Select => return,
        };
        if self.current_class().is_none_or(|c| c.geometry != wanted)
            && let Some(i) = self.classes().iter().position(|c| c.geometry == wanted)
        {
            self.class_index = i;
        }
    }

    pub(super) fn toggle_uncertain(&mut self) {
        let Some(ann) = self.current_annotation() else {
            return;
        };
        let selected: Vec<&Plant> = ann
            .plants
            .iter()
            .filter(|p| self.tools.selection.contains(&p.id))
            .collect();
        if selected.is_empty() {
            self.canvas_error("Select plants first (select tool, S) to mark them uncertain".into());
            return;
        }
        let uncertain = !selected.iter().all(|p| p.uncertain);
        let plant_ids = selected.iter().map(|p| p.id).collect();
        self.apply_edit(&Edit::SetUncertain {
            plant_ids,
            uncertain,
        });
    }

    /// Starts estimating proposals from the previous frame in a job.
    pub(super) fn copy_from_previous(&mut self) {
        let Some(doc) = &self.doc else { return };
        let (s, f) = self.current;
        if f == 0 {
            self.canvas_error("The first frame of a sequence has no previous frame".into());
            return;
        }
        let (Some(key), Some(prev_key)) = (doc.key(s, f), doc.key(s, f - 1)) else {
            return;
        };
        let Some(prev) = doc.loaded_annotation(&prev_key).cloned() else {
            self.canvas_error("The previous frame's annotation did not load".into());
            return;
        };
        let Some(current) = doc.loaded_annotation(&key).cloned() else {
            return;
        };
        let images = (self.loader.get(&prev_key), self.loader.get(&key));
        let job_key = key.clone();
        let work = move |_: &super::jobs::JobProgress| {
            let shift = match images {
                (Some(Ok(a)), Some(Ok(b))) if a.size() == b.size() => {
                    let nir_a = a.channel_f32(crate::dataset::Channel::Nir);
                    let nir_b = b.channel_f32(crate::dataset::Channel::Nir);
                    estimate_shift(&nir_a, &nir_b, a.width as usize, a.height as usize)
                }
                _ => Shift::NONE,
            };
            let shift = if shift.is_confident() {
                shift
            } else {
                Shift::NONE
            };
            let plants = proposals_from_previous(&prev, shift, current.image);
            let plants = without_duplicates(plants, &current, 10.0);
            Proposals {
                key: job_key,
                plants,
                shift,
            }
        };
        let job = self
            .jobs
            .spawn(JobKey::Proposals, "Copy from previous", work, |outcome| {
                Finished::Proposals(outcome).into()
            });
        if let Err(e) = job {
            self.message(Level::Error, e);
        }
    }

    /// Shows the proposals a copy job found, if their frame is still on screen.
    pub(super) fn show_proposals(&mut self, proposals: Proposals) {
        if self.current_key().as_ref() != Some(&proposals.key) {
            return;
        }
        let n = proposals.plants.len();
        let shift = proposals.shift;
        self.proposals = Some(proposals);
        self.message(
            Level::Info,
            format!(
                "{n} proposal{} from the previous frame (shift {:.1}, {:.1} px{}): accept all \
                 with Shift+A, one by clicking it, or drop them with Shift+X",
                if n == 1 { "" } else { "s" },
                shift.dx_px,
                shift.dy_px,
                if shift.is_confident() {
                    ""
                } else {
                    ", uncertain estimate"
                }
            ),
        );
    }

    /// Accepts proposals: all, or the one at `index`.
    pub(super) fn accept_proposals(&mut self, index: Option<usize>) {
        let current = self.current_key();
        let Some(proposals) = &mut self.proposals else {
            return;
        };
        if current.as_ref() != Some(&proposals.key) {
            self.proposals = None;
            return;
        }
        let plants: Vec<Plant> = match index {
            None => std::mem::take(&mut proposals.plants),
            Some(i) if i < proposals.plants.len() => vec![proposals.plants.remove(i)],
            Some(_) => return,
        };
        if proposals.plants.is_empty() {
            self.proposals = None;
        }
        if !plants.is_empty() {
            self.apply_edit(&Edit::AddPlants(plants));
        }
    }

    /// Resolves a save conflict. Keeping mine is applied at once; reloading and keeping both read
    /// the file on disk in a job first, and are applied when it is read.
    pub(super) fn resolve_conflict(&mut self, key: FrameKey, resolution: Resolution) {
        let Some(doc) = &mut self.doc else { return };
        if !resolution.reads_the_file() {
            doc.resolve_conflict_with(&key, resolution, None);
            return;
        }
        if self.jobs.is_running(JobKey::ConflictRead) {
            return;
        }
        let dataset = doc.dataset.clone();
        let thread_key = key.clone();
        let name = format!("Reading {key} from disk");
        let job = self.jobs.spawn(
            JobKey::ConflictRead,
            &name,
            move |_| DiskVersion::read(&dataset, &thread_key),
            move |outcome| {
                Finished::ConflictRead {
                    key,
                    resolution,
                    outcome,
                }
                .into()
            },
        );
        if let Err(e) = job {
            self.message(Level::Error, e);
        }
    }

    /// Applies a conflict's resolution once its file is read (if the frame is still in conflict:
    /// another dataset may have been opened meanwhile).
    pub(super) fn conflict_file_read(
        &mut self,
        key: FrameKey,
        resolution: Resolution,
        outcome: Result<Option<DiskVersion>, String>,
    ) {
        match outcome {
            Ok(disk) => {
                if let Some(doc) = &mut self.doc
                    && doc.conflicts().contains(&key)
                {
                    doc.resolve_conflict_with(&key, resolution, disk);
                }
            }
            Err(e) => self.message(Level::Error, e),
        }
    }
}
