//! The annotation tools (point, polygon, select) as plain state machines: they read a
//! [`ToolInput`] of our own (the pointer in image pixels, the keys) and the annotation, and
//! return [`ToolEffect`]s (edits to apply, selections, messages). No egui here, so every gesture
//! is testable without a window.

use std::collections::BTreeSet;

use crate::annotate::Edit;
use crate::dataset::{FrameAnnotation, Plant};
use crate::geometry::{Point, polygon_sep};

/// Which tool the canvas uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ToolKind {
    #[default]
    Point,
    Polygon,
    Select,
}

/// The input of one UI frame, in image pixels.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ToolInput {
    /// The pointer over the canvas, in full-resolution image pixels; `None` off the canvas.
    pub pointer: Option<Point>,
    /// The primary button went down this frame (over the canvas).
    pub pressed: bool,
    /// The primary button is held.
    pub down: bool,
    /// The primary button went up this frame.
    pub released: bool,
    /// How far from a marker, in image pixels, a press still hits it (a few screen points at the
    /// current zoom).
    pub pick_radius_px: f64,
    pub enter: bool,
    pub backspace: bool,
    pub escape: bool,
    pub delete: bool,
    /// Shift held: a click adds to the selection instead of replacing it.
    pub shift: bool,
}

/// What a tool asks the application to do, in order.
#[derive(Clone, Debug, PartialEq)]
pub enum ToolEffect {
    /// Apply this edit through the frame's history (refusals are shown on the canvas).
    Edit(Edit),
    /// A drag starts: the following edits until [`ToolEffect::EndInteraction`] are one undo step.
    BeginInteraction,
    EndInteraction,
    /// Replace the selection.
    Select(BTreeSet<u64>),
    /// A message for the canvas.
    Message(String),
}

/// What is being dragged.
#[derive(Clone, Debug, PartialEq)]
enum Drag {
    /// A plant, grabbed `offset` away from its SEP.
    Plant {
        plant_id: u64,
        offset: (f64, f64),
        last: Point,
    },
    Vertex {
        plant_id: u64,
        index: usize,
        last: Point,
    },
    /// A selection box from this corner.
    Box { from: Point },
}

/// The state of the tools between frames.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tools {
    pub kind: ToolKind,
    /// Vertices of the polygon being drawn (polygon tool).
    pub drawing: Vec<Point>,
    /// Selected plant ids.
    pub selection: BTreeSet<u64>,
    /// Drags never move plants (select tool lock against accidents).
    pub drag_lock: bool,
    drag: Option<Drag>,
}

impl Tools {
    pub fn new() -> Self {
        Self::default()
    }

    /// Switches tool; a polygon in progress is dropped.
    pub fn set_kind(&mut self, kind: ToolKind) {
        if kind != self.kind {
            self.drawing.clear();
            self.drag = None;
        }
        self.kind = kind;
    }

    /// Forgets everything tied to a frame (on a frame switch).
    pub fn reset_frame(&mut self) {
        self.drawing.clear();
        self.selection.clear();
        self.drag = None;
    }

    /// Whether a drag is in progress (for the caller's undo grouping and repaint).
    pub fn is_dragging(&self) -> bool {
        self.drag.is_some()
    }

    /// The corners of the selection box being dragged, if any.
    pub fn selection_box(&self, pointer: Option<Point>) -> Option<(Point, Point)> {
        match (&self.drag, pointer) {
            (Some(Drag::Box { from }), Some(to)) => Some((*from, to)),
            _ => None,
        }
    }

    /// The live centroid of the polygon being drawn (with the pointer as its next vertex when
    /// given), when that polygon is valid.
    pub fn drawing_centroid(&self, pointer: Option<Point>) -> Option<Point> {
        let mut ring = self.drawing.clone();
        ring.extend(pointer);
        polygon_sep(&ring).ok().map(|s| s.centroid)
    }

    /// Handles one frame of input. `class` is the current class (its geometry picks the tool
    /// for new plants: the caller keeps them consistent).
    pub fn handle(
        &mut self,
        input: &ToolInput,
        ann: Option<&FrameAnnotation>,
        class: &str,
    ) -> Vec<ToolEffect> {
        let mut effects = Vec::new();
        let empty = FrameAnnotation::new(crate::dataset::ImageSize {
            width: 1,
            height: 1,
        });
        let ann = ann.unwrap_or(&empty);
        self.keys(input, ann, class, &mut effects);
        if let Some(pos) = input.pointer {
            if input.pressed {
                self.press(pos, input, ann, class, &mut effects);
            } else if input.down {
                self.drag_to(pos, &mut effects);
            }
        }
        if input.released || (!input.down && !input.pressed && self.drag.is_some()) {
            self.release(input.pointer, ann, input.shift, &mut effects);
        }
        effects
    }

    fn keys(
        &mut self,
        input: &ToolInput,
        ann: &FrameAnnotation,
        class: &str,
        effects: &mut Vec<ToolEffect>,
    ) {
        if self.kind == ToolKind::Polygon && !self.drawing.is_empty() {
            if input.escape {
                self.drawing.clear();
                effects.push(ToolEffect::Message("Polygon cancelled".into()));
            } else if input.backspace {
                self.drawing.pop();
            } else if input.enter {
                self.close_polygon(class, effects);
            }
            return;
        }
        if input.delete || input.backspace {
            // A vertex under the pointer goes first (polygon tool), else the selection.
            if self.kind == ToolKind::Polygon
                && let Some(pos) = input.pointer
                && let Some((plant_id, index)) = nearest_vertex(ann, pos, input.pick_radius_px)
            {
                effects.push(ToolEffect::Edit(Edit::DeleteVertex { plant_id, index }));
                return;
            }
            if input.delete && !self.selection.is_empty() {
                effects.push(ToolEffect::Edit(Edit::DeletePlants {
                    plant_ids: self.selection.iter().copied().collect(),
                }));
                self.selection.clear();
                effects.push(ToolEffect::Select(BTreeSet::new()));
            }
        }
        if input.escape && !self.selection.is_empty() {
            self.selection.clear();
            effects.push(ToolEffect::Select(BTreeSet::new()));
        }
    }

    fn close_polygon(&mut self, class: &str, effects: &mut Vec<ToolEffect>) {
        if self.drawing.len() < 3 {
            effects.push(ToolEffect::Message(format!(
                "A polygon needs at least 3 vertices, this one has {}",
                self.drawing.len()
            )));
            return;
        }
        // The drawing is kept until the edit is accepted: the caller calls
        // `polygon_accepted` then, so a refused polygon can be fixed with Backspace.
        effects.push(ToolEffect::Edit(Edit::AddPolygon {
            class: class.to_owned(),
            vertices: self.drawing.clone(),
        }));
    }

    /// Tells the tool that its polygon became a plant: the drawing is cleared and it is selected.
    pub fn polygon_accepted(&mut self, plant_id: u64) {
        self.drawing.clear();
        self.selection = BTreeSet::from([plant_id]);
    }

    fn press(
        &mut self,
        pos: Point,
        input: &ToolInput,
        ann: &FrameAnnotation,
        class: &str,
        effects: &mut Vec<ToolEffect>,
    ) {
        let radius = input.pick_radius_px;
        match self.kind {
            ToolKind::Point => {
                if let Some(plant) = nearest_plant(ann, pos, radius) {
                    self.select_one(plant.id, effects);
                    self.grab(plant, pos, effects);
                } else {
                    effects.push(ToolEffect::Edit(Edit::AddPoint {
                        class: class.to_owned(),
                        sep: pos,
                    }));
                }
            }
            ToolKind::Polygon => {
                if !self.drawing.is_empty() {
                    let closes = self.drawing.len() >= 3
                        && self
                            .drawing
                            .first()
                            .is_some_and(|first| first.distance(pos) <= radius);
                    if closes {
                        self.close_polygon(class, effects);
                    } else {
                        self.drawing.push(pos);
                    }
                    return;
                }
                if let Some((plant_id, index)) = nearest_vertex(ann, pos, radius) {
                    self.select_one(plant_id, effects);
                    if !self.drag_lock {
                        effects.push(ToolEffect::BeginInteraction);
                        self.drag = Some(Drag::Vertex {
                            plant_id,
                            index,
                            last: pos,
                        });
                    }
                } else if let Some((plant_id, index)) = nearest_edge(ann, pos, radius) {
                    self.select_one(plant_id, effects);
                    if !self.drag_lock {
                        effects.push(ToolEffect::BeginInteraction);
                        effects.push(ToolEffect::Edit(Edit::InsertVertex {
                            plant_id,
                            index,
                            at: pos,
                        }));
                        self.drag = Some(Drag::Vertex {
                            plant_id,
                            index,
                            last: pos,
                        });
                    }
                } else {
                    self.drawing.push(pos);
                }
            }
            ToolKind::Select => {
                if let Some(plant) =
                    nearest_plant(ann, pos, radius).or_else(|| plant_containing(ann, pos))
                {
                    if input.shift {
                        let mut selection = self.selection.clone();
                        if !selection.remove(&plant.id) {
                            selection.insert(plant.id);
                        }
                        self.selection = selection.clone();
                        effects.push(ToolEffect::Select(selection));
                    } else {
                        if !self.selection.contains(&plant.id) {
                            self.select_one(plant.id, effects);
                        }
                        self.grab(plant, pos, effects);
                    }
                } else {
                    self.drag = Some(Drag::Box { from: pos });
                }
            }
        }
    }

    fn select_one(&mut self, plant_id: u64, effects: &mut Vec<ToolEffect>) {
        self.selection = BTreeSet::from([plant_id]);
        effects.push(ToolEffect::Select(self.selection.clone()));
    }

    fn grab(&mut self, plant: &Plant, pos: Point, effects: &mut Vec<ToolEffect>) {
        if self.drag_lock {
            return;
        }
        let sep = plant.sep_point();
        effects.push(ToolEffect::BeginInteraction);
        self.drag = Some(Drag::Plant {
            plant_id: plant.id,
            offset: (pos.x - sep.x, pos.y - sep.y),
            last: pos,
        });
    }

    fn drag_to(&mut self, pos: Point, effects: &mut Vec<ToolEffect>) {
        match &mut self.drag {
            Some(Drag::Plant {
                plant_id,
                offset,
                last,
            }) if *last != pos => {
                *last = pos;
                effects.push(ToolEffect::Edit(Edit::MovePlant {
                    plant_id: *plant_id,
                    to: Point::new(pos.x - offset.0, pos.y - offset.1),
                }));
            }
            Some(Drag::Vertex {
                plant_id,
                index,
                last,
            }) if *last != pos => {
                *last = pos;
                effects.push(ToolEffect::Edit(Edit::MoveVertex {
                    plant_id: *plant_id,
                    index: *index,
                    to: pos,
                }));
            }
            _ => {}
        }
    }

    fn release(
        &mut self,
        pos: Option<Point>,
        ann: &FrameAnnotation,
        shift: bool,
        effects: &mut Vec<ToolEffect>,
    ) {
        match self.drag.take() {
            Some(Drag::Plant { .. } | Drag::Vertex { .. }) => {
                effects.push(ToolEffect::EndInteraction);
            }
            Some(Drag::Box { from }) => {
                let to = pos.unwrap_or(from);
                let (x0, x1) = (from.x.min(to.x), from.x.max(to.x));
                let (y0, y1) = (from.y.min(to.y), from.y.max(to.y));
                let inside: BTreeSet<u64> = ann
                    .plants
                    .iter()
                    .filter(|p| {
                        let s = p.sep_point();
                        (x0..=x1).contains(&s.x) && (y0..=y1).contains(&s.y)
                    })
                    .map(|p| p.id)
                    .collect();
                let selection = if shift {
                    self.selection.union(&inside).copied().collect()
                } else {
                    inside
                };
                self.selection = selection.clone();
                effects.push(ToolEffect::Select(selection));
            }
            None => {}
        }
    }
}

/// The plant whose SEP is nearest to `pos` within `radius` (ties: the lower id).
pub fn nearest_plant(ann: &FrameAnnotation, pos: Point, radius: f64) -> Option<&Plant> {
    let r2 = radius * radius;
    ann.plants
        .iter()
        .map(|p| (p.sep_point().distance_squared(pos), p))
        .filter(|(d2, _)| *d2 <= r2)
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.id.cmp(&b.1.id)))
        .map(|(_, p)| p)
}

/// The polygon plant whose emergence region contains `pos` (even-odd rule), if any.
pub fn plant_containing(ann: &FrameAnnotation, pos: Point) -> Option<&Plant> {
    ann.plants.iter().find(|p| {
        p.polygon
            .as_deref()
            .is_some_and(|ring| point_in_polygon(ring, pos))
    })
}

fn point_in_polygon(ring: &[[f64; 2]], pos: Point) -> bool {
    let mut inside = false;
    let n = ring.len();
    for i in 0..n {
        let (Some(a), Some(b)) = (ring.get(i), ring.get((i + 1) % n)) else {
            continue;
        };
        if (a[1] > pos.y) != (b[1] > pos.y) {
            let x = a[0] + (pos.y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if pos.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// The polygon vertex (plant id, vertex index) nearest to `pos` within `radius`.
pub fn nearest_vertex(ann: &FrameAnnotation, pos: Point, radius: f64) -> Option<(u64, usize)> {
    let r2 = radius * radius;
    ann.plants
        .iter()
        .filter_map(|p| p.polygon.as_deref().map(|ring| (p.id, ring)))
        .flat_map(|(id, ring)| {
            ring.iter()
                .enumerate()
                .map(move |(i, &v)| (Point::from(v).distance_squared(pos), id, i))
        })
        .filter(|(d2, _, _)| *d2 <= r2)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, id, i)| (id, i))
}

/// The polygon edge nearest to `pos` within `radius`, as (plant id, index of the vertex to
/// insert there: the edge from vertex i to i + 1 gives i + 1).
pub fn nearest_edge(ann: &FrameAnnotation, pos: Point, radius: f64) -> Option<(u64, usize)> {
    let mut best: Option<(f64, u64, usize)> = None;
    for plant in &ann.plants {
        let Some(ring) = plant.polygon.as_deref() else {
            continue;
        };
        let n = ring.len();
        for i in 0..n {
            let (Some(&a), Some(&b)) = (ring.get(i), ring.get((i + 1) % n)) else {
                continue;
            };
            let d = distance_to_segment(pos, a.into(), b.into());
            if d <= radius && best.is_none_or(|(bd, _, _)| d < bd) {
                best = Some((d, plant.id, i + 1));
            }
        }
    }
    best.map(|(_, id, index)| (id, index))
}

fn distance_to_segment(p: Point, a: Point, b: Point) -> f64 {
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.x - a.x) * dx + (p.y - a.y) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    p.distance(Point::new(a.x + t * dx, a.y + t * dy))
}

#[cfg(test)]
mod tests;
