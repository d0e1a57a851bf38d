//! Every change a user can make to one frame's annotation, applied purely and validated.
//!
//! The GUI turns input into an [`Edit`] and hands it to [`apply`]; nothing else mutates a
//! [`FrameAnnotation`]. An edit is either applied whole or refused with an [`EditError`] whose
//! message is written for the annotator (the GUI shows it on the canvas), and then the annotation
//! is exactly as it was.
//!
//! Contract of every edit:
//! - Coordinates are full-resolution image pixels (DESIGN §2). A coordinate must be finite and
//!   lie in the closed image rectangle `0 ≤ x ≤ width`, `0 ≤ y ≤ height`.
//! - Classes must be declared in `dataset.json`; a point class takes a point, a polygon class a
//!   polygon (DESIGN §3).
//! - Polygons must be valid emergence regions (DESIGN §4.1: at least 3 distinct vertices, area
//!   above 0.5 px², no self-intersection); their SEP is re-derived (area centroid) on every edit
//!   that changes their vertices.
//! - New plants get ids from [`FrameAnnotation::next_plant_id`], so ids are never reused.
//! - The first edit of the plants of an unlabelled frame marks the frame in progress.
//! - An edit that would change nothing (setting a flag to the value it has, an empty selection)
//!   succeeds with [`Applied::changed`] false, so callers need not record an undo step.

use crate::dataset::{DatasetMeta, FrameAnnotation, FrameStatus, GeometryKind, ImageSize, Plant};
use crate::geometry::{Point, PolygonError, normalized_ring, polygon_sep};

/// Key of [`Plant::extra`] that marks a plant as a proposal (e.g. copied from the previous
/// frame) that the annotator has not accepted yet. [`Edit::AddPlants`] removes it.
pub const PROPOSAL_KEY: &str = "stemmark_proposal";

/// One change to one frame's annotation.
#[derive(Clone, Debug, PartialEq)]
pub enum Edit {
    /// A new point plant (rosette) of a point class at `sep`.
    AddPoint { class: String, sep: Point },
    /// A new polygon plant (emergence region) of a polygon class; a closing vertex equal to the
    /// first and consecutive repeats are dropped.
    AddPolygon { class: String, vertices: Vec<Point> },
    /// Moves a plant so that its SEP lands on `to`; a polygon moves as a whole (translated by
    /// the same offset, its shape unchanged).
    MovePlant { plant_id: u64, to: Point },
    /// Moves vertex `index` of a polygon plant to `to`.
    MoveVertex {
        plant_id: u64,
        index: usize,
        to: Point,
    },
    /// Inserts a vertex `at` so that it becomes vertex `index` (0 ≤ index ≤ vertex count; on an
    /// edge from vertex i to i + 1 that is `index = i + 1`).
    InsertVertex {
        plant_id: u64,
        index: usize,
        at: Point,
    },
    /// Removes vertex `index` of a polygon plant (refused below 3 vertices).
    DeleteVertex { plant_id: u64, index: usize },
    /// Removes plants. Every id must exist.
    DeletePlants { plant_ids: Vec<u64> },
    /// Changes the class of plants. The new class must have the geometry of every plant.
    SetClass { plant_ids: Vec<u64>, class: String },
    /// Marks plants uncertain (left out of the ground truth, ignored by the evaluation) or not.
    SetUncertain {
        plant_ids: Vec<u64>,
        uncertain: bool,
    },
    /// Sets or clears (`None`, or only white space) a plant's note.
    SetNote { plant_id: u64, note: Option<String> },
    /// Sets the frame's status.
    SetStatus(FrameStatus),
    /// Adds whole plants, e.g. accepted proposals: each is validated like `AddPoint` or
    /// `AddPolygon`, gets a new id (its own id is ignored), has its polygon SEP re-derived and
    /// loses its [`PROPOSAL_KEY`] marker; its other fields (uncertain, note, extra) are kept.
    AddPlants(Vec<Plant>),
}

/// What an applied edit did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Applied {
    /// Whether the annotation changed (false for an edit that set what was already there).
    pub changed: bool,
    /// Ids of the plants the edit created, in order.
    pub new_plant_ids: Vec<u64>,
}

impl Applied {
    fn changed() -> Self {
        Self {
            changed: true,
            new_plant_ids: Vec::new(),
        }
    }

    fn unchanged() -> Self {
        Self::default()
    }

    /// The id of the single plant an `AddPoint` or `AddPolygon` created.
    pub fn new_plant_id(&self) -> Option<u64> {
        match self.new_plant_ids.as_slice() {
            [id] => Some(*id),
            _ => None,
        }
    }
}

/// Why an edit was refused. Messages are shown to the annotator as they are.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EditError {
    #[error("unknown class \"{0}\": it is not declared in dataset.json")]
    UnknownClass(String),
    #[error("class \"{class}\" is annotated with a {expected}, not a {given}")]
    WrongGeometry {
        class: String,
        expected: &'static str,
        given: &'static str,
    },
    #[error("the position ({x}, {y}) is not a finite number")]
    NonFinite { x: f64, y: f64 },
    #[error("the position ({x:.1}, {y:.1}) lies outside the {width}×{height} image")]
    OutsideImage {
        x: f64,
        y: f64,
        width: u32,
        height: u32,
    },
    #[error("invalid polygon: {0}")]
    InvalidPolygon(#[from] PolygonError),
    #[error("there is no plant with id {0} in this frame")]
    UnknownPlant(u64),
    #[error("plant {0} is a point, it has no vertices")]
    NotAPolygon(u64),
    #[error("plant {plant_id} has {count} vertices, there is no vertex {index}")]
    NoSuchVertex {
        plant_id: u64,
        index: usize,
        count: usize,
    },
    #[error("plant {0} is listed twice")]
    DuplicatePlant(u64),
}

fn geometry_name(kind: GeometryKind) -> &'static str {
    match kind {
        GeometryKind::Point => "point",
        GeometryKind::Polygon => "polygon",
    }
}

/// Applies `edit` to `ann`, or refuses it and leaves `ann` unchanged. See the module docs for
/// the contract.
pub fn apply(
    ann: &mut FrameAnnotation,
    meta: &DatasetMeta,
    edit: &Edit,
) -> Result<Applied, EditError> {
    // Every branch validates first and mutates only after every check passed, so a refusal
    // leaves the annotation untouched.
    let applied = match edit {
        Edit::AddPoint { class, sep } => {
            check_class(meta, class, GeometryKind::Point)?;
            check_inside(*sep, ann.image)?;
            let plant_id = ann.next_plant_id();
            ann.plants.push(Plant::point(plant_id, class, *sep));
            Applied {
                changed: true,
                new_plant_ids: vec![plant_id],
            }
        }
        Edit::AddPolygon { class, vertices } => {
            check_class(meta, class, GeometryKind::Polygon)?;
            let ring = normalized_ring(vertices);
            let sep = checked_polygon(&ring, ann.image)?;
            let plant_id = ann.next_plant_id();
            let mut plant = Plant::point(plant_id, class, sep);
            plant.polygon = Some(ring.into_iter().map(<[f64; 2]>::from).collect());
            ann.plants.push(plant);
            Applied {
                changed: true,
                new_plant_ids: vec![plant_id],
            }
        }
        Edit::MovePlant { plant_id, to } => {
            let plant = plant_index(ann, *plant_id)?;
            check_inside(*to, ann.image)?;
            let p = &ann.plants[plant];
            let from = p.sep_point();
            let (dx, dy) = (to.x - from.x, to.y - from.y);
            if dx == 0.0 && dy == 0.0 {
                Applied::unchanged()
            } else if let Some(polygon) = &p.polygon {
                let moved: Vec<Point> = polygon
                    .iter()
                    .map(|&[x, y]| Point::new(x + dx, y + dy))
                    .collect();
                let sep = checked_polygon(&moved, ann.image)?;
                set_polygon(&mut ann.plants[plant], moved, sep);
                Applied::changed()
            } else {
                ann.plants[plant].sep = (*to).into();
                Applied::changed()
            }
        }
        Edit::MoveVertex {
            plant_id,
            index,
            to,
        } => {
            let (plant, mut ring) = polygon_of(ann, *plant_id)?;
            let count = ring.len();
            let Some(vertex) = ring.get_mut(*index) else {
                return Err(no_such_vertex(*plant_id, *index, count));
            };
            if *vertex == *to {
                return Ok(Applied::unchanged());
            }
            *vertex = *to;
            let sep = checked_polygon(&ring, ann.image)?;
            set_polygon(&mut ann.plants[plant], ring, sep);
            Applied::changed()
        }
        Edit::InsertVertex {
            plant_id,
            index,
            at,
        } => {
            let (plant, mut ring) = polygon_of(ann, *plant_id)?;
            if *index > ring.len() {
                return Err(no_such_vertex(*plant_id, *index, ring.len()));
            }
            ring.insert(*index, *at);
            let sep = checked_polygon(&ring, ann.image)?;
            set_polygon(&mut ann.plants[plant], ring, sep);
            Applied::changed()
        }
        Edit::DeleteVertex { plant_id, index } => {
            let (plant, mut ring) = polygon_of(ann, *plant_id)?;
            if *index >= ring.len() {
                return Err(no_such_vertex(*plant_id, *index, ring.len()));
            }
            ring.remove(*index);
            let sep = checked_polygon(&ring, ann.image)?;
            set_polygon(&mut ann.plants[plant], ring, sep);
            Applied::changed()
        }
        Edit::DeletePlants { plant_ids } => {
            check_selection(ann, plant_ids)?;
            if plant_ids.is_empty() {
                Applied::unchanged()
            } else {
                ann.plants.retain(|p| !plant_ids.contains(&p.id));
                Applied::changed()
            }
        }
        Edit::SetClass { plant_ids, class } => {
            check_selection(ann, plant_ids)?;
            let Some(def) = meta.class(class) else {
                return Err(EditError::UnknownClass(class.clone()));
            };
            for p in ann.plants.iter().filter(|p| plant_ids.contains(&p.id)) {
                let kind = plant_geometry(p);
                if kind != def.geometry {
                    return Err(EditError::WrongGeometry {
                        class: class.clone(),
                        expected: geometry_name(def.geometry),
                        given: geometry_name(kind),
                    });
                }
            }
            let mut changed = false;
            for p in ann.plants.iter_mut().filter(|p| plant_ids.contains(&p.id)) {
                if p.class != *class {
                    p.class.clone_from(class);
                    changed = true;
                }
            }
            Applied {
                changed,
                new_plant_ids: Vec::new(),
            }
        }
        Edit::SetUncertain {
            plant_ids,
            uncertain,
        } => {
            check_selection(ann, plant_ids)?;
            let mut changed = false;
            for p in ann.plants.iter_mut().filter(|p| plant_ids.contains(&p.id)) {
                if p.uncertain != *uncertain {
                    p.uncertain = *uncertain;
                    changed = true;
                }
            }
            Applied {
                changed,
                new_plant_ids: Vec::new(),
            }
        }
        Edit::SetNote { plant_id, note } => {
            let plant = plant_index(ann, *plant_id)?;
            let note = note
                .as_deref()
                .map(str::trim)
                .filter(|n| !n.is_empty())
                .map(str::to_owned);
            if ann.plants[plant].note == note {
                Applied::unchanged()
            } else {
                ann.plants[plant].note = note;
                Applied::changed()
            }
        }
        Edit::SetStatus(status) => {
            if ann.status == *status {
                return Ok(Applied::unchanged());
            }
            ann.status = *status;
            // The status was set explicitly: no automatic change below.
            return Ok(Applied::changed());
        }
        Edit::AddPlants(plants) => {
            let accepted = (ann.next_plant_id()..)
                .zip(plants)
                .map(|(plant_id, p)| accepted_plant(p, plant_id, meta, ann.image))
                .collect::<Result<Vec<_>, _>>()?;
            let new_plant_ids = accepted.iter().map(|p| p.id).collect();
            ann.plants.extend(accepted);
            Applied {
                changed: !plants.is_empty(),
                new_plant_ids,
            }
        }
    };
    if applied.changed && ann.status == FrameStatus::Unlabelled {
        ann.status = FrameStatus::InProgress;
    }
    Ok(applied)
}

/// Whether a plant is annotated as a point or as a polygon (by its data, not its class).
pub fn plant_geometry(plant: &Plant) -> GeometryKind {
    if plant.polygon.is_some() {
        GeometryKind::Polygon
    } else {
        GeometryKind::Point
    }
}

/// Whether a plant carries the [`PROPOSAL_KEY`] marker.
pub fn is_proposal(plant: &Plant) -> bool {
    plant.extra.contains_key(PROPOSAL_KEY)
}

fn check_class(meta: &DatasetMeta, class: &str, given: GeometryKind) -> Result<(), EditError> {
    let Some(def) = meta.class(class) else {
        return Err(EditError::UnknownClass(class.to_owned()));
    };
    if def.geometry != given {
        return Err(EditError::WrongGeometry {
            class: class.to_owned(),
            expected: geometry_name(def.geometry),
            given: geometry_name(given),
        });
    }
    Ok(())
}

fn check_inside(p: Point, image: ImageSize) -> Result<(), EditError> {
    if !p.is_finite() {
        return Err(EditError::NonFinite { x: p.x, y: p.y });
    }
    let inside = (0.0..=f64::from(image.width)).contains(&p.x)
        && (0.0..=f64::from(image.height)).contains(&p.y);
    if !inside {
        return Err(EditError::OutsideImage {
            x: p.x,
            y: p.y,
            width: image.width,
            height: image.height,
        });
    }
    Ok(())
}

/// Checks every vertex and the polygon (DESIGN §4.1) and returns its SEP.
fn checked_polygon(ring: &[Point], image: ImageSize) -> Result<Point, EditError> {
    for &v in ring {
        check_inside(v, image)?;
    }
    Ok(polygon_sep(ring)?.centroid)
}

fn set_polygon(plant: &mut Plant, ring: Vec<Point>, sep: Point) {
    plant.sep = sep.into();
    plant.polygon = Some(ring.into_iter().map(<[f64; 2]>::from).collect());
}

fn plant_index(ann: &FrameAnnotation, plant_id: u64) -> Result<usize, EditError> {
    ann.plants
        .iter()
        .position(|p| p.id == plant_id)
        .ok_or(EditError::UnknownPlant(plant_id))
}

/// The index of a polygon plant and a copy of its vertices.
fn polygon_of(ann: &FrameAnnotation, plant_id: u64) -> Result<(usize, Vec<Point>), EditError> {
    let index = plant_index(ann, plant_id)?;
    let Some(polygon) = ann.plants.get(index).and_then(|p| p.polygon.as_ref()) else {
        return Err(EditError::NotAPolygon(plant_id));
    };
    Ok((index, polygon.iter().copied().map(Point::from).collect()))
}

fn no_such_vertex(plant_id: u64, index: usize, count: usize) -> EditError {
    EditError::NoSuchVertex {
        plant_id,
        index,
        count,
    }
}

fn check_selection(ann: &FrameAnnotation, plant_ids: &[u64]) -> Result<(), EditError> {
    for (i, &plant_id) in plant_ids.iter().enumerate() {
        if plant_ids[..i].contains(&plant_id) {
            return Err(EditError::DuplicatePlant(plant_id));
        }
        plant_index(ann, plant_id)?;
    }
    Ok(())
}

fn accepted_plant(
    plant: &Plant,
    plant_id: u64,
    meta: &DatasetMeta,
    image: ImageSize,
) -> Result<Plant, EditError> {
    let kind = plant_geometry(plant);
    check_class(meta, &plant.class, kind)?;
    let mut accepted = plant.clone();
    accepted.id = plant_id;
    accepted.extra.remove(PROPOSAL_KEY);
    match &plant.polygon {
        Some(polygon) => {
            let given: Vec<Point> = polygon.iter().copied().map(Point::from).collect();
            let ring = normalized_ring(&given);
            let sep = checked_polygon(&ring, image)?;
            set_polygon(&mut accepted, ring, sep);
        }
        None => check_inside(plant.sep_point(), image)?,
    }
    Ok(accepted)
}

#[cfg(test)]
mod tests;
