//! The canvas: the frame in the chosen view, the overlays, the plants, the tool's input, zoom and
//! pan, and the message over it.

use egui::{Align2, Color32, FontId, Pos2, Rect, Sense, Shape, Stroke, Vec2};

use crate::geometry::Point;

use super::super::actions::Action;
use super::super::app::Workbench;
use super::super::theme;
use super::super::tools::{ToolEffect, ToolInput, ToolKind};
use super::super::view::{ViewMode, ndvi_color};
use super::colour_bar_legend;

/// The canvas: image, overlay, plants, the tool's input, zoom and pan.
pub(super) fn canvas_ui(app: &mut Workbench, ui: &mut egui::Ui) {
    let rect = ui.max_rect();
    let response = ui.allocate_rect(rect, Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    let Some(size) = app.current_annotation().map(|a| a.image) else {
        app.transform = None;
        let text = app.canvas_placeholder();
        painter.text(
            rect.center(),
            Align2::CENTER_CENTER,
            text,
            FontId::proportional(20.0),
            theme::INFO_TEXT,
        );
        return;
    };
    let ppp = ui.ctx().pixels_per_point();
    let transform = app.view.transform(rect, size.width, size.height);

    // A mouse wheel zooms about the cursor in fine steps, and so do Ctrl + wheel and a pinch; a
    // trackpad's two-finger scroll pans; the right or middle button, or Space + drag, pans too.
    let (wheel, zoom_delta, space) = ui.input(|i| {
        (
            wheel_input(&i.events),
            i.zoom_delta(),
            i.key_down(egui::Key::Space),
        )
    });
    if let Some(hover) = response.hover_pos() {
        let factor = WHEEL_ZOOM_PER_LINE.powf(wheel.lines) * zoom_delta;
        if (factor - 1.0).abs() > 1e-4 {
            app.view
                .zoom_about(factor, hover, &transform, (size.width, size.height), ppp);
        }
        if wheel.pan != Vec2::ZERO {
            app.view.pan_by(wheel.pan);
        }
    }
    let panning = response.dragged_by(egui::PointerButton::Middle)
        || response.dragged_by(egui::PointerButton::Secondary)
        || (space && response.dragged_by(egui::PointerButton::Primary));
    if panning {
        app.view.pan_by(response.drag_delta());
    }
    app.pan_grab = space;
    let transform = app.view.transform(rect, size.width, size.height);
    app.transform = Some(transform);

    // Image and overlay.
    let image_rect = transform.image_rect_in_ui(size.width, size.height);
    let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
    let key = app.current_key();
    match &app.texture {
        Some(t) if Some(&t.key) == key.as_ref() => {
            painter.image(t.handle.id(), image_rect, uv, Color32::WHITE);
        }
        _ => {
            painter.text(
                rect.center(),
                Align2::CENTER_CENTER,
                "Loading…",
                FontId::proportional(20.0),
                theme::INFO_TEXT,
            );
        }
    }
    if app.overlay.enabled
        && let Some(tex) = &app.overlay.texture
        && app.overlay.shown.as_ref().map(|s| &s.0) == key.as_ref()
    {
        let alpha = (app.overlay.opacity.clamp(0.0, 1.0) * 255.0) as u8;
        painter.image(tex.id(), image_rect, uv, Color32::from_white_alpha(alpha));
    }
    if !super::super::review::paint_review_map(app, &painter, &transform) {
        super::super::predict::paint_overlay(app, &painter, &transform);
    }
    if app.mode == ViewMode::Ndvi {
        ndvi_legend(&painter, rect);
    }

    // Tool input: every press and release of this UI frame is its own step, so that two clicks
    // that fall into one frame (a slow frame, a fast hand) are two edits.
    let hover = response.hover_pos();
    app.pointer_in_image = hover.map(|p| transform.image_from_ui(p));
    let (steps, down, keys) = ui.input(|i| {
        (
            pointer_steps(&i.events),
            i.pointer.primary_down(),
            ToolInput {
                enter: i.key_pressed(egui::Key::Enter),
                backspace: i.key_pressed(egui::Key::Backspace),
                escape: i.key_pressed(egui::Key::Escape),
                shift: i.modifiers.shift,
                ..ToolInput::default()
            },
        )
    });
    let typing = ui.ctx().egui_wants_keyboard_input();
    let canvas_layer = ui.layer_id();
    // On the canvas, not under a window or a popup over it (panels are no areas: `None`).
    let on_canvas = |pos: Pos2| {
        rect.contains(pos)
            && ui
                .ctx()
                .layer_id_at(pos)
                .is_none_or(|layer| layer == canvas_layer)
    };
    let pointer_on_canvas = hover.is_some() && response.contains_pointer();
    let pick_radius_px = transform.image_len(8.0);
    let base = ToolInput {
        pick_radius_px,
        enter: keys.enter && !typing,
        backspace: keys.backspace && !typing,
        escape: keys.escape && !typing,
        shift: keys.shift,
        ..ToolInput::default()
    };
    let mut inputs = Vec::new();
    if let Some(first) = steps.iter().find_map(|s| s.pressed) {
        // Down at the start of the frame when the frame's first button event is a release.
        let mut is_down = !first;
        for step in &steps {
            let pointer = Some(transform.image_from_ui(step.pos));
            match step.pressed {
                None if is_down => inputs.push(ToolInput {
                    pointer,
                    down: true,
                    ..ToolInput::default()
                }),
                None => {}
                Some(true) => {
                    is_down = true;
                    inputs.push(ToolInput {
                        pointer,
                        pressed: on_canvas(step.pos),
                        down: true,
                        shift: step.shift,
                        ..ToolInput::default()
                    });
                }
                Some(false) => {
                    is_down = false;
                    inputs.push(ToolInput {
                        pointer,
                        released: true,
                        shift: step.shift,
                        ..ToolInput::default()
                    });
                }
            }
        }
        // The keys of the frame go with its first step.
        if let Some(first) = inputs.first_mut() {
            first.pick_radius_px = pick_radius_px;
            first.enter = base.enter;
            first.backspace = base.backspace;
            first.escape = base.escape;
        }
        for input in &mut inputs {
            input.pick_radius_px = pick_radius_px;
        }
    } else {
        inputs.push(ToolInput {
            pointer: app.pointer_in_image,
            down,
            ..base
        });
    }
    // Nothing reaches the tools behind the modal help window.
    if !app.help_open
        && !panning
        && !space
        && (pointer_on_canvas || app.tools.is_dragging() || inputs.len() > 1)
    {
        let class = app
            .current_class()
            .map(|c| c.name.clone())
            .unwrap_or_default();
        // The tools see the edits of this frame's earlier steps (applied after the frame), so
        // a second click on a plant the first one placed grabs it instead of adding another.
        let mut ann = app.current_annotation().cloned();
        let meta = app.document().map(|d| d.dataset.meta.clone());
        for input in inputs {
            let proposal_hit = input.pressed
                && app.tool() == ToolKind::Select
                && proposal_at(app, input.pointer, input.pick_radius_px);
            if proposal_hit {
                continue;
            }
            let effects = app.tools.handle(&input, ann.as_ref(), &class);
            if let (Some(ann), Some(meta)) = (ann.as_mut(), meta.as_ref()) {
                for effect in &effects {
                    if let ToolEffect::Edit(edit) = effect {
                        let _ = crate::annotate::apply(ann, meta, edit);
                    }
                }
            }
            app.actions.extend(effects.into_iter().map(Action::Tool));
        }
    }

    paint_plants(app, &painter, &transform);
    super::super::maps::paint_highlight(app, &painter, &transform);
    if app.review_open() {
        super::super::review::paint_review(app, &painter, &transform);
    } else {
        super::super::predict::paint_seps(app, &painter, &transform);
    }
    paint_canvas_message(app, &painter, rect);
}

/// Zoom factor of one notch of a mouse wheel (finer than egui's scroll-to-zoom).
const WHEEL_ZOOM_PER_LINE: f32 = 1.12;

/// What the wheel did in one UI frame: notches of a mouse wheel (zoom), points scrolled on a
/// trackpad (pan). Ctrl + wheel is left to egui, which turns it into a zoom.
struct Wheel {
    lines: f32,
    pan: Vec2,
}

fn wheel_input(events: &[egui::Event]) -> Wheel {
    let mut wheel = Wheel {
        lines: 0.0,
        pan: Vec2::ZERO,
    };
    for event in events {
        let egui::Event::MouseWheel {
            unit,
            delta,
            modifiers,
            ..
        } = event
        else {
            continue;
        };
        if modifiers.command || modifiers.ctrl {
            continue;
        }
        match unit {
            egui::MouseWheelUnit::Point => wheel.pan += *delta,
            egui::MouseWheelUnit::Line => wheel.lines += delta.y,
            egui::MouseWheelUnit::Page => wheel.lines += delta.y * 10.0,
        }
    }
    wheel
}

/// One pointer event of a UI frame: a move (`pressed` is `None`) or a press or release of the
/// primary button.
struct PointerStep {
    pos: Pos2,
    pressed: Option<bool>,
    shift: bool,
}

/// The frame's pointer moves and primary-button events, in the order they came.
fn pointer_steps(events: &[egui::Event]) -> Vec<PointerStep> {
    events
        .iter()
        .filter_map(|event| match event {
            egui::Event::PointerMoved(pos) => Some(PointerStep {
                pos: *pos,
                pressed: None,
                shift: false,
            }),
            egui::Event::PointerButton {
                pos,
                button: egui::PointerButton::Primary,
                pressed,
                modifiers,
            } => Some(PointerStep {
                pos: *pos,
                pressed: Some(*pressed),
                shift: modifiers.shift,
            }),
            _ => None,
        })
        .collect()
}

/// With the select tool, a click on a proposal accepts it.
fn proposal_at(app: &mut Workbench, pointer: Option<Point>, radius: f64) -> bool {
    let (Some(p), Some(proposals)) = (pointer, &app.proposals) else {
        return false;
    };
    let hit = proposals
        .plants
        .iter()
        .position(|plant| plant.sep_point().distance(p) <= radius);
    if let Some(i) = hit {
        app.actions.push(Action::AcceptProposal(Some(i)));
        true
    } else {
        false
    }
}

/// Above this many plants on screen, each is drawn as a dot of its class colour in one mesh
/// instead of a marker with outline and halo: 170,000 markers tessellate into gigabytes of
/// vertices a frame, the dots into a few megabytes.
pub const DENSE_MARKERS: usize = 4000;

/// The plants whose SEP is on the canvas (or within 20 points of it).
fn plants_on_screen(
    plants: &[crate::dataset::Plant],
    t: &super::super::canvas::Transform,
) -> usize {
    let clip = t.canvas_in_ui.expand(20.0);
    plants
        .iter()
        .filter(|p| clip.contains(t.ui_from_image(p.sep_point())))
        .count()
}

/// The plants as dots, one quad each in a single mesh (the selection in its colour, uncertain
/// plants in theirs), and a line saying so at the bottom left of the canvas.
fn paint_dots(
    app: &Workbench,
    painter: &egui::Painter,
    t: &super::super::canvas::Transform,
    plants: &[crate::dataset::Plant],
    on_screen: usize,
    color_of: &dyn Fn(&str) -> Color32,
) {
    let clip = painter.clip_rect();
    let side = app.markers.radius_ui.clamp(1.5, 3.0);
    let mut mesh = egui::Mesh::default();
    for plant in plants {
        let sep = t.ui_from_image(plant.sep_point());
        if !clip.contains(sep) {
            continue;
        }
        let color = if app.selection().contains(&plant.id) {
            theme::SELECTION
        } else if plant.uncertain {
            theme::UNCERTAIN
        } else {
            color_of(&plant.class)
        };
        mesh.add_colored_rect(Rect::from_center_size(sep, Vec2::splat(side)), color);
    }
    painter.add(Shape::mesh(mesh));
    let text = format!(
        "{} on screen, drawn as dots: zoom in to below {} for markers",
        super::super::messages::count(on_screen, "plant", "plants"),
        super::super::messages::grouped(DENSE_MARKERS)
    );
    let at = clip.left_bottom() + Vec2::new(8.0, -8.0);
    let galley = painter.layout_no_wrap(text, FontId::proportional(13.0), Color32::WHITE);
    let back = Rect::from_min_size(at - Vec2::new(0.0, galley.size().y), galley.size()).expand(3.0);
    painter.rect_filled(back, 3.0, theme::CANVAS_NOTE_BACKGROUND);
    painter.galley(back.min + Vec2::splat(3.0), galley, Color32::WHITE);
}

fn paint_plants(app: &Workbench, painter: &egui::Painter, t: &super::super::canvas::Transform) {
    let Some(ann) = app.current_annotation() else {
        return;
    };
    let classes = app.classes();
    let color_of = |name: &str| {
        let i = classes.iter().position(|c| c.name == name).unwrap_or(0);
        theme::class_color_in(classes.get(i), i, app.markers.safe_palette)
    };
    let outline = Stroke::new(1.5, theme::MARKER_OUTLINE);
    let clip = painter.clip_rect().expand(20.0);
    let show_vertices = app.tool() == ToolKind::Polygon;
    let on_screen = plants_on_screen(&ann.plants, t);
    // Markers one by one, unless there are too many on screen: dots then.
    let markers: &[crate::dataset::Plant] = if on_screen > DENSE_MARKERS {
        paint_dots(app, painter, t, &ann.plants, on_screen, &color_of);
        &[]
    } else {
        &ann.plants
    };
    for plant in markers {
        let color = color_of(&plant.class);
        let selected = app.selection().contains(&plant.id);
        let sep = t.ui_from_image(plant.sep_point());
        if let Some(ring) = &plant.polygon {
            let pts: Vec<Pos2> = ring.iter().map(|&v| t.ui_from_image(v.into())).collect();
            let bounds = Rect::from_points(&pts);
            if !clip.intersects(bounds) {
                continue;
            }
            let stroke = Stroke::new(
                if selected { 2.5 } else { 1.5 },
                if selected { theme::SELECTION } else { color },
            );
            if plant.uncertain {
                let mut closed = pts.clone();
                closed.extend(pts.first());
                painter.extend(Shape::dashed_line(&closed, stroke, 6.0, 4.0));
            } else {
                painter.add(Shape::closed_line(pts.clone(), stroke));
            }
            // Vertex handles only where they do not crowd the outline (or on the selection).
            let roomy = bounds.width().max(bounds.height()) > 12.0 * pts.len() as f32;
            if (show_vertices && roomy) || selected {
                for p in &pts {
                    painter.rect_filled(Rect::from_center_size(*p, Vec2::splat(6.0)), 0.0, color);
                    painter.rect_stroke(
                        Rect::from_center_size(*p, Vec2::splat(6.0)),
                        0.0,
                        outline,
                        egui::StrokeKind::Outside,
                    );
                }
            }
        } else if !clip.contains(sep) {
            continue;
        }
        let radius = app.markers.radius_ui;
        // A light halo outside the dark outline: the marker reads on pale soil (NDVI), dark
        // soil (NIR) and leaves alike.
        painter.circle_stroke(sep, radius + 1.5, Stroke::new(1.5, theme::MARKER_HALO));
        if plant.uncertain {
            painter.circle_stroke(sep, radius + 2.0, Stroke::new(2.0, theme::UNCERTAIN));
            painter.circle_stroke(sep, radius + 3.5, Stroke::new(1.0, theme::MARKER_OUTLINE));
            painter.circle_stroke(sep, (radius - 1.0).max(1.0), Stroke::new(2.0, color));
            painter.text(
                sep + Vec2::new(radius + 3.0, -radius - 3.0),
                Align2::LEFT_BOTTOM,
                "?",
                FontId::proportional(14.0),
                theme::UNCERTAIN,
            );
        } else {
            painter.circle_filled(sep, radius, color);
            painter.circle_stroke(sep, radius, outline);
        }
        if plant.polygon.is_some() {
            // The SEP of a polygon: a cross, so it reads as derived.
            let d = Vec2::splat(4.0);
            painter.line_segment([sep - d, sep + d], Stroke::new(2.0, theme::MARKER_OUTLINE));
            painter.line_segment(
                [sep + Vec2::new(-4.0, 4.0), sep + Vec2::new(4.0, -4.0)],
                Stroke::new(2.0, theme::MARKER_OUTLINE),
            );
        }
        if selected {
            painter.circle_stroke(sep, radius + 4.0, Stroke::new(2.0, theme::SELECTION));
            painter.circle_stroke(sep, radius + 5.5, Stroke::new(1.0, theme::MARKER_OUTLINE));
        }
    }
    // Proposals: hollow, dashed, in their own colour.
    if let Some(proposals) = &app.proposals {
        let stroke = Stroke::new(2.0, theme::PROPOSAL);
        for plant in &proposals.plants {
            let sep = t.ui_from_image(plant.sep_point());
            painter.circle_stroke(sep, 7.0, stroke);
            painter.line_segment(
                [sep - Vec2::new(4.0, 0.0), sep + Vec2::new(4.0, 0.0)],
                stroke,
            );
            painter.line_segment(
                [sep - Vec2::new(0.0, 4.0), sep + Vec2::new(0.0, 4.0)],
                stroke,
            );
            if let Some(ring) = &plant.polygon {
                let mut pts: Vec<Pos2> = ring.iter().map(|&v| t.ui_from_image(v.into())).collect();
                pts.extend(pts.first().copied());
                painter.extend(Shape::dashed_line(&pts, stroke, 5.0, 4.0));
            }
        }
    }
    // The polygon being drawn, with its live centroid.
    if !app.tools.drawing.is_empty() {
        let mut pts: Vec<Pos2> = app
            .tools
            .drawing
            .iter()
            .map(|&p| t.ui_from_image(p))
            .collect();
        let pointer = app.pointer_in_image;
        if let Some(p) = pointer {
            pts.push(t.ui_from_image(p));
        }
        painter.add(Shape::line(pts.clone(), Stroke::new(2.0, theme::DRAWING)));
        for p in pts.iter().take(app.tools.drawing.len()) {
            painter.circle_filled(*p, 3.5, theme::DRAWING);
        }
        if let Some(c) = app.tools.drawing_centroid(pointer) {
            let c = t.ui_from_image(c);
            painter.circle_stroke(c, 5.0, Stroke::new(2.0, theme::DRAWING));
        }
    }
    if let Some((a, b)) = app.tools.selection_box(app.pointer_in_image) {
        let r = Rect::from_two_pos(t.ui_from_image(a), t.ui_from_image(b));
        painter.rect_stroke(
            r,
            0.0,
            Stroke::new(1.5, theme::BOX_SELECT),
            egui::StrokeKind::Middle,
        );
    }
}

fn paint_canvas_message(app: &Workbench, painter: &egui::Painter, rect: Rect) {
    let Some(message) = app.messages.canvas() else {
        return;
    };
    // Hints fade after a few seconds, refusals and errors a little later (or at the next edit).
    let shown_for = message.level.canvas_duration();
    painter
        .ctx()
        .request_repaint_after(shown_for.saturating_sub(message.at.elapsed()));
    let color = theme::level_color(message.level);
    let pos = rect.center_top() + Vec2::new(0.0, 16.0);
    let galley = painter.layout(
        message.text.clone(),
        FontId::proportional(16.0),
        color,
        rect.width() - 40.0,
    );
    let bg = Rect::from_center_size(
        pos + Vec2::new(0.0, galley.size().y / 2.0),
        galley.size() + Vec2::splat(12.0),
    );
    painter.rect_filled(bg, 4.0, theme::ERROR_BACKGROUND);
    painter.galley(bg.min + Vec2::splat(6.0), galley, color);
}

fn ndvi_legend(painter: &egui::Painter, rect: Rect) {
    colour_bar_legend(
        painter,
        rect,
        0.0,
        |t| ndvi_color(t * 2.0 - 1.0),
        &[(0.0, "-1"), (0.5, "0"), (1.0, "1")],
        "NDVI",
    );
}

impl Workbench {
    /// How many plants the canvas drew as dots in the last frame, where it did (more than
    /// [`DENSE_MARKERS`] on screen).
    pub fn plants_drawn_as_dots(&self) -> Option<usize> {
        let t = self.transform.as_ref()?;
        let n = plants_on_screen(&self.current_annotation()?.plants, t);
        (n > DENSE_MARKERS).then_some(n)
    }

    /// What the canvas says while it has no frame to show.
    pub fn canvas_placeholder(&self) -> &'static str {
        let frames = self.document().map(|d| d.dataset.frame_count());
        if self.is_opening() {
            "Opening…"
        } else {
            match frames {
                None => "No dataset open",
                Some(0) => {
                    "This dataset has no frames yet: add a sequence of its images (File › Add \
                     sequence…)"
                }
                Some(_) => "Loading the frame…",
            }
        }
    }
}
