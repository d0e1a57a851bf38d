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
use crate::geometry::{Point, PolygonError, polygon_sep};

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

/// Drops consecutive repeated vertices and a closing vertex equal to the first, so that stored
/// vertex indices are the ones the annotator sees.
fn normalized_ring(vertices: &[Point]) -> Vec<Point> {
    let mut ring: Vec<Point> = Vec::with_capacity(vertices.len());
    for &v in vertices {
        if ring.last() != Some(&v) {
            ring.push(v);
        }
    }
    while ring.len() > 1 && ring.first() == ring.last() {
        ring.pop();
    }
    ring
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
mod tests {
    use super::*;
    use crate::dataset::Extra;

    fn meta() -> DatasetMeta {
        DatasetMeta::new("test")
    }

    fn frame() -> FrameAnnotation {
        FrameAnnotation::new(ImageSize {
            width: 100,
            height: 80,
        })
    }

    fn square(x: f64, y: f64, side: f64) -> Vec<Point> {
        vec![
            Point::new(x, y),
            Point::new(x + side, y),
            Point::new(x + side, y + side),
            Point::new(x, y + side),
        ]
    }

    fn add_point(ann: &mut FrameAnnotation, x: f64, y: f64) -> u64 {
        let edit = Edit::AddPoint {
            class: "sugar_beet".into(),
            sep: Point::new(x, y),
        };
        apply(ann, &meta(), &edit)
            .expect("valid")
            .new_plant_id()
            .expect("one plant")
    }

    fn add_square(ann: &mut FrameAnnotation, x: f64, y: f64, side: f64) -> u64 {
        let edit = Edit::AddPolygon {
            class: "grass_weed".into(),
            vertices: square(x, y, side),
        };
        apply(ann, &meta(), &edit)
            .expect("valid")
            .new_plant_id()
            .expect("one plant")
    }

    fn plant(ann: &FrameAnnotation, plant_id: u64) -> &Plant {
        ann.plants
            .iter()
            .find(|p| p.id == plant_id)
            .expect("plant exists")
    }

    /// Applies an edit that must be refused and checks the annotation is unchanged.
    fn refused(ann: &mut FrameAnnotation, edit: Edit) -> EditError {
        let before = ann.clone();
        let err = apply(ann, &meta(), &edit).expect_err("refused");
        assert_eq!(*ann, before, "a refused edit changed the annotation");
        assert!(!err.to_string().is_empty());
        err
    }

    #[test]
    fn add_point_gets_next_id_and_marks_frame_in_progress() {
        let mut ann = frame();
        assert_eq!(ann.status, FrameStatus::Unlabelled);
        let a = add_point(&mut ann, 10.0, 20.0);
        let b = add_point(&mut ann, 0.0, 80.0);
        assert_eq!((a, b), (1, 2));
        assert_eq!(ann.status, FrameStatus::InProgress);
        assert_eq!(plant(&ann, a).sep, [10.0, 20.0]);
        assert_eq!(plant(&ann, b).polygon, None);
    }

    #[test]
    fn first_edit_keeps_a_done_status() {
        let mut ann = frame();
        ann.status = FrameStatus::Done;
        add_point(&mut ann, 1.0, 1.0);
        assert_eq!(ann.status, FrameStatus::Done);
    }

    #[test]
    fn ids_are_not_reused_after_delete() {
        let mut ann = frame();
        add_point(&mut ann, 1.0, 1.0);
        let b = add_point(&mut ann, 2.0, 2.0);
        let edit = Edit::DeletePlants { plant_ids: vec![b] };
        assert!(apply(&mut ann, &meta(), &edit).expect("ok").changed);
        assert_eq!(add_point(&mut ann, 3.0, 3.0), 2);
        // Ids follow the largest id, so a deleted last plant's id is reused only if it was the
        // largest; a deleted middle plant's is not.
        let c = add_point(&mut ann, 4.0, 4.0);
        let edit = Edit::DeletePlants { plant_ids: vec![1] };
        apply(&mut ann, &meta(), &edit).expect("ok");
        assert_eq!(add_point(&mut ann, 5.0, 5.0), c + 1);
    }

    #[test]
    fn add_point_refusals() {
        let mut ann = frame();
        add_point(&mut ann, 5.0, 5.0);
        let at = |x, y| Edit::AddPoint {
            class: "sugar_beet".into(),
            sep: Point::new(x, y),
        };
        assert!(matches!(
            refused(&mut ann, at(f64::NAN, 1.0)),
            EditError::NonFinite { .. }
        ));
        assert!(matches!(
            refused(&mut ann, at(1.0, f64::INFINITY)),
            EditError::NonFinite { .. }
        ));
        assert!(matches!(
            refused(&mut ann, at(-0.1, 1.0)),
            EditError::OutsideImage { .. }
        ));
        assert!(matches!(
            refused(&mut ann, at(1.0, 80.01)),
            EditError::OutsideImage { .. }
        ));
        let unknown = Edit::AddPoint {
            class: "maize".into(),
            sep: Point::new(1.0, 1.0),
        };
        assert_eq!(
            refused(&mut ann, unknown),
            EditError::UnknownClass("maize".into())
        );
        let polygon_class = Edit::AddPoint {
            class: "grass_weed".into(),
            sep: Point::new(1.0, 1.0),
        };
        assert!(matches!(
            refused(&mut ann, polygon_class),
            EditError::WrongGeometry { .. }
        ));
    }

    #[test]
    fn add_polygon_derives_centroid_and_drops_closing_vertex() {
        let mut ann = frame();
        let mut ring = square(10.0, 20.0, 4.0);
        ring.push(ring[0]);
        ring.insert(1, ring[0]);
        let edit = Edit::AddPolygon {
            class: "grass_weed".into(),
            vertices: ring,
        };
        let id = apply(&mut ann, &meta(), &edit)
            .expect("valid")
            .new_plant_id()
            .expect("one");
        let p = plant(&ann, id);
        assert_eq!(p.sep, [12.0, 22.0]);
        assert_eq!(p.polygon.as_ref().map(Vec::len), Some(4));
        assert_eq!(ann.status, FrameStatus::InProgress);
    }

    #[test]
    fn add_polygon_refusals() {
        let mut ann = frame();
        let poly = |class: &str, vertices: Vec<Point>| Edit::AddPolygon {
            class: class.into(),
            vertices,
        };
        let two = vec![Point::new(1.0, 1.0), Point::new(5.0, 5.0)];
        assert_eq!(
            refused(&mut ann, poly("grass_weed", two)),
            EditError::InvalidPolygon(PolygonError::TooFewVertices(2))
        );
        let tiny = vec![
            Point::new(1.0, 1.0),
            Point::new(2.0, 1.0),
            Point::new(1.0, 1.9),
        ];
        assert!(matches!(
            refused(&mut ann, poly("grass_weed", tiny)),
            EditError::InvalidPolygon(PolygonError::TooSmall { .. })
        ));
        let bowtie = vec![
            Point::new(0.0, 0.0),
            Point::new(4.0, 4.0),
            Point::new(4.0, 0.0),
            Point::new(0.0, 4.0),
        ];
        assert!(matches!(
            refused(&mut ann, poly("grass_weed", bowtie)),
            EditError::InvalidPolygon(PolygonError::SelfIntersecting { .. })
        ));
        assert!(matches!(
            refused(&mut ann, poly("grass_weed", square(98.0, 10.0, 4.0))),
            EditError::OutsideImage { .. }
        ));
        assert!(matches!(
            refused(&mut ann, poly("sugar_beet", square(10.0, 10.0, 4.0))),
            EditError::WrongGeometry { .. }
        ));
        let mut nan = square(10.0, 10.0, 4.0);
        nan[2].y = f64::NAN;
        assert!(matches!(
            refused(&mut ann, poly("grass_weed", nan)),
            EditError::NonFinite { .. }
        ));
        assert_eq!(ann.status, FrameStatus::Unlabelled);
    }

    #[test]
    fn move_point_and_polygon() {
        let mut ann = frame();
        let p = add_point(&mut ann, 10.0, 10.0);
        let q = add_square(&mut ann, 20.0, 20.0, 10.0);
        let edit = Edit::MovePlant {
            plant_id: p,
            to: Point::new(11.5, 12.25),
        };
        assert!(apply(&mut ann, &meta(), &edit).expect("ok").changed);
        assert_eq!(plant(&ann, p).sep, [11.5, 12.25]);

        let edit = Edit::MovePlant {
            plant_id: q,
            to: Point::new(30.0, 40.0),
        };
        assert!(apply(&mut ann, &meta(), &edit).expect("ok").changed);
        let moved = plant(&ann, q);
        assert_eq!(moved.sep, [30.0, 40.0]);
        assert_eq!(
            moved.polygon.as_deref(),
            Some(&[[25.0, 35.0], [35.0, 35.0], [35.0, 45.0], [25.0, 45.0]][..])
        );
        let same = Edit::MovePlant {
            plant_id: q,
            to: Point::new(30.0, 40.0),
        };
        assert!(!apply(&mut ann, &meta(), &same).expect("ok").changed);
    }

    #[test]
    fn move_refusals() {
        let mut ann = frame();
        let p = add_point(&mut ann, 10.0, 10.0);
        let q = add_square(&mut ann, 20.0, 20.0, 10.0);
        let to = |plant_id, x, y| Edit::MovePlant {
            plant_id,
            to: Point::new(x, y),
        };
        assert_eq!(
            refused(&mut ann, to(99, 1.0, 1.0)),
            EditError::UnknownPlant(99)
        );
        assert!(matches!(
            refused(&mut ann, to(p, 101.0, 1.0)),
            EditError::OutsideImage { .. }
        ));
        // The SEP lands inside but a vertex would leave the image.
        assert!(matches!(
            refused(&mut ann, to(q, 97.0, 40.0)),
            EditError::OutsideImage { .. }
        ));
        assert!(matches!(
            refused(&mut ann, to(p, f64::NAN, 1.0)),
            EditError::NonFinite { .. }
        ));
    }

    #[test]
    fn vertex_edits_rederive_the_sep() {
        let mut ann = frame();
        let q = add_square(&mut ann, 0.0, 0.0, 6.0);
        // Move (6, 6) to (6, 12): a right trapezoid.
        let edit = Edit::MoveVertex {
            plant_id: q,
            index: 2,
            to: Point::new(6.0, 12.0),
        };
        assert!(apply(&mut ann, &meta(), &edit).expect("ok").changed);
        let expected = polygon_sep(&[
            Point::new(0.0, 0.0),
            Point::new(6.0, 0.0),
            Point::new(6.0, 12.0),
            Point::new(0.0, 6.0),
        ])
        .expect("valid")
        .centroid;
        assert_eq!(plant(&ann, q).sep, <[f64; 2]>::from(expected));

        // Insert a vertex on the edge from vertex 0 to 1 (collinear: the SEP stays).
        let edit = Edit::InsertVertex {
            plant_id: q,
            index: 1,
            at: Point::new(3.0, 0.0),
        };
        apply(&mut ann, &meta(), &edit).expect("ok");
        assert_eq!(plant(&ann, q).polygon.as_ref().map(Vec::len), Some(5));
        assert_eq!(plant(&ann, q).sep, <[f64; 2]>::from(expected));
        let edit = Edit::DeleteVertex {
            plant_id: q,
            index: 1,
        };
        apply(&mut ann, &meta(), &edit).expect("ok");
        assert_eq!(plant(&ann, q).polygon.as_ref().map(Vec::len), Some(4));
        // Append after the last vertex.
        let edit = Edit::InsertVertex {
            plant_id: q,
            index: 4,
            at: Point::new(0.0, 3.0),
        };
        apply(&mut ann, &meta(), &edit).expect("ok");
        assert_eq!(
            plant(&ann, q)
                .polygon
                .as_ref()
                .and_then(|v| v.last().copied()),
            Some([0.0, 3.0])
        );
    }

    #[test]
    fn vertex_refusals() {
        let mut ann = frame();
        let p = add_point(&mut ann, 10.0, 10.0);
        let q = add_square(&mut ann, 0.0, 0.0, 6.0);
        let r = add_square(&mut ann, 50.0, 50.0, 6.0);
        let mv = |plant_id, index, x, y| Edit::MoveVertex {
            plant_id,
            index,
            to: Point::new(x, y),
        };
        assert_eq!(
            refused(&mut ann, mv(p, 0, 1.0, 1.0)),
            EditError::NotAPolygon(p)
        );
        assert!(matches!(
            refused(&mut ann, mv(q, 4, 1.0, 1.0)),
            EditError::NoSuchVertex {
                index: 4,
                count: 4,
                ..
            }
        ));
        // Vertex 2 pulled across the opposite edge makes the polygon cross itself.
        assert!(matches!(
            refused(&mut ann, mv(r, 2, 47.0, 53.0)),
            EditError::InvalidPolygon(PolygonError::SelfIntersecting { .. })
        ));
        assert!(matches!(
            refused(&mut ann, mv(q, 0, 3.0, 12.0)),
            EditError::InvalidPolygon(PolygonError::SelfIntersecting { .. })
        ));
        assert!(matches!(
            refused(&mut ann, mv(r, 1, 101.0, 50.0)),
            EditError::OutsideImage { .. }
        ));
        let insert = Edit::InsertVertex {
            plant_id: q,
            index: 5,
            at: Point::new(1.0, 1.0),
        };
        assert!(matches!(
            refused(&mut ann, insert),
            EditError::NoSuchVertex { .. }
        ));
        // A vertex inserted far outside the square makes edges cross.
        let insert = Edit::InsertVertex {
            plant_id: q,
            index: 1,
            at: Point::new(3.0, 20.0),
        };
        assert!(matches!(
            refused(&mut ann, insert),
            EditError::InvalidPolygon(_)
        ));
        let delete = Edit::DeleteVertex {
            plant_id: q,
            index: 0,
        };
        apply(&mut ann, &meta(), &delete).expect("a triangle remains");
        assert_eq!(
            refused(
                &mut ann,
                Edit::DeleteVertex {
                    plant_id: q,
                    index: 0
                }
            ),
            EditError::InvalidPolygon(PolygonError::TooFewVertices(2))
        );
        assert!(matches!(
            refused(
                &mut ann,
                Edit::DeleteVertex {
                    plant_id: q,
                    index: 3
                }
            ),
            EditError::NoSuchVertex { .. }
        ));
    }

    #[test]
    fn delete_plants() {
        let mut ann = frame();
        let a = add_point(&mut ann, 1.0, 1.0);
        let b = add_square(&mut ann, 10.0, 10.0, 5.0);
        let c = add_point(&mut ann, 3.0, 3.0);
        assert_eq!(
            refused(
                &mut ann,
                Edit::DeletePlants {
                    plant_ids: vec![a, 42]
                }
            ),
            EditError::UnknownPlant(42)
        );
        assert_eq!(
            refused(
                &mut ann,
                Edit::DeletePlants {
                    plant_ids: vec![a, a]
                }
            ),
            EditError::DuplicatePlant(a)
        );
        let none = Edit::DeletePlants { plant_ids: vec![] };
        assert!(!apply(&mut ann, &meta(), &none).expect("ok").changed);
        let edit = Edit::DeletePlants {
            plant_ids: vec![c, a],
        };
        assert!(apply(&mut ann, &meta(), &edit).expect("ok").changed);
        let ids: Vec<u64> = ann.plants.iter().map(|p| p.id).collect();
        assert_eq!(ids, vec![b]);
    }

    #[test]
    fn set_class() {
        let mut ann = frame();
        let a = add_point(&mut ann, 1.0, 1.0);
        let b = add_point(&mut ann, 2.0, 2.0);
        let q = add_square(&mut ann, 10.0, 10.0, 5.0);
        let edit = Edit::SetClass {
            plant_ids: vec![a, b],
            class: "dicot_weed".into(),
        };
        assert!(apply(&mut ann, &meta(), &edit).expect("ok").changed);
        assert_eq!(plant(&ann, a).class, "dicot_weed");
        assert_eq!(plant(&ann, b).class, "dicot_weed");
        assert!(!apply(&mut ann, &meta(), &edit).expect("ok").changed);
        assert!(matches!(
            refused(
                &mut ann,
                Edit::SetClass {
                    plant_ids: vec![a, q],
                    class: "sugar_beet".into()
                }
            ),
            EditError::WrongGeometry { .. }
        ));
        assert!(matches!(
            refused(
                &mut ann,
                Edit::SetClass {
                    plant_ids: vec![a],
                    class: "grass_weed".into()
                }
            ),
            EditError::WrongGeometry { .. }
        ));
        assert!(matches!(
            refused(
                &mut ann,
                Edit::SetClass {
                    plant_ids: vec![a],
                    class: "nope".into()
                }
            ),
            EditError::UnknownClass(_)
        ));
        assert!(matches!(
            refused(
                &mut ann,
                Edit::SetClass {
                    plant_ids: vec![7],
                    class: "dicot_weed".into()
                }
            ),
            EditError::UnknownPlant(7)
        ));
    }

    #[test]
    fn set_uncertain_and_note() {
        let mut ann = frame();
        let a = add_point(&mut ann, 1.0, 1.0);
        let b = add_point(&mut ann, 2.0, 2.0);
        let edit = Edit::SetUncertain {
            plant_ids: vec![b],
            uncertain: true,
        };
        assert!(apply(&mut ann, &meta(), &edit).expect("ok").changed);
        assert!(plant(&ann, b).uncertain && !plant(&ann, a).uncertain);
        assert!(!apply(&mut ann, &meta(), &edit).expect("ok").changed);
        assert_eq!(ann.certain_seps(), vec![Point::new(1.0, 1.0)]);
        assert!(matches!(
            refused(
                &mut ann,
                Edit::SetUncertain {
                    plant_ids: vec![b, 9],
                    uncertain: false
                }
            ),
            EditError::UnknownPlant(9)
        ));

        let note = |n: Option<&str>| Edit::SetNote {
            plant_id: a,
            note: n.map(str::to_owned),
        };
        assert!(
            apply(&mut ann, &meta(), &note(Some(" half hidden  ")))
                .expect("ok")
                .changed
        );
        assert_eq!(plant(&ann, a).note.as_deref(), Some("half hidden"));
        assert!(
            !apply(&mut ann, &meta(), &note(Some("half hidden")))
                .expect("ok")
                .changed
        );
        assert!(
            apply(&mut ann, &meta(), &note(Some("   ")))
                .expect("ok")
                .changed
        );
        assert_eq!(plant(&ann, a).note, None);
        assert!(!apply(&mut ann, &meta(), &note(None)).expect("ok").changed);
        assert_eq!(
            refused(
                &mut ann,
                Edit::SetNote {
                    plant_id: 5,
                    note: None
                }
            ),
            EditError::UnknownPlant(5)
        );
    }

    #[test]
    fn set_status_is_explicit() {
        let mut ann = frame();
        let edit = Edit::SetStatus(FrameStatus::Done);
        assert!(apply(&mut ann, &meta(), &edit).expect("ok").changed);
        assert_eq!(ann.status, FrameStatus::Done);
        assert!(!apply(&mut ann, &meta(), &edit).expect("ok").changed);
        let edit = Edit::SetStatus(FrameStatus::Unlabelled);
        apply(&mut ann, &meta(), &edit).expect("ok");
        assert_eq!(ann.status, FrameStatus::Unlabelled);
    }

    #[test]
    fn add_plants_renumbers_rederives_and_strips_the_marker() {
        let mut ann = frame();
        add_point(&mut ann, 1.0, 1.0);
        let mut point = Plant::point(7, "dicot_weed", Point::new(5.0, 6.0));
        point.uncertain = true;
        point
            .extra
            .insert(PROPOSAL_KEY.into(), serde_json::json!({}));
        point.extra.insert("kept".into(), serde_json::json!(3));
        let mut polygon = Plant::point(7, "grass_weed", Point::new(0.0, 0.0));
        polygon.polygon = Some(vec![[10.0, 10.0], [14.0, 10.0], [14.0, 14.0], [10.0, 14.0]]);
        let edit = Edit::AddPlants(vec![point, polygon]);
        let applied = apply(&mut ann, &meta(), &edit).expect("ok");
        assert_eq!(applied.new_plant_ids, vec![2, 3]);
        assert_eq!(applied.new_plant_id(), None);
        let p = plant(&ann, 2);
        assert!(p.uncertain && !is_proposal(p));
        let mut kept = Extra::new();
        kept.insert("kept".into(), serde_json::json!(3));
        assert_eq!(p.extra, kept);
        assert_eq!(plant(&ann, 3).sep, [12.0, 12.0]);
        let none = Edit::AddPlants(vec![]);
        assert!(!apply(&mut ann, &meta(), &none).expect("ok").changed);
    }

    #[test]
    fn add_plants_refuses_all_when_one_is_invalid() {
        let mut ann = frame();
        let good = Plant::point(1, "sugar_beet", Point::new(5.0, 6.0));
        let outside = Plant::point(2, "sugar_beet", Point::new(500.0, 6.0));
        let err = refused(&mut ann, Edit::AddPlants(vec![good.clone(), outside]));
        assert!(matches!(err, EditError::OutsideImage { .. }));
        let mut wrong = Plant::point(3, "grass_weed", Point::new(5.0, 6.0));
        wrong.polygon = None;
        assert!(matches!(
            refused(&mut ann, Edit::AddPlants(vec![good.clone(), wrong])),
            EditError::WrongGeometry { .. }
        ));
        let mut bad_polygon = Plant::point(4, "grass_weed", Point::new(5.0, 6.0));
        bad_polygon.polygon = Some(vec![[0.0, 0.0], [4.0, 4.0], [4.0, 0.0], [0.0, 4.0]]);
        assert!(matches!(
            refused(&mut ann, Edit::AddPlants(vec![good, bad_polygon])),
            EditError::InvalidPolygon(_)
        ));
    }

    #[test]
    fn messages_name_the_problem() {
        let err = EditError::OutsideImage {
            x: 120.04,
            y: 3.0,
            width: 100,
            height: 80,
        };
        assert_eq!(
            err.to_string(),
            "the position (120.0, 3.0) lies outside the 100×80 image"
        );
        let err = EditError::InvalidPolygon(PolygonError::TooFewVertices(2));
        assert!(
            err.to_string()
                .starts_with("invalid polygon: a polygon needs")
        );
    }
}
