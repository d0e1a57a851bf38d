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

/// Whether edges `i < j` of `ring` (edge i runs from vertex i to i + 1) intersect other than at
/// the vertex adjacent edges share.
fn edges_conflict(ring: &[Point], i: usize, j: usize) -> bool {
    let n = ring.len();
    let at = |k: usize| ring.get(k % n).copied().unwrap_or_default();
    let (a1, a2) = (at(i), at(i + 1));
    let (b1, b2) = (at(j), at(j + 1));
    let adjacent_after = j == i + 1;
    let adjacent_before = i == 0 && j == n - 1;
    if adjacent_after || adjacent_before {
        // Adjacent edges share one vertex; they are invalid only when they fold back onto each
        // other (collinear and pointing back).
        let (shared, a_far, b_far) = if adjacent_after {
            (a2, a1, b2)
        } else {
            (a1, a2, b1)
        };
        if orient(shared, a_far, b_far) == 0.0 {
            let dot = (a_far.x - shared.x) * (b_far.x - shared.x)
                + (a_far.y - shared.y) * (b_far.y - shared.y);
            return dot > 0.0;
        }
        return false;
    }
    segments_touch(a1, a2, b1, b2)
}

/// The edges' bounding boxes in an R-tree, each with its edge index.
fn edge_tree(
    ring: &[Point],
) -> rstar::RTree<rstar::primitives::GeomWithData<rstar::primitives::Rectangle<[f64; 2]>, usize>> {
    use rstar::primitives::{GeomWithData, Rectangle};
    let n = ring.len();
    let boxes = (0..n)
        .map(|i| {
            let a = ring.get(i).copied().unwrap_or_default();
            let b = ring.get((i + 1) % n).copied().unwrap_or_default();
            GeomWithData::new(Rectangle::from_corners([a.x, a.y], [b.x, b.y]), i)
        })
        .collect();
    rstar::RTree::bulk_load(boxes)
}

/// The edges `j > i` whose bounding box meets edge i's, in increasing order.
fn candidates(
    tree: &rstar::RTree<
        rstar::primitives::GeomWithData<rstar::primitives::Rectangle<[f64; 2]>, usize>,
    >,
    ring: &[Point],
    i: usize,
) -> Vec<usize> {
    let n = ring.len();
    let a = ring.get(i).copied().unwrap_or_default();
    let b = ring.get((i + 1) % n).copied().unwrap_or_default();
    let envelope =
        rstar::AABB::from_corners([a.x.min(b.x), a.y.min(b.y)], [a.x.max(b.x), a.y.max(b.y)]);
    let mut js: Vec<usize> = tree
        .locate_in_envelope_intersecting(&envelope)
        .map(|e| e.data)
        .filter(|&j| j > i)
        .collect();
    js.sort_unstable();
    js
}

/// The first pair of edges (by index; edge i runs from vertex i to i + 1) that intersect other
/// than at the vertex adjacent edges share: the pair a test of every pair would find first.
///
/// Only edges whose bounding boxes meet are compared, found in an R-tree (`rstar`) built in
/// O(n log n): a hand-drawn outline of 10^5 vertices takes milliseconds, not the minutes of the
/// n² comparisons. (A polygon whose edges' boxes all overlap, such as a star of long spikes
/// through one point, still compares many pairs.)
fn first_self_intersection(ring: &[Point]) -> Option<(usize, usize)> {
    if ring.len() < 4 {
        return (0..ring.len())
            .flat_map(|i| ((i + 1)..ring.len()).map(move |j| (i, j)))
            .find(|&(i, j)| edges_conflict(ring, i, j));
    }
    let tree = edge_tree(ring);
    (0..ring.len()).find_map(|i| {
        candidates(&tree, ring, i)
            .into_iter()
            .find(|&j| edges_conflict(ring, i, j))
            .map(|j| (i, j))
    })
}

/// The simple loop of largest area that a self-intersecting outline encloses, for repairing
/// hand-drawn polygons: the outline is cut at each point where two of its edges cross, into
/// loops that each close at a crossing, and the largest valid loop is kept (a figure eight
/// gives its larger lobe; an outline whose end overshoots its start, the outline without the
/// overshoot). `None` when no loop is a valid polygon.
///
/// Written by hand: the geometry crates at hand validate polygons but do not split them.
pub fn largest_simple_loop(vertices: &[[f64; 2]]) -> Option<Vec<[f64; 2]>> {
    let points: Vec<Point> = vertices.iter().copied().map(Point::from).collect();
    if points.iter().any(|p| !p.is_finite()) {
        return None;
    }
    let ring = normalized_ring(&points);
    let n = ring.len();
    if n < 3 {
        return None;
    }
    let tree = edge_tree(&ring);
    // Crossing points, and for each edge the crossings on it with their parameter along it.
    let mut crossings: Vec<Point> = Vec::new();
    let mut on_edge: Vec<Vec<(f64, usize)>> = vec![Vec::new(); n];
    for i in 0..n {
        for j in candidates(&tree, &ring, i) {
            if j == i + 1 || (i == 0 && j == n - 1) {
                continue;
            }
            let at = |k: usize| ring.get(k % n).copied().unwrap_or_default();
            let (p, p2, q, q2) = (at(i), at(i + 1), at(j), at(j + 1));
            let (r, d) = (
                Point::new(p2.x - p.x, p2.y - p.y),
                Point::new(q2.x - q.x, q2.y - q.y),
            );
            let denom = r.x * d.y - r.y * d.x;
            if denom == 0.0 {
                continue;
            }
            let t = ((q.x - p.x) * d.y - (q.y - p.y) * d.x) / denom;
            let u = ((q.x - p.x) * r.y - (q.y - p.y) * r.x) / denom;
            if !(t > 0.0 && t < 1.0 && u > 0.0 && u < 1.0) {
                continue;
            }
            let k = crossings.len();
            crossings.push(Point::new(p.x + t * r.x, p.y + t * r.y));
            if let Some(list) = on_edge.get_mut(i) {
                list.push((t, k));
            }
            if let Some(list) = on_edge.get_mut(j) {
                list.push((u, k));
            }
        }
    }
    #[derive(Clone, Copy, PartialEq)]
    enum Node {
        Vertex(usize),
        Cross(usize),
    }
    let mut stack: Vec<Node> = Vec::new();
    let mut open: std::collections::HashMap<usize, usize> = std::collections::HashMap::new();
    let mut loops: Vec<Vec<Node>> = Vec::new();
    for (i, list) in on_edge.iter_mut().enumerate() {
        stack.push(Node::Vertex(i));
        list.sort_by(|a, b| a.0.total_cmp(&b.0));
        for &(_, k) in list.iter() {
            if let Some(&start) = open.get(&k) {
                let mut closed: Vec<Node> = stack.split_off(start + 1);
                for node in &closed {
                    if let Node::Cross(c) = node {
                        open.remove(c);
                    }
                }
                closed.insert(0, Node::Cross(k));
                loops.push(closed);
            } else {
                open.insert(k, stack.len());
                stack.push(Node::Cross(k));
            }
        }
    }
    loops.push(stack);
    let position = |node: &Node| match *node {
        Node::Vertex(i) => ring.get(i).copied(),
        Node::Cross(k) => crossings.get(k).copied(),
    };
    loops
        .iter()
        .filter_map(|nodes| {
            let loop_points: Vec<[f64; 2]> = nodes
                .iter()
                .filter_map(position)
                .map(|p| [p.x, p.y])
                .collect();
            let area = polygon_sep_of(&loop_points).ok()?.area_px2;
            Some((area, loop_points))
        })
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, points)| points)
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

    /// Every pair compared: the reference the R-tree search must agree with.
    fn naive_first_self_intersection(ring: &[Point]) -> Option<(usize, usize)> {
        let n = ring.len();
        (0..n)
            .flat_map(|i| ((i + 1)..n).map(move |j| (i, j)))
            .find(|&(i, j)| edges_conflict(ring, i, j))
    }

    proptest::proptest! {
        #[test]
        fn the_tree_finds_the_pair_every_pair_would(
            coords in proptest::collection::vec((0i32..12, 0i32..12), 3..14)
        ) {
            let ring = normalized_ring(
                &coords.iter().map(|&(x, y)| Point::new(f64::from(x), f64::from(y))).collect::<Vec<_>>(),
            );
            proptest::prop_assert_eq!(first_self_intersection(&ring), naive_first_self_intersection(&ring));
        }
    }

    #[test]
    fn a_long_outline_is_checked_quickly_enough_to_finish() {
        // 10^5 vertices on a circle: the brute force compares 5·10^9 pairs.
        let n = 100_000;
        let ring: Vec<Point> = (0..n)
            .map(|k| {
                let a = std::f64::consts::TAU * f64::from(k) / f64::from(n);
                Point::new(5000.0 + 4000.0 * a.cos(), 5000.0 + 4000.0 * a.sin())
            })
            .collect();
        assert!(polygon_sep(&ring).is_ok());
    }

    #[test]
    fn repair_keeps_the_larger_lobe_and_drops_an_overshoot() {
        // A figure eight: lobes of 4×4 and 2×2 crossing at (4, 2).
        let eight = [
            [0.0, 0.0],
            [4.0, 0.0],
            [6.0, 3.0],
            [6.0, 1.0],
            [4.0, 4.0],
            [0.0, 4.0],
        ];
        assert!(polygon_sep_of(&eight).is_err());
        let repaired = largest_simple_loop(&eight).expect("a loop");
        let sep = polygon_sep_of(&repaired).expect("valid");
        assert!(
            sep.area_px2 > 18.0 && sep.area_px2 < 19.0,
            "{}",
            sep.area_px2
        );
        // A square whose last edge overshoots the first vertex and crosses the first edge.
        let overshoot = [
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
            [1.0, -1.0],
        ];
        let repaired = largest_simple_loop(&overshoot).expect("a loop");
        let sep = polygon_sep_of(&repaired).expect("valid");
        assert!(sep.area_px2 > 90.0, "{}", sep.area_px2);
        // A valid polygon is its own largest loop.
        let square = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        assert_eq!(largest_simple_loop(&square).map(|r| r.len()), Some(4));
    }
}
