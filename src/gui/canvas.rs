//! The canvas: where the frame is shown, zoomed (fit, 1:1, up to 32×, the wheel zooms about the
//! cursor) and panned, and the plants are painted over it. Spaces are named as in
//! `pos_in_image = image_from_ui(pos_in_ui)`: image pixels (DESIGN §2) and UI points.

use egui::{Pos2, Rect, Vec2};

use crate::geometry::Point;

/// Largest magnification: screen pixels per image pixel.
pub const MAX_ZOOM: f32 = 32.0;

/// Zoom and pan of the canvas. Kept across frames of the same size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CanvasView {
    /// UI points per image pixel.
    pub zoom: f32,
    /// The image point shown at the centre of the canvas.
    pub center_in_image: Pos2,
    /// Zoom to fit whenever the canvas or the image changes size.
    pub fit: bool,
    /// The image point the view was just sent to (an error, a landmark's SEP): floating windows
    /// move aside from it once it is on screen ([`super::floating`]).
    pub reveal: Option<Pos2>,
}

impl Default for CanvasView {
    fn default() -> Self {
        Self {
            zoom: 1.0,
            center_in_image: Pos2::ZERO,
            fit: true,
            reveal: None,
        }
    }
}

/// The mapping between image pixels and UI points for one frame of the UI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    pub canvas_in_ui: Rect,
    pub zoom: f32,
    pub center_in_image: Pos2,
}

impl Transform {
    pub fn ui_from_image(&self, pos_in_image: Point) -> Pos2 {
        let c = self.canvas_in_ui.center();
        Pos2::new(
            c.x + (pos_in_image.x as f32 - self.center_in_image.x) * self.zoom,
            c.y + (pos_in_image.y as f32 - self.center_in_image.y) * self.zoom,
        )
    }

    pub fn image_from_ui(&self, pos_in_ui: Pos2) -> Point {
        let c = self.canvas_in_ui.center();
        Point::new(
            f64::from(self.center_in_image.x + (pos_in_ui.x - c.x) / self.zoom),
            f64::from(self.center_in_image.y + (pos_in_ui.y - c.y) / self.zoom),
        )
    }

    /// The image rectangle `[0, w] × [0, h]` in UI points.
    pub fn image_rect_in_ui(&self, width: u32, height: u32) -> Rect {
        Rect::from_min_max(
            self.ui_from_image(Point::new(0.0, 0.0)),
            self.ui_from_image(Point::new(f64::from(width), f64::from(height))),
        )
    }

    /// A distance in UI points as image pixels.
    pub fn image_len(&self, len_in_ui: f32) -> f64 {
        f64::from(len_in_ui / self.zoom.max(1e-6))
    }
}

impl CanvasView {
    /// Centres `at` (an image point) at a zoom of at least `min_zoom`, and asks the floating
    /// windows to leave it clear.
    pub fn zoom_on(&mut self, at: Pos2, min_zoom: f32) {
        self.fit = false;
        self.zoom = self.zoom.max(min_zoom);
        self.center_in_image = at;
        self.reveal = Some(at);
    }

    /// The zoom at which the image fits the canvas.
    pub fn fit_zoom(canvas: Vec2, width: u32, height: u32) -> f32 {
        let (w, h) = (width.max(1) as f32, height.max(1) as f32);
        (canvas.x / w).min(canvas.y / h).max(1e-3)
    }

    /// The transform for this UI frame (fitting first when asked to).
    pub fn transform(&mut self, canvas_in_ui: Rect, width: u32, height: u32) -> Transform {
        if self.fit {
            self.zoom = Self::fit_zoom(canvas_in_ui.size(), width, height);
            self.center_in_image = Pos2::new(width as f32 / 2.0, height as f32 / 2.0);
        }
        Transform {
            canvas_in_ui,
            zoom: self.zoom,
            center_in_image: self.center_in_image,
        }
    }

    /// Zoom limits: from half the fit zoom (or less, for tiny canvases) to [`MAX_ZOOM`] screen
    /// pixels per image pixel.
    fn limits(canvas: Vec2, width: u32, height: u32, pixels_per_point: f32) -> (f32, f32) {
        let max = MAX_ZOOM / pixels_per_point.max(1e-3);
        let min = (Self::fit_zoom(canvas, width, height) * 0.5).min(max);
        (min, max)
    }

    /// Multiplies the zoom by `factor`, keeping the image point under `anchor_in_ui` in place.
    pub fn zoom_about(
        &mut self,
        factor: f32,
        anchor_in_ui: Pos2,
        transform: &Transform,
        image: (u32, u32),
        pixels_per_point: f32,
    ) {
        let (min, max) = Self::limits(
            transform.canvas_in_ui.size(),
            image.0,
            image.1,
            pixels_per_point,
        );
        let anchor = transform.image_from_ui(anchor_in_ui);
        let zoom = (transform.zoom * factor).clamp(min, max);
        let offset = anchor_in_ui - transform.canvas_in_ui.center();
        self.zoom = zoom;
        self.center_in_image = Pos2::new(
            anchor.x as f32 - offset.x / zoom,
            anchor.y as f32 - offset.y / zoom,
        );
        self.fit = false;
    }

    /// Moves the view so the image follows a drag of `delta_in_ui`.
    pub fn pan_by(&mut self, delta_in_ui: Vec2) {
        self.center_in_image -= delta_in_ui / self.zoom.max(1e-6);
        self.fit = false;
    }

    /// One image pixel per screen pixel, about the canvas centre.
    pub fn one_to_one(&mut self, pixels_per_point: f32) {
        self.zoom = 1.0 / pixels_per_point.max(1e-3);
        self.fit = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn canvas() -> Rect {
        Rect::from_min_size(Pos2::new(100.0, 50.0), Vec2::new(400.0, 300.0))
    }

    #[test]
    fn fit_centres_the_image_and_round_trips() {
        let mut view = CanvasView::default();
        let t = view.transform(canvas(), 800, 400);
        assert_eq!(t.zoom, 0.5);
        let r = t.image_rect_in_ui(800, 400);
        assert_eq!(r.center(), canvas().center());
        assert_eq!(r.width(), 400.0);
        let p = Point::new(123.25, 77.5);
        let back = t.image_from_ui(t.ui_from_image(p));
        assert!((back.x - p.x).abs() < 1e-3 && (back.y - p.y).abs() < 1e-3);
        // The top-left corner of the image is image (0, 0).
        let corner = t.image_from_ui(r.min);
        assert!(corner.x.abs() < 1e-4 && corner.y.abs() < 1e-4);
    }

    #[test]
    fn wheel_zoom_keeps_the_point_under_the_cursor() {
        let mut view = CanvasView::default();
        let t = view.transform(canvas(), 800, 400);
        let cursor = Pos2::new(180.0, 120.0);
        let under = t.image_from_ui(cursor);
        view.zoom_about(4.0, cursor, &t, (800, 400), 1.0);
        let t2 = view.transform(canvas(), 800, 400);
        assert_eq!(t2.zoom, 2.0);
        let still = t2.image_from_ui(cursor);
        assert!((still.x - under.x).abs() < 1e-3 && (still.y - under.y).abs() < 1e-3);
        // Clamped at 32 screen pixels per image pixel.
        view.zoom_about(1000.0, cursor, &t2, (800, 400), 2.0);
        assert_eq!(view.zoom, 16.0);
    }

    #[test]
    fn pan_moves_the_image_with_the_pointer() {
        let mut view = CanvasView::default();
        let t = view.transform(canvas(), 800, 400);
        let p = t.ui_from_image(Point::new(10.0, 10.0));
        view.pan_by(Vec2::new(30.0, -20.0));
        let t2 = view.transform(canvas(), 800, 400);
        let q = t2.ui_from_image(Point::new(10.0, 10.0));
        assert!((q - p - Vec2::new(30.0, -20.0)).length() < 1e-3);
    }
}
