//! The map view: one or two landmark maps (DESIGN §4.6) in metres, their comparison
//! ([`crate::landmarks::compare_maps`], the code behind `stemmark compare-maps`) with its figures,
//! the ground footprint of the frame on screen, and a click on a landmark that opens the frame
//! that saw it best, zoomed on its SEP.
//!
//! Map A is the reference and map B the map scored against it, as in `compare-maps`. A map comes
//! from a `map.json` (or its folder, or a CSV of landmarks), read in a job, or is built here from
//! the sequence on screen through [`crate::landmarks::sequence::sequence_map`], the code behind
//! `stemmark landmarks`: from the annotations in memory, or from the predictions the review
//! shows (the model in use or an opened predictions folder). Poses are read in a job too; the UI
//! thread never reads a file.
//!
//! - [`jobs`]: reading, building and comparing maps, reading the poses for the footprint.
//! - [`window`]: the window with its controls and the comparison's figures.
//! - [`plot`]: the plot of the maps and the click on a landmark.
//! - [`open`]: opening the frame that saw a landmark best, and its highlight on the canvas.

mod jobs;
mod open;
mod plot;
mod window;

use std::path::PathBuf;

use crate::annotate::FrameKey;
use crate::dataset::poses::PoseTable;
use crate::geometry::Point;
use crate::landmarks::merge::MergeMethod;
use crate::landmarks::{Comparison, DEFAULT_MATCH_RADIUS_MM, DEFAULT_MERGE_RADIUS_MM, LandmarkMap};

use super::actions::JobKey;
use super::app::Workbench;
use super::command::Command;

pub(in crate::gui) use open::paint_highlight;
pub(in crate::gui) use window::maps_window;

/// Which of the two maps: A, the reference, or B, the map scored against it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MapSlot {
    A,
    B,
}

impl MapSlot {
    pub const BOTH: [MapSlot; 2] = [MapSlot::A, MapSlot::B];

    pub fn name(self) -> &'static str {
        match self {
            Self::A => "A",
            Self::B => "B",
        }
    }

    fn index(self) -> usize {
        match self {
            Self::A => 0,
            Self::B => 1,
        }
    }
}

/// Where a map's SEPs come from when it is built here.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BuildFrom {
    /// The annotations in memory, as the user sees them.
    Annotations,
    /// The predictions the review shows (the model in use or an opened predictions folder).
    Predictions,
}

/// What the map view's widgets ask for, applied after the frame like every action.
#[derive(Clone, Debug, PartialEq)]
pub enum MapAction {
    /// Read the map file typed for the slot (a file dialog when none is typed).
    Open(MapSlot),
    /// Build the map of the sequence on screen into the slot.
    Build(MapSlot, BuildFrom),
    /// Forget the slot's map.
    Close(MapSlot),
    /// Open the frame that saw landmark `id` of the slot's map best, zoomed on its SEP.
    OpenLandmark { slot: MapSlot, id: u64 },
    /// The map file typed for the slot.
    PathInput(MapSlot, String),
    /// The match radius and the settings of maps built here.
    Settings(MapSettings),
    /// Where the window was drawn, and how its plot mapped metres to the screen.
    Shown {
        window: Option<egui::Rect>,
        plot: Option<PlotLayout>,
    },
    /// The window was closed.
    CloseWindow,
}

/// How the plot mapped metres to the screen in a frame.
#[derive(Clone, Copy, Debug)]
pub struct PlotLayout(pub egui_plot::PlotTransform);

impl PartialEq for PlotLayout {
    /// The same rectangle on screen showing the same bounds.
    fn eq(&self, other: &Self) -> bool {
        self.0.frame() == other.0.frame() && self.0.bounds() == other.0.bounds()
    }
}

/// What the map view's settings row sets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapSettings {
    pub match_radius_mm: f64,
    pub merge: MergeMethod,
    pub merge_radius_mm: f64,
    pub use_model_cut_off: bool,
    pub min_score: f64,
}

/// A map on show.
pub struct ShownMap {
    pub map: LandmarkMap,
    /// The file it was read from; `None` for a map built here.
    pub path: Option<PathBuf>,
    /// What the view calls it: the sequence and source, and the file or "built here".
    pub label: String,
    /// Changes whenever the slot gets another map (for the comparison's key).
    revision: u64,
}

/// What a comparison was computed from: when any of it changes, the maps are compared again.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompareKey {
    revisions: [u64; 2],
    match_radius_mm: f64,
}

/// The dataset's root and a sequence's id.
pub type PosesKey = (PathBuf, String);

/// What a map view job ended with, applied by [`Workbench::apply_maps_done`].
pub enum MapsDone {
    /// A map read or built for a slot.
    Map(MapSlot, Result<Box<ShownMap>, String>),
    /// The two maps compared, for these inputs.
    Compared(CompareKey, Result<Box<Comparison>, String>),
    /// The poses of a sequence.
    Poses(PosesKey, Result<Result<PoseTable, String>, String>),
}

impl From<MapsDone> for super::actions::Action {
    fn from(done: MapsDone) -> Self {
        Self::MapsDone(done)
    }
}

/// The poses of one sequence, for the footprint of the frame on screen.
struct SequencePoses {
    key: PosesKey,
    poses: Result<PoseTable, String>,
}

/// The SEP of a landmark shown on the canvas after a click on it in the map.
#[derive(Clone, Debug, PartialEq)]
pub struct Highlight {
    pub key: FrameKey,
    pub at: Point,
    pub slot: MapSlot,
    pub landmark_id: u64,
}

/// State of the map view.
pub struct MapsState {
    pub open: bool,
    /// Where the window was last drawn.
    pub window: Option<egui::Rect>,
    /// The map files typed for A and B.
    pub path_input: [String; 2],
    maps: [Option<ShownMap>; 2],
    /// Landmarks at most this far apart may match, mm.
    pub match_radius_mm: f64,
    /// For maps built here: how SEPs of different frames become one plant.
    pub merge: MergeMethod,
    /// For maps built here with the paper's merge: SEPs of different frames closer than this are
    /// one plant, mm.
    pub merge_radius_mm: f64,
    /// For maps built from predictions: leave out detections scored below the model's cut-off
    /// (its card's; none where the model has no card) rather than below `min_score`.
    pub use_model_cut_off: bool,
    /// For maps built from predictions without the model's cut-off: detections scored below
    /// this are left out.
    pub min_score: f64,
    comparison: Option<(CompareKey, Result<Comparison, String>)>,
    poses: Option<SequencePoses>,
    /// The landmark last clicked.
    pub selected: Option<(MapSlot, u64)>,
    highlight: Option<Highlight>,
    next_revision: u64,
    /// How the plot mapped metres to the screen in the last frame.
    plot_transform: Option<PlotLayout>,
}

impl MapsState {
    /// How the plot mapped metres to the screen in the last frame.
    pub fn plot_layout(&self) -> Option<PlotLayout> {
        self.plot_transform
    }

    /// The settings row's values.
    pub fn settings(&self) -> MapSettings {
        MapSettings {
            match_radius_mm: self.match_radius_mm,
            merge: self.merge,
            merge_radius_mm: self.merge_radius_mm,
            use_model_cut_off: self.use_model_cut_off,
            min_score: self.min_score,
        }
    }
}

impl Default for MapsState {
    fn default() -> Self {
        Self {
            open: false,
            window: None,
            path_input: [String::new(), String::new()],
            maps: [None, None],
            match_radius_mm: DEFAULT_MATCH_RADIUS_MM,
            merge: MergeMethod::Gated,
            merge_radius_mm: DEFAULT_MERGE_RADIUS_MM,
            use_model_cut_off: true,
            min_score: 0.0,
            comparison: None,
            poses: None,
            selected: None,
            highlight: None,
            next_revision: 1,
            plot_transform: None,
        }
    }
}

impl Workbench {
    /// Where the map view's window was last drawn.
    pub fn maps_window_rect(&self) -> Option<egui::Rect> {
        self.maps.open.then_some(self.maps.window?)
    }
}

impl MapsState {
    fn slot(&self, slot: MapSlot) -> Option<&ShownMap> {
        self.maps.get(slot.index())?.as_ref()
    }

    fn put(&mut self, slot: MapSlot, mut shown: ShownMap) {
        shown.revision = self.next_revision;
        self.next_revision += 1;
        if self.selected.is_some_and(|(s, _)| s == slot) {
            self.selected = None;
        }
        if let Some(place) = self.maps.get_mut(slot.index()) {
            *place = Some(shown);
        }
    }

    fn key(&self) -> Option<CompareKey> {
        let (a, b) = (self.slot(MapSlot::A)?, self.slot(MapSlot::B)?);
        Some(CompareKey {
            revisions: [a.revision, b.revision],
            match_radius_mm: self.match_radius_mm,
        })
    }

    /// The comparison of the maps on show, when it is up to date.
    fn current_comparison(&self) -> Option<&Result<Comparison, String>> {
        let key = self.key()?;
        self.comparison
            .as_ref()
            .filter(|(k, _)| *k == key)
            .map(|(_, c)| c)
    }
}

impl Workbench {
    // ---- Queries (also used by the tests) ----

    pub fn maps_open(&self) -> bool {
        self.maps.open
    }

    /// The map in `slot`, when one is on show.
    pub fn map_in(&self, slot: MapSlot) -> Option<&LandmarkMap> {
        self.maps.slot(slot).map(|s| &s.map)
    }

    /// Whether a map is being read or built for `slot`.
    pub fn is_loading_map(&self, slot: MapSlot) -> bool {
        self.jobs.is_running(JobKey::MapRead(slot)) || self.jobs.is_running(JobKey::MapBuild(slot))
    }

    /// The comparison of maps A and B at the chosen match radius, once computed; an error when
    /// they cannot be compared.
    pub fn map_comparison(&self) -> Option<Result<&Comparison, &str>> {
        self.maps
            .current_comparison()
            .map(|c| c.as_ref().map_err(String::as_str))
    }

    /// The ground footprint of the frame on screen, metres (its image corners through the
    /// georeferencing), once its sequence's poses are read; `None` without a pose or camera.
    pub fn current_footprint_m(&self) -> Option<[[f64; 2]; 4]> {
        self.footprint().map(|(corners, _)| corners)
    }

    /// The SEP highlighted on the canvas after a click on a landmark.
    pub fn map_highlight(&self) -> Option<&Highlight> {
        self.maps.highlight.as_ref()
    }

    /// Where landmark `id` of the map in `slot` was drawn in the last frame, in UI points.
    pub fn landmark_in_ui(&self, slot: MapSlot, id: u64) -> Option<egui::Pos2> {
        let t = &self.maps.plot_transform.as_ref()?.0;
        let l = self.map_in(slot)?.landmarks.iter().find(|l| l.id == id)?;
        Some(t.position_from_point(&egui_plot::PlotPoint::new(l.x_m, l.y_m)))
    }

    /// Types `path` into the map file field of `slot` (as a user would).
    pub fn set_map_path(&mut self, slot: MapSlot, path: &str) {
        if let Some(input) = self.maps.path_input.get_mut(slot.index()) {
            path.clone_into(input);
        }
    }

    /// Sets the match radius, mm (as the slider does).
    pub fn set_match_radius_mm(&mut self, radius_mm: f64) {
        self.maps.match_radius_mm = radius_mm;
    }

    // ---- Commands and actions ----

    /// Runs one of the map view's commands.
    pub(in crate::gui) fn run_map_command(&mut self, command: Command) {
        match command {
            Command::ToggleMaps => self.maps.open = !self.maps.open,
            Command::OpenMapA => self.apply_map_action(MapAction::Open(MapSlot::A)),
            Command::OpenMapB => self.apply_map_action(MapAction::Open(MapSlot::B)),
            Command::BuildMapFromAnnotations => {
                self.apply_map_action(MapAction::Build(MapSlot::A, BuildFrom::Annotations))
            }
            Command::BuildMapFromPredictions => {
                self.apply_map_action(MapAction::Build(MapSlot::B, BuildFrom::Predictions))
            }
            _ => {}
        }
    }

    /// Applies what the map view's widgets asked for.
    pub(in crate::gui) fn apply_map_action(&mut self, action: MapAction) {
        match action {
            MapAction::Open(slot) => {
                self.maps.open = true;
                self.open_map(slot);
            }
            MapAction::Build(slot, from) => {
                self.maps.open = true;
                self.build_map(slot, from);
            }
            MapAction::Close(slot) => {
                if let Some(place) = self.maps.maps.get_mut(slot.index()) {
                    *place = None;
                }
                if self.maps.selected.is_some_and(|(s, _)| s == slot) {
                    self.maps.selected = None;
                }
            }
            MapAction::OpenLandmark { slot, id } => self.open_landmark(slot, id),
            MapAction::PathInput(slot, text) => {
                if let Some(input) = self.maps.path_input.get_mut(slot.index()) {
                    *input = text;
                }
            }
            MapAction::Settings(s) => {
                let maps = &mut self.maps;
                maps.match_radius_mm = s.match_radius_mm;
                maps.merge = s.merge;
                maps.merge_radius_mm = s.merge_radius_mm;
                maps.use_model_cut_off = s.use_model_cut_off;
                maps.min_score = s.min_score;
            }
            MapAction::Shown { window, plot } => {
                self.maps.window = window;
                self.maps.plot_transform = plot;
            }
            MapAction::CloseWindow => self.maps.open = false,
        }
    }

    /// Starts what is stale in the map view (the comparison, the poses of the sequence on
    /// screen). Called once per UI frame, after the actions.
    pub(in crate::gui) fn update_maps(&mut self) {
        if !self.maps.open {
            return;
        }
        self.update_comparison();
        self.update_poses();
    }

    /// The footprint of the frame on screen and its key, from the poses read for its sequence.
    fn footprint(&self) -> Option<([[f64; 2]; 4], FrameKey)> {
        let doc = self.doc.as_ref()?;
        let key = self.current_key()?;
        let poses = self.maps.poses.as_ref()?;
        if poses.key != (doc.dataset.root.clone(), key.sequence.clone()) {
            return None;
        }
        let pose = poses.poses.as_ref().ok()?.get(&key.frame)?;
        let camera = doc.dataset.meta.camera.as_ref()?;
        let image = &doc.loaded_annotation(&key)?.image;
        let corners =
            crate::landmarks::sequence::footprint_m(pose, camera, image.width, image.height);
        Some((corners, key))
    }
}
