//! The map view's background work: reading a map file, building the map of the sequence on
//! screen, comparing the two maps, and reading the poses of the sequence on screen.

use std::path::{Path, PathBuf};

use crate::annotate::FrameKey;
use crate::dataset::poses::{POSES_FILE, PoseTable, read_poses};
use crate::dataset::{Dataset, Layout, check_camera};
use crate::landmarks::map::MapSource;
use crate::landmarks::sequence::{seps_of_annotation, seps_of_predictions, sequence_map};
use crate::landmarks::{BuildOptions, FrameInput, SepInput, check_comparable, compare_maps};

use super::super::actions::JobKey;
use super::super::app::Workbench;
use super::super::jobs::JobProgress;
use super::super::messages::Level;
use super::super::transfer::PickFor;
use super::{BuildFrom, MapSlot, MapsDone, SequencePoses, ShownMap};

/// What a map read from `path` is called: its sequence and source, and the file.
fn label_of(map: &crate::landmarks::LandmarkMap, origin: &str) -> String {
    if map.sequence.is_empty() {
        origin.to_owned()
    } else {
        format!("{} ({}), {origin}", map.sequence, map.source.kind)
    }
}

/// Reads a map: `map.json`, the folder holding it, or a CSV of landmarks.
fn read(path: &Path) -> Result<ShownMap, String> {
    let map = crate::landmarks::read_map(path).map_err(|e| e.to_string())?;
    let label = label_of(&map, &path.display().to_string());
    Ok(ShownMap {
        map,
        path: Some(path.to_owned()),
        label,
        revision: 0,
    })
}

/// One frame as the builder takes it, before its pose is read.
struct PendingFrame {
    name: String,
    size: Option<(u32, u32)>,
    seps: Option<Vec<SepInput>>,
}

/// Builds the map of `sequence` of `dataset` from `frames`, reading the sequence's poses: the
/// checks and the code of `stemmark landmarks`.
fn build(
    dataset: &Dataset,
    sequence: usize,
    frames: Vec<PendingFrame>,
    options: &BuildOptions,
    source: MapSource,
) -> Result<ShownMap, String> {
    if dataset.layout == Layout::PlantCentroids {
        return Err(
            "the plantcentroids layout has no camera poses, so no landmark map can be \
                    built from it"
                .into(),
        );
    }
    let Some(sequence) = dataset.sequences.get(sequence) else {
        return Err("the sequence is no longer in the dataset".into());
    };
    let Some(camera) = dataset.meta.camera.clone() else {
        return Err(format!(
            "dataset.json has no camera block (height_m, fx_px, fy_px, cx_px, cy_px), which \
             georeferencing needs: {}",
            dataset.root.join("dataset.json").display()
        ));
    };
    let problems = check_camera(&camera);
    if !problems.is_empty() {
        return Err(format!(
            "the camera block cannot georeference: {}",
            crate::dataset::error::Violations(problems)
        ));
    }
    let poses = read_sequence_poses(&sequence.dir)?;
    let inputs: Vec<FrameInput> = frames
        .into_iter()
        .map(|f| FrameInput {
            pose: poses.get(&f.name).copied(),
            name: f.name,
            size: f.size,
            seps: f.seps,
        })
        .collect();
    let map = sequence_map(dataset, sequence, &camera, inputs, options, source);
    let label = label_of(&map, "built here");
    Ok(ShownMap {
        map,
        path: None,
        label,
        revision: 0,
    })
}

/// The poses of the sequence in `dir`, with the message for a sequence that has none.
fn read_sequence_poses(dir: &Path) -> Result<PoseTable, String> {
    let path = dir.join(POSES_FILE);
    if !path.is_file() {
        return Err(format!(
            "the sequence has no camera poses: {}",
            path.display()
        ));
    }
    read_poses(&path).map_err(|e| e.to_string())
}

impl Workbench {
    /// Reads the map typed for `slot` in a job, or asks for one in a file dialog.
    pub(super) fn open_map(&mut self, slot: MapSlot) {
        let typed = self
            .maps
            .path_input
            .get(slot.index())
            .map(|p| p.trim().to_owned())
            .unwrap_or_default();
        if typed.is_empty() {
            let title = format!("Open map {} (map.json)", slot.name());
            self.pick_path(PickFor::Map(slot), false, &title);
            return;
        }
        self.read_map_file(slot, PathBuf::from(typed));
    }

    /// Reads the map at `path` into `slot` in a job (a picked path comes here too).
    pub(in crate::gui) fn read_map_file(&mut self, slot: MapSlot, path: PathBuf) {
        if let Some(input) = self.maps.path_input.get_mut(slot.index()) {
            *input = path.display().to_string();
        }
        let name = format!("Reading map {}", slot.name());
        let job = self.jobs.spawn(
            JobKey::MapRead(slot),
            &name,
            move |_| read(&path),
            move |outcome| MapsDone::Map(slot, outcome.and_then(|m| m).map(Box::new)).into(),
        );
        if let Err(e) = job {
            self.message(Level::Error, e);
        }
    }

    /// The score cut-off of the model behind the predictions review mode shows: the card of the
    /// model in use, or the one `stemmark predict` recorded in an opened folder (read with the
    /// folder, not here: the map view asks every frame).
    pub(super) fn review_cut_off(&self) -> Option<crate::network::ScoreCutOff> {
        match self.review.source {
            super::super::review::SourceChoice::Model => {
                self.model().and_then(|m| m.score_cut_off.clone())
            }
            super::super::review::SourceChoice::Folder(i) => {
                self.review_folders().get(i).and_then(|f| f.cut_off.clone())
            }
        }
    }

    /// Builds the map of the sequence on screen into `slot` in a job, from the annotations in
    /// memory or from the predictions the review shows.
    pub(super) fn build_map(&mut self, slot: MapSlot, from: BuildFrom) {
        let Some(doc) = &self.doc else {
            self.message(Level::Info, "Open a dataset first".into());
            return;
        };
        if self
            .jobs
            .any_running(|key| matches!(key, JobKey::MapBuild(_)))
        {
            self.message(Level::Info, "A map is already being built".into());
            return;
        }
        let seq = self.current.0;
        let Some(sequence) = doc.dataset.sequences.get(seq) else {
            return;
        };
        let mut frames = Vec::with_capacity(sequence.frames.len());
        for frame in &sequence.frames {
            let key = FrameKey::new(sequence.id(), &frame.name);
            let annotation = doc.loaded_annotation(&key);
            let size = annotation.map(|a| (a.image.width, a.image.height));
            let seps = match from {
                BuildFrom::Annotations => annotation.map(seps_of_annotation),
                BuildFrom::Predictions => self.review_seps(&key).map(|s| seps_of_predictions(&s)),
            };
            frames.push(PendingFrame {
                name: frame.name.clone(),
                size,
                seps,
            });
        }
        if from == BuildFrom::Predictions && frames.iter().all(|f| f.seps.is_none()) {
            self.message(
                Level::Info,
                format!(
                    "No predictions for {}: run the model on the sequence, or open a \
                     predictions folder in review mode",
                    sequence.id()
                ),
            );
            return;
        }
        let (min_score, min_score_from) = match from {
            BuildFrom::Annotations => (None, None),
            BuildFrom::Predictions if self.maps.use_model_cut_off => match self.review_cut_off() {
                Some(c) => (Some(c.score), Some(c.from)),
                None => (None, None),
            },
            BuildFrom::Predictions => (
                (self.maps.min_score > 0.0).then_some(self.maps.min_score),
                (self.maps.min_score > 0.0).then(|| "the map view's Min score".to_owned()),
            ),
        };
        let options = BuildOptions {
            method: self.maps.merge,
            merge_radius_m: self.maps.merge_radius_mm.max(0.0) * 1e-3,
            min_score,
            ..BuildOptions::default()
        };
        let source = MapSource {
            kind: match from {
                BuildFrom::Annotations => "annotations",
                BuildFrom::Predictions => "predictions",
            }
            .to_owned(),
            path: match (from, self.review.source) {
                (BuildFrom::Predictions, super::super::review::SourceChoice::Folder(i)) => self
                    .review_folders()
                    .get(i)
                    .map(|f| f.dir.display().to_string()),
                _ => None,
            },
        };
        let dataset = doc.dataset.clone();
        let name = format!("Building map {} of {}", slot.name(), sequence.id());
        let job = self.jobs.spawn(
            JobKey::MapBuild(slot),
            &name,
            move |_| {
                build(&dataset, seq, frames, &options, source).map(|mut shown| {
                    shown.map.min_score_from = min_score_from;
                    shown
                })
            },
            move |outcome| MapsDone::Map(slot, outcome.and_then(|m| m).map(Box::new)).into(),
        );
        if let Err(e) = job {
            self.message(Level::Error, e);
        }
    }

    /// Applies what a map view job ended with.
    pub(in crate::gui) fn apply_maps_done(&mut self, done: MapsDone) {
        match done {
            MapsDone::Map(slot, Ok(shown)) => {
                let text = format!(
                    "Map {}: {} landmarks, {}",
                    slot.name(),
                    shown.map.landmarks.len(),
                    shown.label
                );
                self.maps.put(slot, *shown);
                self.message(Level::Info, text);
            }
            MapsDone::Map(slot, Err(e)) => {
                self.message(Level::Error, format!("Map {}: {e}", slot.name()));
            }
            MapsDone::Compared(key, outcome) => {
                self.maps.comparison = Some((key, outcome.map(|c| *c)));
            }
            MapsDone::Poses(key, outcome) => {
                self.maps.poses = Some(SequencePoses {
                    key,
                    poses: outcome.and_then(|p| p),
                });
            }
        }
    }

    /// Compares the maps in a job when they or the match radius changed.
    pub(super) fn update_comparison(&mut self) {
        let Some(key) = self.maps.key() else {
            return;
        };
        let done = self
            .maps
            .comparison
            .as_ref()
            .is_some_and(|(k, _)| *k == key);
        if done || self.jobs.is_running(JobKey::MapCompare) {
            // A job for older inputs finishes first; the next frame starts one for these.
            return;
        }
        let (Some(a), Some(b)) = (self.maps.slot(MapSlot::A), self.maps.slot(MapSlot::B)) else {
            return;
        };
        if !(key.match_radius_mm.is_finite() && key.match_radius_mm > 0.0) {
            self.maps.comparison = Some((key, Err("the match radius must be > 0 mm".into())));
            return;
        }
        let (a_map, b_map) = (a.map.clone(), b.map.clone());
        let a_path = a.path.clone().unwrap_or_else(|| PathBuf::from(&a.label));
        let b_path = b.path.clone().unwrap_or_else(|| PathBuf::from(&b.label));
        let work = move |_: &JobProgress| {
            check_comparable(&a_map, &a_path, &b_map, &b_path).map_err(|e| e.to_string())?;
            Ok(compare_maps(
                &a_map.landmarks,
                &b_map.landmarks,
                key.match_radius_mm * 1e-3,
            ))
        };
        let job = self
            .jobs
            .spawn(JobKey::MapCompare, "Comparing maps", work, move |outcome| {
                MapsDone::Compared(key, outcome.and_then(|c| c).map(Box::new)).into()
            });
        if let Err(e) = job {
            self.message(Level::Error, e);
        }
    }

    /// Reads the poses of the sequence on screen in a job, once per sequence.
    pub(super) fn update_poses(&mut self) {
        let (Some(doc), Some(key)) = (&self.doc, self.current_key()) else {
            return;
        };
        let wanted = (doc.dataset.root.clone(), key.sequence.clone());
        let have = self.maps.poses.as_ref().is_some_and(|p| p.key == wanted);
        if have || self.jobs.is_running(JobKey::MapPoses) {
            return;
        }
        let Some(sequence) = doc.dataset.sequences.get(self.current.0) else {
            return;
        };
        let dir = sequence.dir.clone();
        let job = self.jobs.spawn(
            JobKey::MapPoses,
            "Reading poses",
            move |_| read_sequence_poses(&dir),
            move |outcome| MapsDone::Poses(wanted, outcome).into(),
        );
        if let Err(e) = job {
            self.message(Level::Error, e);
        }
    }

    /// Why the frame on screen has no footprint in the view, if it has none.
    pub(super) fn footprint_problem(&self) -> Option<String> {
        let doc = self.doc.as_ref()?;
        let key = self.current_key()?;
        if doc.dataset.meta.camera.is_none() {
            return Some("no footprint: the dataset has no camera block".into());
        }
        let poses = self.maps.poses.as_ref()?;
        if poses.key.1 != key.sequence {
            return None;
        }
        match &poses.poses {
            Err(e) => Some(format!("no footprint: {e}")),
            Ok(table) if table.get(&key.frame).is_none() => {
                Some(format!("no footprint: frame {} has no pose", key.frame))
            }
            Ok(_) => None,
        }
    }
}
