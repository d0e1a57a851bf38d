//! Unit tests of `tools`.

use super::*;
use crate::annotate::apply;
use crate::dataset::{DatasetMeta, ImageSize};

fn frame() -> (FrameAnnotation, DatasetMeta) {
    (
        FrameAnnotation::new(ImageSize {
            width: 100,
            height: 80,
        }),
        DatasetMeta::new("t"),
    )
}

fn click(x: f64, y: f64) -> ToolInput {
    ToolInput {
        pointer: Some(Point::new(x, y)),
        pressed: true,
        down: true,
        pick_radius_px: 3.0,
        ..ToolInput::default()
    }
}

fn release(x: f64, y: f64) -> ToolInput {
    ToolInput {
        pointer: Some(Point::new(x, y)),
        released: true,
        pick_radius_px: 3.0,
        ..ToolInput::default()
    }
}

fn run(
    tools: &mut Tools,
    input: &ToolInput,
    ann: &mut FrameAnnotation,
    meta: &DatasetMeta,
    class: &str,
) -> Vec<ToolEffect> {
    let effects = tools.handle(input, Some(ann), class);
    for e in &effects {
        if let ToolEffect::Edit(edit) = e
            && let Ok(applied) = apply(ann, meta, edit)
            && let (Edit::AddPolygon { .. }, Some(id)) = (edit, applied.new_plant_id())
        {
            tools.polygon_accepted(id);
        }
    }
    effects
}

#[test]
fn point_tool_places_and_drags() {
    let (mut ann, meta) = frame();
    let mut tools = Tools::new();
    run(
        &mut tools,
        &click(10.0, 20.0),
        &mut ann,
        &meta,
        "sugar_beet",
    );
    run(
        &mut tools,
        &release(10.0, 20.0),
        &mut ann,
        &meta,
        "sugar_beet",
    );
    assert_eq!(ann.plants.len(), 1);
    assert_eq!(ann.plants[0].sep, [10.0, 20.0]);
    // Press 1 px away grabs it; dragging keeps the grab offset.
    let e = run(
        &mut tools,
        &click(11.0, 20.0),
        &mut ann,
        &meta,
        "sugar_beet",
    );
    assert!(e.contains(&ToolEffect::BeginInteraction));
    let mut drag = click(31.0, 40.0);
    drag.pressed = false;
    run(&mut tools, &drag, &mut ann, &meta, "sugar_beet");
    let e = run(
        &mut tools,
        &release(31.0, 40.0),
        &mut ann,
        &meta,
        "sugar_beet",
    );
    assert!(e.contains(&ToolEffect::EndInteraction));
    assert_eq!(ann.plants.len(), 1);
    assert_eq!(ann.plants[0].sep, [30.0, 40.0]);
    // Delete removes the selection.
    let del = ToolInput {
        delete: true,
        ..ToolInput::default()
    };
    run(&mut tools, &del, &mut ann, &meta, "sugar_beet");
    assert!(ann.plants.is_empty());
}

#[test]
fn polygon_closes_on_first_vertex_and_on_enter() {
    let (mut ann, meta) = frame();
    let mut tools = Tools::new();
    tools.set_kind(ToolKind::Polygon);
    for (x, y) in [(10.0, 10.0), (30.0, 10.0), (30.0, 30.0), (10.0, 30.0)] {
        run(&mut tools, &click(x, y), &mut ann, &meta, "grass_weed");
    }
    assert_eq!(tools.drawing_centroid(None), Some(Point::new(20.0, 20.0)));
    run(
        &mut tools,
        &click(11.0, 11.0),
        &mut ann,
        &meta,
        "grass_weed",
    );
    assert_eq!(ann.plants.len(), 1);
    assert_eq!(ann.plants[0].sep, [20.0, 20.0]);
    assert!(tools.drawing.is_empty());

    for (x, y) in [(50.0, 50.0), (60.0, 50.0), (60.0, 60.0)] {
        run(&mut tools, &click(x, y), &mut ann, &meta, "grass_weed");
    }
    let back = ToolInput {
        backspace: true,
        ..ToolInput::default()
    };
    run(&mut tools, &back, &mut ann, &meta, "grass_weed");
    assert_eq!(tools.drawing.len(), 2);
    run(
        &mut tools,
        &click(50.0, 60.0),
        &mut ann,
        &meta,
        "grass_weed",
    );
    let enter = ToolInput {
        enter: true,
        ..ToolInput::default()
    };
    run(&mut tools, &enter, &mut ann, &meta, "grass_weed");
    assert_eq!(ann.plants.len(), 2);
    let esc = ToolInput {
        escape: true,
        ..ToolInput::default()
    };
    run(&mut tools, &click(5.0, 70.0), &mut ann, &meta, "grass_weed");
    run(&mut tools, &esc, &mut ann, &meta, "grass_weed");
    assert!(tools.drawing.is_empty());
}

#[test]
fn invalid_polygon_is_refused_and_kept_for_fixing() {
    let (mut ann, meta) = frame();
    let mut tools = Tools::new();
    tools.set_kind(ToolKind::Polygon);
    // A bow tie: self-intersecting.
    for (x, y) in [(10.0, 10.0), (30.0, 30.0), (30.0, 10.0), (10.0, 30.0)] {
        run(&mut tools, &click(x, y), &mut ann, &meta, "grass_weed");
    }
    let enter = ToolInput {
        enter: true,
        ..ToolInput::default()
    };
    let effects = tools.handle(&enter, Some(&ann), "grass_weed");
    let Some(ToolEffect::Edit(edit)) = effects.first() else {
        panic!("no edit: {effects:?}");
    };
    assert!(apply(&mut ann, &meta, edit).is_err());
    assert_eq!(tools.drawing.len(), 4);
}

#[test]
fn polygon_vertices_drag_insert_and_delete() {
    let (mut ann, meta) = frame();
    let mut tools = Tools::new();
    tools.set_kind(ToolKind::Polygon);
    for (x, y) in [
        (10.0, 10.0),
        (30.0, 10.0),
        (30.0, 30.0),
        (10.0, 30.0),
        (10.0, 10.0),
    ] {
        run(&mut tools, &click(x, y), &mut ann, &meta, "grass_weed");
    }
    assert_eq!(ann.plants.len(), 1);
    // Drag vertex 2 (30, 30) to (40, 40).
    run(
        &mut tools,
        &click(30.0, 30.0),
        &mut ann,
        &meta,
        "grass_weed",
    );
    let mut drag = click(40.0, 40.0);
    drag.pressed = false;
    run(&mut tools, &drag, &mut ann, &meta, "grass_weed");
    run(
        &mut tools,
        &release(40.0, 40.0),
        &mut ann,
        &meta,
        "grass_weed",
    );
    assert_eq!(ann.plants[0].polygon.as_ref().unwrap()[2], [40.0, 40.0]);
    // Click on the edge (10,10)-(30,10) inserts vertex 1.
    run(
        &mut tools,
        &click(20.0, 10.5),
        &mut ann,
        &meta,
        "grass_weed",
    );
    run(
        &mut tools,
        &release(20.0, 10.5),
        &mut ann,
        &meta,
        "grass_weed",
    );
    let ring = ann.plants[0].polygon.clone().unwrap();
    assert_eq!(ring.len(), 5);
    assert_eq!(ring[1], [20.0, 10.5]);
    // Delete with the pointer on a vertex removes it.
    let del = ToolInput {
        pointer: Some(Point::new(20.0, 10.5)),
        delete: true,
        pick_radius_px: 3.0,
        ..ToolInput::default()
    };
    run(&mut tools, &del, &mut ann, &meta, "grass_weed");
    assert_eq!(ann.plants[0].polygon.as_ref().unwrap().len(), 4);
}

#[test]
fn select_tool_boxes_and_lock_stops_drags() {
    let (mut ann, meta) = frame();
    let mut tools = Tools::new();
    for (x, y) in [(10.0, 10.0), (20.0, 20.0), (70.0, 70.0)] {
        run(&mut tools, &click(x, y), &mut ann, &meta, "sugar_beet");
        run(&mut tools, &release(x, y), &mut ann, &meta, "sugar_beet");
    }
    tools.set_kind(ToolKind::Select);
    run(&mut tools, &click(5.0, 5.0), &mut ann, &meta, "sugar_beet");
    run(
        &mut tools,
        &release(25.0, 25.0),
        &mut ann,
        &meta,
        "sugar_beet",
    );
    assert_eq!(tools.selection.len(), 2);
    tools.drag_lock = true;
    run(
        &mut tools,
        &click(70.0, 70.0),
        &mut ann,
        &meta,
        "sugar_beet",
    );
    let mut drag = click(75.0, 75.0);
    drag.pressed = false;
    run(&mut tools, &drag, &mut ann, &meta, "sugar_beet");
    run(
        &mut tools,
        &release(75.0, 75.0),
        &mut ann,
        &meta,
        "sugar_beet",
    );
    assert_eq!(ann.plants[2].sep, [70.0, 70.0]);
    assert_eq!(tools.selection, BTreeSet::from([ann.plants[2].id]));
}
