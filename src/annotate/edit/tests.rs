//! Unit tests of `edit`.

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
