//! Points and polygons in image space, and the polygon SEP (DESIGN §2, §4.1).
//!
//! Image space: x is the column, y the row, in pixels of the full-resolution image; the origin is
//! the top-left corner of the top-left pixel, so pixel (row i, col j) has its centre at
//! (j + 0.5, i + 0.5). Coordinates are f64 and never rounded.

use serde::{Deserialize, Serialize};

/// A point in image space, in pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
}

impl Point {
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }

    pub fn distance_squared(self, other: Point) -> f64 {
        let dx = self.x - other.x;
        let dy = self.y - other.y;
        dx * dx + dy * dy
    }

    pub fn distance(self, other: Point) -> f64 {
        self.distance_squared(other).sqrt()
    }

    /// The same point in an image downsampled by `factor` (DESIGN §2: p / k exactly).
    pub fn downsampled(self, factor: f64) -> Point {
        Point::new(self.x / factor, self.y / factor)
    }

    /// The same point in the full-resolution image, from an image downsampled by `factor`.
    pub fn upsampled(self, factor: f64) -> Point {
        Point::new(self.x * factor, self.y * factor)
    }
}

impl From<[f64; 2]> for Point {
    fn from([x, y]: [f64; 2]) -> Self {
        Point::new(x, y)
    }
}

impl From<Point> for [f64; 2] {
    fn from(p: Point) -> Self {
        [p.x, p.y]
    }
}

/// Smallest area (px²) of a valid emergence polygon (DESIGN §4.1).
pub const MIN_POLYGON_AREA_PX2: f64 = 0.5;

/// Why a polygon cannot be an emergence region.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PolygonError {
    #[error("a polygon needs at least 3 distinct vertices, this one has {0}")]
    TooFewVertices(usize),
    #[error("vertex {0} has a coordinate that is not a finite number")]
    NonFiniteVertex(usize),
    #[error("the polygon's area is {area:.3} px², at most {MIN_POLYGON_AREA_PX2} px² is too small")]
    TooSmall { area: f64 },
    #[error("the polygon intersects itself (edges {edge_a} and {edge_b} cross or overlap)")]
    SelfIntersecting { edge_a: usize, edge_b: usize },
}

/// A valid polygon's area and area centroid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolygonSep {
    pub centroid: Point,
    /// Unsigned area in px².
    pub area_px2: f64,
}

/// Signed shoelace area (positive for counter-clockwise in a y-up frame) and area centroid.
///
/// Computed relative to the first vertex so that frames with large coordinates keep precision.
/// Returns `None` for fewer than 3 vertices or a zero area.
pub fn signed_area_and_centroid(vertices: &[Point]) -> Option<(f64, Point)> {
    let origin = *vertices.first()?;
    if vertices.len() < 3 {
        return None;
    }
    let mut twice_area = 0.0;
    let mut cx = 0.0;
    let mut cy = 0.0;
    for (i, a) in vertices.iter().enumerate() {
        let b = vertices[(i + 1) % vertices.len()];
        let (ax, ay) = (a.x - origin.x, a.y - origin.y);
        let (bx, by) = (b.x - origin.x, b.y - origin.y);
        let cross = ax * by - bx * ay;
        twice_area += cross;
        cx += (ax + bx) * cross;
        cy += (ay + by) * cross;
    }
    if twice_area == 0.0 {
        return None;
    }
    let area = twice_area / 2.0;
    let centroid = Point::new(
        origin.x + cx / (3.0 * twice_area),
        origin.y + cy / (3.0 * twice_area),
    );
    Some((area, centroid))
}

/// Checks a polygon against DESIGN §4.1 and returns its SEP (area centroid) and area.
///
/// Consecutive repeated vertices (including last == first, a closed ring) are dropped first;
/// at least 3 distinct vertices must remain. A polygon whose edges cross, touch at a point other
/// than their shared vertex, or fold back onto each other is self-intersecting.
pub fn polygon_sep(vertices: &[Point]) -> Result<PolygonSep, PolygonError> {
    if let Some(i) = vertices.iter().position(|p| !p.is_finite()) {
        return Err(PolygonError::NonFiniteVertex(i));
    }
    let ring = normalized_ring(vertices);
    if ring.len() < 3 {
        return Err(PolygonError::TooFewVertices(ring.len()));
    }
    if let Some((edge_a, edge_b)) = first_self_intersection(&ring) {
        return Err(PolygonError::SelfIntersecting { edge_a, edge_b });
    }
    let Some((area, centroid)) = signed_area_and_centroid(&ring) else {
        return Err(PolygonError::TooSmall { area: 0.0 });
    };
    let area_px2 = area.abs();
    if area_px2 <= MIN_POLYGON_AREA_PX2 {
        return Err(PolygonError::TooSmall { area: area_px2 });
    }
    Ok(PolygonSep { centroid, area_px2 })
}

/// Convenience over `[x, y]` arrays, the form stored in annotation files.
pub fn polygon_sep_of(vertices: &[[f64; 2]]) -> Result<PolygonSep, PolygonError> {
    let points: Vec<Point> = vertices.iter().copied().map(Point::from).collect();
    polygon_sep(&points)
}

/// The ring as stored: consecutive repeated vertices and a closing vertex equal to the first
/// dropped, so that vertex indices are the ones the annotator sees.
pub fn normalized_ring(vertices: &[Point]) -> Vec<Point> {
    let mut ring: Vec<Point> = Vec::with_capacity(vertices.len());
    for &p in vertices {
        if ring.last() != Some(&p) {
            ring.push(p);
        }
    }
    while ring.len() > 1 && ring.first() == ring.last() {
        ring.pop();
    }
    ring
}

/// Orientation of the triangle (a, b, c): > 0 counter-clockwise, < 0 clockwise, 0 collinear.
fn orient(a: Point, b: Point, c: Point) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

/// Whether c, known to be collinear with segment a-b, lies within its bounding box.
fn on_segment(a: Point, b: Point, c: Point) -> bool {
    c.x >= a.x.min(b.x) && c.x <= a.x.max(b.x) && c.y >= a.y.min(b.y) && c.y <= a.y.max(b.y)
}

/// Whether closed segments p1-p2 and q1-q2 share any point.
fn segments_touch(p1: Point, p2: Point, q1: Point, q2: Point) -> bool {
    let d1 = orient(q1, q2, p1);
    let d2 = orient(q1, q2, p2);
    let d3 = orient(p1, p2, q1);
    let d4 = orient(p1, p2, q2);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_segment(q1, q2, p1))
        || (d2 == 0.0 && on_segment(q1, q2, p2))
        || (d3 == 0.0 && on_segment(p1, p2, q1))
        || (d4 == 0.0 && on_segment(p1, p2, q2))
}

/// The first pair of edges (by index; edge i runs from vertex i to i + 1) that intersect other
/// than at the vertex adjacent edges share. Brute force over all pairs: emergence polygons have
/// tens of vertices, and this runs when one is closed or loaded.
fn first_self_intersection(ring: &[Point]) -> Option<(usize, usize)> {
    let n = ring.len();
    let edge = |i: usize| (ring[i], ring[(i + 1) % n]);
    for i in 0..n {
        let (a1, a2) = edge(i);
        for j in (i + 1)..n {
            let (b1, b2) = edge(j);
            let adjacent_after = j == i + 1;
            let adjacent_before = i == 0 && j == n - 1;
            if adjacent_after || adjacent_before {
                // Adjacent edges share one vertex; they are invalid only when they fold back
                // onto each other (collinear and pointing back), or, for a triangle-free
                // degenerate case, when the far vertex lies on the other edge.
                let (shared, a_far, b_far) = if adjacent_after {
                    (a2, a1, b2)
                } else {
                    (a1, a2, b1)
                };
                if orient(shared, a_far, b_far) == 0.0 {
                    let dot = (a_far.x - shared.x) * (b_far.x - shared.x)
                        + (a_far.y - shared.y) * (b_far.y - shared.y);
                    if dot > 0.0 {
                        return Some((i, j));
                    }
                }
                continue;
            }
            if segments_touch(a1, a2, b1, b2) {
                return Some((i, j));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[[f64; 2]]) -> Vec<Point> {
        v.iter().copied().map(Point::from).collect()
    }

    #[test]
    fn square_centroid_and_area() {
        let sep = polygon_sep(&pts(&[[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]]));
        let sep = sep.expect("valid");
        assert_eq!(sep.centroid, Point::new(2.0, 1.0));
        assert_eq!(sep.area_px2, 8.0);
    }

    #[test]
    fn orientation_does_not_matter() {
        let ccw = pts(&[[0.0, 0.0], [6.0, 0.0], [0.0, 3.0]]);
        let mut cw = ccw.clone();
        cw.reverse();
        let a = polygon_sep(&ccw).expect("valid");
        let b = polygon_sep(&cw).expect("valid");
        assert!((a.centroid.x - b.centroid.x).abs() < 1e-12);
        assert!((a.centroid.y - b.centroid.y).abs() < 1e-12);
        assert_eq!(a.area_px2, b.area_px2);
    }

    #[test]
    fn closed_ring_is_accepted() {
        let sep = polygon_sep(&pts(&[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 0.0]]));
        assert!(sep.is_ok());
    }

    #[test]
    fn refusals() {
        assert_eq!(
            polygon_sep(&pts(&[[0.0, 0.0], [1.0, 1.0]])),
            Err(PolygonError::TooFewVertices(2))
        );
        assert!(matches!(
            polygon_sep(&pts(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])),
            Err(PolygonError::SelfIntersecting { .. } | PolygonError::TooSmall { .. })
        ));
        assert!(matches!(
            polygon_sep(&pts(&[[0.0, 0.0], [4.0, 4.0], [4.0, 0.0], [0.0, 4.0]])),
            Err(PolygonError::SelfIntersecting { .. })
        ));
        assert!(matches!(
            polygon_sep(&pts(&[[0.0, 0.0], [1.0, 0.0], [0.0, 0.9]])),
            Err(PolygonError::TooSmall { .. })
        ));
        assert_eq!(
            polygon_sep(&pts(&[[0.0, 0.0], [f64::NAN, 0.0], [0.0, 1.0]])),
            Err(PolygonError::NonFiniteVertex(1))
        );
        // A spike: an edge folds back over its neighbour.
        assert!(matches!(
            polygon_sep(&pts(&[
                [0.0, 0.0],
                [4.0, 0.0],
                [4.0, 4.0],
                [4.0, 2.0],
                [0.0, 4.0]
            ])),
            Err(PolygonError::SelfIntersecting { .. })
        ));
    }
}
