//! Floating windows (the error gallery, the map view) that step aside: when a click in one of
//! them sends the canvas to a point (an error, a landmark's SEP), the window moves off that point
//! once it is on screen, to the nearest side of it where the window fits, or, where it cannot
//! (a large window), the canvas pans the point into the part the window leaves free, so that
//! what the click opened is never hidden behind the window that opened it.

use egui::{Pos2, Rect, Vec2};

use super::actions::Action;
use super::app::Workbench;

/// Half the side of the square kept clear around the point, in UI points: a gallery crop's
/// context, or a landmark's SEP with its ring and name.
const KEEP_CLEAR: f32 = 90.0;
/// Space between the window and the square.
const GAP: f32 = 8.0;

/// Where `window` must go so that it leaves `keep` clear, staying inside `screen`: none when it
/// already does. The sides of `keep` are tried (left, right, above, below) and the one that needs
/// the shortest move wins; where none fits whole, the one that covers least of `keep`.
pub fn aside(window: Rect, keep: Rect, screen: Rect) -> Option<Pos2> {
    if !window.intersects(keep) {
        return None;
    }
    let size = window.size();
    let clamp = |p: Pos2| {
        let max = (screen.max - size).max(screen.min);
        p.clamp(screen.min, max)
    };
    let candidates = [
        Pos2::new(keep.left() - GAP - size.x, window.top()),
        Pos2::new(keep.right() + GAP, window.top()),
        Pos2::new(window.left(), keep.top() - GAP - size.y),
        Pos2::new(window.left(), keep.bottom() + GAP),
    ]
    .map(clamp);
    let covered = |p: Pos2| {
        let r = Rect::from_min_size(p, size).intersect(keep);
        if r.is_positive() { r.area() } else { 0.0 }
    };
    candidates.into_iter().min_by(|&a, &b| {
        let key = |p: Pos2| (covered(p), (p - window.min).length());
        let (ca, da) = key(a);
        let (cb, db) = key(b);
        ca.total_cmp(&cb).then(da.total_cmp(&db))
    })
}

/// The centre of the largest part of `canvas` that `window` leaves uncovered (the strips left,
/// right, above and below it), when that part can hold the square kept clear.
pub fn free_spot(canvas: Rect, window: Rect) -> Option<Pos2> {
    let strips = [
        Rect::from_min_max(
            canvas.min,
            Pos2::new(window.left().min(canvas.right()), canvas.bottom()),
        ),
        Rect::from_min_max(
            Pos2::new(window.right().max(canvas.left()), canvas.top()),
            canvas.max,
        ),
        Rect::from_min_max(
            canvas.min,
            Pos2::new(canvas.right(), window.top().min(canvas.bottom())),
        ),
        Rect::from_min_max(
            Pos2::new(canvas.left(), window.bottom().max(canvas.top())),
            canvas.max,
        ),
    ];
    strips
        .into_iter()
        .filter(|r| r.width() >= 2.0 * KEEP_CLEAR && r.height() >= 2.0 * KEEP_CLEAR)
        .max_by(|a, b| a.area().total_cmp(&b.area()))
        .map(|r| r.center())
}

impl Workbench {
    /// Keeps the point the view was just sent to clear of a floating window last drawn at
    /// `last`, once that point is on screen: the window's new position where it can move off the
    /// point; where it cannot (too large for the room beside the point), the canvas pans the
    /// point into the largest part the window leaves uncovered (an action pushed into `out`),
    /// and the window stays.
    pub(super) fn step_aside(
        &self,
        ctx: &egui::Context,
        last: Option<Rect>,
        out: &mut Vec<Action>,
    ) -> Option<Pos2> {
        let at = self.view.reveal?;
        let t = self.transform?;
        let window = last?;
        let centre = t.ui_from_image(crate::geometry::Point::new(
            f64::from(at.x),
            f64::from(at.y),
        ));
        let keep = Rect::from_center_size(centre, Vec2::splat(2.0 * KEEP_CLEAR));
        let moved = aside(window, keep, ctx.content_rect())?;
        if !Rect::from_min_size(moved, window.size()).intersects(keep) {
            return Some(moved);
        }
        match free_spot(t.canvas_in_ui, window) {
            Some(spot) => {
                out.push(Action::CenterView(
                    at - (spot - t.canvas_in_ui.center()) / t.zoom,
                ));
                None
            }
            None => Some(moved),
        }
    }

    /// Forgets the point to reveal once the windows have moved aside from it (after the frame
    /// that drew the canvas there).
    pub(super) fn revealed(&mut self) {
        if self.transform.is_some() {
            self.view.reveal = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x: f32, y: f32, w: f32, h: f32) -> Rect {
        Rect::from_min_size(Pos2::new(x, y), Vec2::new(w, h))
    }

    #[test]
    fn a_window_clear_of_the_point_stays() {
        let screen = rect(0.0, 0.0, 1280.0, 720.0);
        assert_eq!(
            aside(
                rect(0.0, 0.0, 300.0, 300.0),
                rect(600.0, 300.0, 180.0, 180.0),
                screen
            ),
            None
        );
    }

    #[test]
    fn a_window_over_the_point_moves_to_the_nearest_side_that_fits() {
        let screen = rect(0.0, 0.0, 1280.0, 720.0);
        let keep = rect(550.0, 270.0, 180.0, 180.0);
        // A window a little left of the point goes left of it.
        let p = aside(rect(300.0, 100.0, 400.0, 500.0), keep, screen).unwrap();
        assert_eq!(p, Pos2::new(550.0 - GAP - 400.0, 100.0));
        // One too wide for the left goes right, inside the screen.
        let p = aside(rect(500.0, 100.0, 520.0, 400.0), keep, screen).unwrap();
        assert_eq!(p, Pos2::new(730.0 + GAP, 100.0));
        assert!(!Rect::from_min_size(p, Vec2::new(520.0, 400.0)).intersects(keep));
    }

    #[test]
    fn a_window_wider_than_either_side_covers_the_least() {
        let screen = rect(0.0, 0.0, 1280.0, 720.0);
        let keep = rect(550.0, 270.0, 180.0, 180.0);
        let window = rect(100.0, 100.0, 700.0, 500.0);
        let p = aside(window, keep, screen).unwrap();
        let moved = Rect::from_min_size(p, window.size()).intersect(keep);
        assert!(moved.area() < window.intersect(keep).area());
        assert!(screen.contains_rect(Rect::from_min_size(p, window.size())));
    }

    #[test]
    fn the_free_spot_is_the_middle_of_the_largest_strip_beside_the_window() {
        let canvas = rect(230.0, 55.0, 1110.0, 1020.0);
        let window = rect(260.0, 90.0, 1000.0, 640.0);
        assert_eq!(free_spot(canvas, window), Some(Pos2::new(785.0, 902.5)));
        assert_eq!(free_spot(canvas, canvas.expand(10.0)), None);
    }
}
