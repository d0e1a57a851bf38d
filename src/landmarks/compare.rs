//! Comparing two landmark maps: an optimal one-to-one matching within a radius (DESIGN §4.6).
//!
//! # Contract
//!
//! Map A is the reference (the earlier run, or the true plants), map B the one scored. Only
//! landmarks not marked uncertain take part. A landmark of A and one of B may be matched when
//! they lie at most `match_radius_m` apart (borders included). Among all one-to-one matchings
//! the one chosen has the most pairs and, among those, the least sum of distances (in whole
//! micrometres): an optimal assignment, solved with the Kuhn–Munkres algorithm on each
//! connected component of the graph of possible pairs (an R-tree finds the pairs), so its cost
//! follows the components' sizes, not the maps'.
//!
//! A landmark left unmatched is an *outlier* of its map, unless it lies within the radius of an
//! uncertain landmark of the other map: then it is *ignored*, neither matched nor an outlier
//! (as the evaluation treats detections near uncertain annotations).
//!
//! recall = matches / (matches + outliers of A), precision = matches / (matches + outliers of B);
//! the error of a match is B − A. Every ratio and statistic of an empty set is 0.

use pathfinding::kuhn_munkres::kuhn_munkres;
use pathfinding::matrix::Matrix;
use rstar::RTree;
use rstar::primitives::GeomWithData;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::map::Landmark;

/// One matched pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Match {
    pub a_id: u64,
    pub b_id: u64,
    pub a_m: [f64; 2],
    pub b_m: [f64; 2],
    /// B − A, millimetres.
    pub dx_mm: f64,
    pub dy_mm: f64,
    pub distance_mm: f64,
    /// Its weight in the weighted errors: 1 / (1/n_A + 1/n_B), n a landmark's observations
    /// (the inverse variance of the difference of two means of n equally good SEPs); a landmark
    /// without observations (a CSV map's, e.g. the true plants) counts as exact; 1 where both
    /// are.
    #[serde(default = "one")]
    pub weight: f64,
}

fn one() -> f64 {
    1.0
}

/// The weight of matching `a` and `b` (see [`Match::weight`]).
pub fn match_weight(a: &Landmark, b: &Landmark) -> f64 {
    let v = |l: &Landmark| {
        if l.observations == 0 {
            0.0
        } else {
            1.0 / l.observations as f64
        }
    };
    let total = v(a) + v(b);
    if total > 0.0 { 1.0 / total } else { 1.0 }
}

/// A landmark that is not in a match.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Unmatched {
    pub id: u64,
    pub at_m: [f64; 2],
}

/// Mean and standard deviation (n − 1 in the denominator; 0 below two values).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MeanStd {
    pub mean: f64,
    pub std: f64,
}

impl MeanStd {
    /// The weighted mean and the standard deviation with reliability weights
    /// (√(Σw(x − μ)² / (Σw − Σw² / Σw)); 0 below two values or without weight).
    pub fn weighted(values: &[f64], weights: &[f64]) -> Self {
        let sum: f64 = weights.iter().sum();
        if values.is_empty() || sum <= 0.0 {
            return Self::default();
        }
        let mean = values.iter().zip(weights).map(|(v, w)| v * w).sum::<f64>() / sum;
        let squares: f64 = weights.iter().map(|w| w * w).sum();
        let denominator = sum - squares / sum;
        let std = if values.len() < 2 || denominator <= 0.0 {
            0.0
        } else {
            let ss: f64 = values
                .iter()
                .zip(weights)
                .map(|(v, w)| w * (v - mean).powi(2))
                .sum();
            (ss / denominator).sqrt()
        };
        Self { mean, std }
    }

    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = if values.len() < 2 {
            0.0
        } else {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        };
        Self { mean, std }
    }
}

/// The errors of the matches, millimetres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ErrorStats {
    pub x_mm: MeanStd,
    pub y_mm: MeanStd,
    /// The Euclidean distance.
    pub distance_mm: MeanStd,
    pub median_mm: f64,
    pub p95_mm: f64,
}

/// The errors of the matches weighted by [`Match::weight`], millimetres: landmarks placed from
/// more SEPs count more.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct WeightedErrors {
    pub x_mm: MeanStd,
    pub y_mm: MeanStd,
    pub distance_mm: MeanStd,
}

/// The counts of one map.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct SideCounts {
    pub landmarks: usize,
    pub uncertain: usize,
    pub matched: usize,
    pub outliers: usize,
    pub ignored: usize,
}

/// Everything [`compare_maps`] finds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    pub match_radius_m: f64,
    pub a: SideCounts,
    pub b: SideCounts,
    pub precision: f64,
    pub recall: f64,
    pub errors: ErrorStats,
    pub weighted_errors: WeightedErrors,
    /// Sorted by A's id.
    pub matches: Vec<Match>,
    pub outliers_a: Vec<Unmatched>,
    pub outliers_b: Vec<Unmatched>,
    pub ignored_a: Vec<Unmatched>,
    pub ignored_b: Vec<Unmatched>,
}

impl Comparison {
    /// The match distances, ascending, with the fraction of matches at or below each: the
    /// cumulative distribution (the paper's Fig. 8).
    pub fn cdf(&self) -> Vec<(f64, f64)> {
        let mut d: Vec<f64> = self.matches.iter().map(|m| m.distance_mm).collect();
        d.sort_by(f64::total_cmp);
        let n = d.len() as f64;
        d.iter()
            .enumerate()
            .map(|(k, &v)| (v, (k + 1) as f64 / n))
            .collect()
    }
}

fn ratio(num: usize, den: usize) -> f64 {
    if den == 0 {
        0.0
    } else {
        num as f64 / den as f64
    }
}

/// The value at fraction `q` of sorted `values` (nearest rank), 0 for none.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted.get(rank - 1).copied().unwrap_or(0.0)
}

/// An R-tree of landmark positions, each with its index in `landmarks` (non-finite ones left
/// out).
pub(crate) type Tree = RTree<GeomWithData<[f64; 2], usize>>;

pub(crate) fn tree_of<'a>(landmarks: impl IntoIterator<Item = &'a Landmark>) -> Tree {
    RTree::bulk_load(
        landmarks
            .into_iter()
            .enumerate()
            .filter(|(_, l)| l.x_m.is_finite() && l.y_m.is_finite())
            .map(|(i, l)| GeomWithData::new([l.x_m, l.y_m], i))
            .collect(),
    )
}

fn distance_m(a: &Landmark, b: &Landmark) -> f64 {
    (b.x_m - a.x_m).hypot(b.y_m - a.y_m)
}

/// Matches `a` against `b` (see the module's contract).
pub fn compare_maps(a: &[Landmark], b: &[Landmark], match_radius_m: f64) -> Comparison {
    fn certain(m: &[Landmark]) -> Vec<&Landmark> {
        let mut v: Vec<&Landmark> = m.iter().filter(|l| !l.uncertain).collect();
        v.sort_by_key(|l| l.id);
        v
    }
    fn uncertain(m: &[Landmark]) -> Vec<&Landmark> {
        m.iter().filter(|l| l.uncertain).collect()
    }
    let (ca, cb) = (certain(a), certain(b));
    let r2 = match_radius_m * match_radius_m;
    // Positions in compact arrays: the passes below read them in scattered order.
    let at =
        |side: &[&Landmark]| -> Vec<[f64; 2]> { side.iter().map(|l| [l.x_m, l.y_m]).collect() };
    let (pa, pb) = (at(&ca), at(&cb));
    let edges = pairs_within(&pa, &pb, match_radius_m);

    // Components of the graph of candidate pairs (union–find over a ∪ b), each solved alone.
    let n_a = ca.len();
    let mut parent: Vec<usize> = (0..n_a + cb.len()).collect();
    fn find(parent: &mut [usize], mut i: usize) -> usize {
        while let Some(&p) = parent.get(i) {
            if p == i {
                break;
            }
            let g = parent.get(p).copied().unwrap_or(p);
            if let Some(s) = parent.get_mut(i) {
                *s = g;
            }
            i = g;
        }
        i
    }
    for &(i, j, _) in &edges {
        let (ri, rj) = (find(&mut parent, i), find(&mut parent, n_a + j));
        if ri != rj
            && let Some(p) = parent.get_mut(ri.max(rj))
        {
            *p = ri.min(rj);
        }
    }
    // The edges grouped by component (a counting sort on the root, stable, so each component's
    // edges stay sorted by (i, j)).
    let roots: Vec<usize> = edges.iter().map(|e| find(&mut parent, e.0)).collect();
    let mut start = vec![0usize; parent.len() + 1];
    for &root in &roots {
        if let Some(c) = start.get_mut(root + 1) {
            *c += 1;
        }
    }
    for k in 1..start.len() {
        start[k] += start[k - 1];
    }
    let mut next = start.clone();
    let mut grouped = vec![(0usize, 0usize, 0.0f64); edges.len()];
    for (&root, &edge) in roots.iter().zip(&edges) {
        if let Some(slot) = next.get_mut(root)
            && let Some(g) = grouped.get_mut(*slot)
        {
            *g = edge;
            *slot += 1;
        }
    }
    let mut pairs: Vec<(usize, usize, f64)> = Vec::with_capacity(n_a.min(cb.len()));
    for w in start.windows(2) {
        if let [from, to] = *w
            && let Some(component) = grouped.get(from..to)
            && !component.is_empty()
        {
            pairs.extend(assign(component, match_radius_m));
        }
    }
    // In A's order, which is A's id order.
    pairs.sort_unstable_by_key(|p| p.0);

    let mut matched_a = vec![false; ca.len()];
    let mut matched_b = vec![false; cb.len()];
    let mut matches = Vec::with_capacity(pairs.len());
    for (i, j, _) in pairs {
        let (Some(la), Some(lb), Some(a_m), Some(b_m)) =
            (ca.get(i), cb.get(j), pa.get(i), pb.get(j))
        else {
            continue;
        };
        if let Some(m) = matched_a.get_mut(i) {
            *m = true;
        }
        if let Some(m) = matched_b.get_mut(j) {
            *m = true;
        }
        let dx_mm = (b_m[0] - a_m[0]) * 1e3;
        let dy_mm = (b_m[1] - a_m[1]) * 1e3;
        matches.push(Match {
            a_id: la.id,
            b_id: lb.id,
            a_m: *a_m,
            b_m: *b_m,
            dx_mm,
            dy_mm,
            distance_mm: dx_mm.hypot(dy_mm),
            weight: match_weight(la, lb),
        });
    }

    // Unmatched: ignored near an uncertain landmark of the other map, else outliers.
    let split = |side: &[&Landmark], matched: &[bool], other_uncertain: &[&Landmark]| {
        let tree = tree_of(other_uncertain.iter().copied());
        let mut outliers = Vec::new();
        let mut ignored = Vec::new();
        for (l, &m) in side.iter().zip(matched) {
            if m {
                continue;
            }
            let entry = Unmatched {
                id: l.id,
                at_m: [l.x_m, l.y_m],
            };
            let near_uncertain = l.x_m.is_finite()
                && l.y_m.is_finite()
                && tree
                    .locate_within_distance([l.x_m, l.y_m], r2)
                    .next()
                    .is_some();
            if near_uncertain {
                ignored.push(entry);
            } else {
                outliers.push(entry);
            }
        }
        (outliers, ignored)
    };
    let (ua, ub) = (uncertain(a), uncertain(b));
    let (outliers_a, ignored_a) = split(&ca, &matched_a, &ub);
    let (outliers_b, ignored_b) = split(&cb, &matched_b, &ua);

    let dx: Vec<f64> = matches.iter().map(|m| m.dx_mm).collect();
    let dy: Vec<f64> = matches.iter().map(|m| m.dy_mm).collect();
    let mut d: Vec<f64> = matches.iter().map(|m| m.distance_mm).collect();
    d.sort_by(f64::total_cmp);
    let errors = ErrorStats {
        x_mm: MeanStd::of(&dx),
        y_mm: MeanStd::of(&dy),
        distance_mm: MeanStd::of(&d),
        median_mm: quantile(&d, 0.5),
        p95_mm: quantile(&d, 0.95),
    };
    let w: Vec<f64> = matches.iter().map(|m| m.weight).collect();
    let distances: Vec<f64> = matches.iter().map(|m| m.distance_mm).collect();
    let weighted_errors = WeightedErrors {
        x_mm: MeanStd::weighted(&dx, &w),
        y_mm: MeanStd::weighted(&dy, &w),
        distance_mm: MeanStd::weighted(&distances, &w),
    };
    let n = matches.len();
    Comparison {
        match_radius_m,
        a: SideCounts {
            landmarks: a.len(),
            uncertain: ua.len(),
            matched: n,
            outliers: outliers_a.len(),
            ignored: ignored_a.len(),
        },
        b: SideCounts {
            landmarks: b.len(),
            uncertain: ub.len(),
            matched: n,
            outliers: outliers_b.len(),
            ignored: ignored_b.len(),
        },
        recall: ratio(n, n + outliers_a.len()),
        precision: ratio(n, n + outliers_b.len()),
        errors,
        weighted_errors,
        matches,
        outliers_a,
        outliers_b,
        ignored_a,
        ignored_b,
    }
}

/// Every pair (i, j) of a point of `a` and one of `b` at most `radius_m` apart (borders
/// included), with its distance, sorted by (i, j). Non-finite points take no part.
///
/// Written here rather than with an R-tree: a grid of cells a hair wider than the radius, its
/// points sorted by cell once, finds each point's candidates in the 3 × 3 cells around it by
/// binary search (one range per row of cells). Bulk-loading two R-trees and joining them took
/// 40 % of the comparison of two 20,000-landmark maps (bench `landmarks`); sorting the cells costs
/// a fraction of that.
fn pairs_within(a: &[[f64; 2]], b: &[[f64; 2]], radius_m: f64) -> Vec<(usize, usize, f64)> {
    // Wider than r by a millionth, so that rounding never puts two points within r more than one
    // cell apart; at least a nanometre, so that a zero radius still divides. Float-to-integer
    // casts saturate: points beyond ±9.2e18 cells share the edge cells, which costs time, not
    // correctness, since every candidate's distance is checked.
    let cell = (radius_m.max(0.0) * (1.0 + 1e-6)).max(1e-9);
    let key = |p: &[f64; 2]| ((p[1] / cell).floor() as i64, (p[0] / cell).floor() as i64);
    let r2 = radius_m * radius_m;
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    let mut cells_b: Vec<((i64, i64), usize)> = b
        .iter()
        .enumerate()
        .filter(|(_, p)| finite(p))
        .map(|(j, p)| (key(p), j))
        .collect();
    cells_b.sort_unstable();
    let mut edges = Vec::new();
    let mut near: Vec<(usize, f64)> = Vec::new();
    for (i, p) in a.iter().enumerate() {
        if !finite(p) {
            continue;
        }
        let (cy, cx) = key(p);
        near.clear();
        for row in [cy.saturating_sub(1), cy, cy.saturating_add(1)] {
            let (lo, hi) = ((row, cx.saturating_sub(1)), (row, cx.saturating_add(1)));
            let from = cells_b.partition_point(|&(k, _)| k < lo);
            let to = cells_b.partition_point(|&(k, _)| k <= hi);
            for &(_, j) in cells_b.get(from..to).unwrap_or_default() {
                let Some(q) = b.get(j) else { continue };
                let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
                if dx * dx + dy * dy <= r2 {
                    near.push((j, dx.hypot(dy)));
                }
            }
        }
        near.sort_unstable_by_key(|&(j, _)| j);
        near.dedup_by_key(|&mut (j, _)| j);
        edges.extend(near.iter().map(|&(j, d)| (i, j, d)));
    }
    edges
}

/// The optimal pairs of one component of candidate pairs (sorted by `(i, j)`): most pairs, then
/// least total distance (whole micrometres).
fn assign(edges: &[(usize, usize, f64)], radius_m: f64) -> Vec<(usize, usize, f64)> {
    if let [single] = edges {
        return vec![*single];
    }
    let mut rows: Vec<usize> = edges.iter().map(|e| e.0).collect();
    let mut cols: Vec<usize> = edges.iter().map(|e| e.1).collect();
    rows.sort_unstable();
    rows.dedup();
    cols.sort_unstable();
    cols.dedup();
    let transpose = rows.len() > cols.len();
    let (rs, cs) = if transpose {
        (&cols, &rows)
    } else {
        (&rows, &cols)
    };
    // A pair weighs BIG − d: BIG exceeds the sum of any matching's distances, so a matching
    // with one more pair always weighs more; missing pairs weigh 0 and are dropped after.
    let radius_um = (radius_m * 1e6).ceil().max(1.0) as i64;
    let big = (radius_um + 1) * (rs.len() as i64 + 1);
    let mut weights = Matrix::new(rs.len(), cs.len(), 0i64);
    for &(i, j, d) in edges {
        let (r, c) = if transpose { (j, i) } else { (i, j) };
        let (Ok(r), Ok(c)) = (rs.binary_search(&r), cs.binary_search(&c)) else {
            continue;
        };
        let d_um = (d * 1e6).round() as i64;
        if let Some(w) = weights.get_mut((r, c)) {
            *w = big - d_um.clamp(0, radius_um);
        }
    }
    let (_, assignment) = kuhn_munkres(&weights);
    let mut out = Vec::new();
    for (r, &c) in assignment.iter().enumerate() {
        if weights.get((r, c)).is_none_or(|&w| w <= 0) {
            continue;
        }
        let (Some(&ri), Some(&ci)) = (rs.get(r), cs.get(c)) else {
            continue;
        };
        let (i, j) = if transpose { (ci, ri) } else { (ri, ci) };
        if let Ok(k) = edges.binary_search_by_key(&(i, j), |e| (e.0, e.1))
            && let Some(e) = edges.get(k)
        {
            out.push(*e);
        }
    }
    out
}

/// The reference: every pair checked, then every matching of the (small) inputs enumerated for
/// the most pairs and the least total distance. For tests; exponential.
pub fn best_matching_naive(a: &[Landmark], b: &[Landmark], radius_m: f64) -> (usize, i64) {
    fn go(
        i: usize,
        a: &[&Landmark],
        b: &[&Landmark],
        used: &mut Vec<bool>,
        r: f64,
    ) -> (usize, i64) {
        let Some(la) = a.get(i) else { return (0, 0) };
        let mut best = go(i + 1, a, b, used, r);
        for (j, lb) in b.iter().enumerate() {
            let d = distance_m(la, lb);
            if used.get(j) == Some(&false) && d <= r {
                if let Some(u) = used.get_mut(j) {
                    *u = true;
                }
                let (n, cost) = go(i + 1, a, b, used, r);
                if let Some(u) = used.get_mut(j) {
                    *u = false;
                }
                let cand = (n + 1, cost + (d * 1e6).round() as i64);
                if cand.0 > best.0 || (cand.0 == best.0 && cand.1 < best.1) {
                    best = cand;
                }
            }
        }
        best
    }
    let ca: Vec<&Landmark> = a.iter().filter(|l| !l.uncertain).collect();
    let cb: Vec<&Landmark> = b.iter().filter(|l| !l.uncertain).collect();
    go(0, &ca, &cb, &mut vec![false; cb.len()], radius_m)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    pub(crate) fn lm(id: u64, x_mm: f64, y_mm: f64) -> Landmark {
        Landmark {
            id,
            x_m: x_mm * 1e-3,
            y_m: y_mm * 1e-3,
            class: None,
            uncertain: false,
            frames_seen: 1,
            frames_visible: 1,
            mean_score: None,
            observations: 0,
            spread_mm: None,
            covariance_m2: None,
            sources: Vec::new(),
        }
    }

    #[test]
    fn weighted_errors_count_landmarks_of_more_observations_more() {
        let seen = |mut l: Landmark, n| {
            l.observations = n;
            l
        };
        // Two matches: 2 mm off between landmarks of 4 SEPs each (weight 2), 8 mm off between
        // landmarks of one SEP each (weight 0.5).
        let a = [seen(lm(1, 0.0, 0.0), 4), seen(lm(2, 500.0, 0.0), 1)];
        let b = [seen(lm(1, 2.0, 0.0), 4), seen(lm(2, 508.0, 0.0), 1)];
        let c = compare_maps(&a, &b, 0.07);
        let w: Vec<f64> = c.matches.iter().map(|m| m.weight).collect();
        assert_eq!(w, [2.0, 0.5]);
        assert!((c.errors.distance_mm.mean - 5.0).abs() < 1e-9);
        // (2 · 2 + 0.5 · 8) / 2.5 = 3.2
        assert!((c.weighted_errors.distance_mm.mean - 3.2).abs() < 1e-9);
        assert!((c.weighted_errors.x_mm.mean - 3.2).abs() < 1e-9);
        // Reliability weights: Σw(x − μ)² = 2 · 1.44 + 0.5 · 23.04 = 14.4 over 2.5 − 4.25 / 2.5.
        let std = (14.4f64 / (2.5 - 4.25 / 2.5)).sqrt();
        assert!((c.weighted_errors.x_mm.std - std).abs() < 1e-9);
        // A map without observations (true plants from a CSV) counts as exact.
        let truth = [lm(1, 0.0, 0.0)];
        assert_eq!(compare_maps(&truth, &b[..1], 0.07).matches[0].weight, 4.0);
        assert_eq!(compare_maps(&truth, &truth, 0.07).matches[0].weight, 1.0);
    }

    #[test]
    fn optimal_not_greedy() {
        // Greedy nearest-first pairs A1–B1 (10 mm) and leaves A2 alone; the optimum pairs
        // A1–B2 and A2–B1.
        let a = [lm(1, 0.0, 0.0), lm(2, 60.0, 0.0)];
        let b = [lm(1, 10.0, 0.0), lm(2, -50.0, 0.0)];
        let c = compare_maps(&a, &b, 0.07);
        assert_eq!(c.matches.len(), 2);
        let pairs: Vec<(u64, u64)> = c.matches.iter().map(|m| (m.a_id, m.b_id)).collect();
        assert_eq!(pairs, vec![(1, 2), (2, 1)]);
        assert_eq!((c.precision, c.recall), (1.0, 1.0));
    }

    #[test]
    fn outliers_ignored_and_statistics() {
        let mut u = lm(3, 500.0, 0.0);
        u.uncertain = true;
        let a = [lm(1, 0.0, 0.0), lm(2, 200.0, 0.0), u];
        let b = [lm(1, 3.0, 4.0), lm(2, 1000.0, 0.0), lm(3, 520.0, 0.0)];
        let c = compare_maps(&a, &b, 0.07);
        assert_eq!(c.matches.len(), 1);
        assert!((c.matches[0].distance_mm - 5.0).abs() < 1e-9);
        assert_eq!(
            c.outliers_a.iter().map(|o| o.id).collect::<Vec<_>>(),
            vec![2]
        );
        assert_eq!(
            c.outliers_b.iter().map(|o| o.id).collect::<Vec<_>>(),
            vec![2]
        );
        assert_eq!(
            c.ignored_b.iter().map(|o| o.id).collect::<Vec<_>>(),
            vec![3]
        );
        assert_eq!((c.recall, c.precision), (0.5, 0.5));
        assert!((c.errors.x_mm.mean - 3.0).abs() < 1e-9 && (c.errors.y_mm.mean - 4.0).abs() < 1e-9);
        assert_eq!(c.cdf().len(), 1);
    }

    #[test]
    fn empty_maps_give_zeros() {
        let c = compare_maps(&[], &[], 0.07);
        assert_eq!(
            (c.precision, c.recall, c.errors.distance_mm.mean),
            (0.0, 0.0, 0.0)
        );
        let c = compare_maps(&[lm(1, 0.0, 0.0)], &[], 0.07);
        assert_eq!((c.precision, c.recall, c.a.outliers), (0.0, 0.0, 1));
        assert!(c.cdf().is_empty());
    }

    proptest! {
        #[test]
        fn as_good_as_every_matching(
            a in proptest::collection::vec((0.0..300.0f64, 0.0..100.0f64), 0..7),
            b in proptest::collection::vec((0.0..300.0f64, 0.0..100.0f64), 0..7),
        ) {
            let a: Vec<Landmark> = a.iter().enumerate().map(|(k, p)| lm(k as u64 + 1, p.0, p.1)).collect();
            let b: Vec<Landmark> = b.iter().enumerate().map(|(k, p)| lm(k as u64 + 1, p.0, p.1)).collect();
            let c = compare_maps(&a, &b, 0.07);
            let (n, cost) = best_matching_naive(&a, &b, 0.07);
            prop_assert_eq!(c.matches.len(), n);
            let ours: i64 = c.matches.iter().map(|m| (m.distance_mm * 1e3).round() as i64).sum();
            // Rounding each distance to whole micrometres may differ by one per pair.
            prop_assert!((ours - cost).abs() <= n as i64, "{} vs {}", ours, cost);
            prop_assert!(c.matches.iter().all(|m| m.distance_mm <= 70.0 + 1e-9));
        }
    }
}
