//! Merging georeferenced SEPs of overlapping frames into landmarks, independent of frame order.
//!
//! Two methods, chosen by [`MergeMethod`]:
//!
//! # `paper`: single linkage within a radius ([`merge_observations`])
//!
//! Each observation is a ground point with its identity, (frame, index within the frame). Two
//! observations are *linked* when they come from different frames and lie at most `radius_m`
//! apart (borders included). A landmark is a connected component of the links (single linkage):
//! a chain of observations, each within the radius of the next, is one plant seen by several
//! frames. The components depend only on the set of observations, so the result is the same for
//! any order of the input; observations of one frame are never linked directly (two SEPs of one
//! frame are two plants), though a chain through other frames can join them.
//!
//! # `gated`: what the poses say ([`merge_gated`])
//!
//! Each observation also carries the covariance of its ground point (the pose's, its heading's
//! lever arm and the SEP's own localisation). A *candidate* is a pair of observations of
//! different frames whose difference d has a squared Mahalanobis distance
//! dᵀ(Σ₁ + Σ₂)⁻¹d at most the gate (a χ² quantile with two degrees of freedom). Candidates are
//! taken in order of that distance (ties by the two observations' identities), and each joins
//! the two landmarks its observations are in when
//! - they are different landmarks,
//! - no frame has an observation in both (a landmark holds at most one SEP of a frame: two
//!   plants seen in one frame are two plants, whatever chain of other frames lies between), and
//! - the landmarks' own estimates agree: their information-weighted means m₁, m₂ with
//!   covariances P₁ = (Σ Σᵢ⁻¹)⁻¹, P₂ have (m₁ − m₂)ᵀ(P₁ + P₂)⁻¹(m₁ − m₂) within the same gate
//!   (for two single observations this is the candidate's own test).
//!
//! The order of the candidates depends only on the set of observations, so the result does not
//! depend on the input's order either. An observation whose point or covariance is not finite,
//! or whose covariance is not positive definite, is linked to nothing.
//!
//! Output order, both methods: the members of a cluster sorted by (frame, index); clusters
//! sorted by their first member. An empty input gives no clusters; an observation linked to
//! nothing is a cluster of its own.

use std::collections::{BTreeMap, HashMap};

use rstar::primitives::{GeomWithData, Rectangle};
use rstar::{AABB, RTree};

/// The SEPs of one frame, each with its observation's index.
type SepTree = RTree<GeomWithData<[f64; 2], usize>>;

/// One georeferenced SEP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// The frame, as its rank in the sequence.
    pub frame: u32,
    /// The SEP's index within its frame.
    pub index: u32,
    pub x_m: f64,
    pub y_m: f64,
    /// The covariance of the ground point, `[xx, xy, yy]`, m² (used by [`merge_gated`] only).
    pub cov_m2: [f64; 3],
}

impl Observation {
    fn key(&self) -> (u32, u32) {
        (self.frame, self.index)
    }

    fn finite(&self) -> bool {
        self.x_m.is_finite() && self.y_m.is_finite()
    }
}

/// How SEPs of different frames become one landmark.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum MergeMethod {
    /// The Mahalanobis gate on the poses' covariances, at most one SEP of a frame per landmark.
    Gated,
    /// The paper's: single linkage within the merge radius.
    Paper,
}

impl MergeMethod {
    pub fn name(self) -> &'static str {
        match self {
            MergeMethod::Gated => "gated",
            MergeMethod::Paper => "paper",
        }
    }
}

/// The χ² quantile with two degrees of freedom at probability `p` (0 < p < 1): −2 ln(1 − p),
/// exact (the χ²₂ distribution is exponential with mean 2).
pub fn chi2_2dof(p: f64) -> f64 {
    -2.0 * (1.0 - p).ln()
}

/// A symmetric 2×2 matrix `[xx, xy, yy]`.
pub(crate) type Sym2 = [f64; 3];

pub(crate) fn add(a: Sym2, b: Sym2) -> Sym2 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// The inverse of a positive definite `m`, or `None`.
fn inverse(m: Sym2) -> Option<Sym2> {
    let det = m[0] * m[2] - m[1] * m[1];
    (m.iter().all(|v| v.is_finite()) && m[0] > 0.0 && det > 0.0 && det.is_finite())
        .then(|| [m[2] / det, -m[1] / det, m[0] / det])
}

/// dᵀ M⁻¹ d for positive definite `m`, else infinity.
fn mahalanobis2(d: [f64; 2], m: Sym2) -> f64 {
    match inverse(m) {
        Some(i) => i[0] * d[0] * d[0] + 2.0 * i[1] * d[0] * d[1] + i[2] * d[1] * d[1],
        None => f64::INFINITY,
    }
}

/// The largest eigenvalue of symmetric `m`.
fn largest_eigenvalue(m: Sym2) -> f64 {
    let mean = 0.5 * (m[0] + m[2]);
    let half = 0.5 * (m[0] - m[2]);
    mean + half.hypot(m[1])
}

/// Union–find with path halving and union by size.
struct DisjointSets {
    parent: Vec<usize>,
    size: Vec<usize>,
}

impl DisjointSets {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n).collect(),
            size: vec![1; n],
        }
    }

    fn find(&mut self, mut i: usize) -> usize {
        while let Some(&p) = self.parent.get(i) {
            if p == i {
                break;
            }
            let grand = self.parent.get(p).copied().unwrap_or(p);
            if let Some(slot) = self.parent.get_mut(i) {
                *slot = grand;
            }
            i = grand;
        }
        i
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return;
        }
        let sa = self.size.get(ra).copied().unwrap_or(1);
        let sb = self.size.get(rb).copied().unwrap_or(1);
        let (big, small) = if sa >= sb { (ra, rb) } else { (rb, ra) };
        if let Some(p) = self.parent.get_mut(small) {
            *p = big;
        }
        if let Some(s) = self.size.get_mut(big) {
            *s = sa + sb;
        }
    }
}

/// Groups from sets: members sorted by key, groups sorted by their first member. Grouped
/// through a vector indexed by root, not a map: a frame of 100,000 SEPs gives as many groups.
fn canonical(observations: &[Observation], sets: &mut DisjointSets) -> Vec<Vec<usize>> {
    let mut group_of_root = vec![usize::MAX; observations.len()];
    let mut clusters: Vec<Vec<usize>> = Vec::new();
    for i in 0..observations.len() {
        let root = sets.find(i);
        let Some(group) = group_of_root.get_mut(root) else {
            continue;
        };
        if *group == usize::MAX {
            *group = clusters.len();
            clusters.push(Vec::with_capacity(1));
        }
        if let Some(members) = clusters.get_mut(*group) {
            members.push(i);
        }
    }
    drop(group_of_root);
    let key = |i: &usize| observations.get(*i).map(Observation::key);
    for members in &mut clusters {
        members.sort_by_key(key);
    }
    clusters.sort_by_key(|members| members.first().and_then(key));
    clusters
}

/// The clusters of `observations` (indices into it) under the `paper` contract above. Uses an
/// R-tree:
/// O(n log n) for well-spread points.
pub fn merge_observations(observations: &[Observation], radius_m: f64) -> Vec<Vec<usize>> {
    let mut sets = DisjointSets::new(observations.len());
    let finite: Vec<usize> = (0..observations.len())
        .filter(|&i| observations.get(i).is_some_and(Observation::finite))
        .collect();
    let r2 = radius_m * radius_m;
    cross_frame_pairs(observations, &finite, |_| r2, |i, j| sets.union(i, j));
    canonical(observations, &mut sets)
}

/// Calls `visit(i, j)` for every pair of observations of `indices` from different frames with
/// i < j and j within `radius2(i)` (squared metres) of i.
///
/// Each frame has an R-tree of its own, and a tree of the frames' bounding boxes finds the
/// frames near an observation, so a query never walks its own frame's SEPs: one tree of all of
/// them returned every SEP of a dense frame within the radius (170,000 SEPs in one frame, 1.6 mm
/// apart, took 20 s to merge).
fn cross_frame_pairs(
    observations: &[Observation],
    indices: &[usize],
    radius2: impl Fn(usize) -> f64,
    mut visit: impl FnMut(usize, usize),
) {
    let mut by_frame: BTreeMap<u32, Vec<GeomWithData<[f64; 2], usize>>> = BTreeMap::new();
    for &i in indices {
        if let Some(o) = observations.get(i) {
            by_frame
                .entry(o.frame)
                .or_default()
                .push(GeomWithData::new([o.x_m, o.y_m], i));
        }
    }
    let frames: Vec<(u32, SepTree)> = by_frame
        .into_iter()
        .map(|(frame, points)| (frame, RTree::bulk_load(points)))
        .collect();
    let boxes = RTree::bulk_load(
        frames
            .iter()
            .enumerate()
            .map(|(slot, (_, tree))| {
                GeomWithData::new(Rectangle::from_aabb(tree.root().envelope()), slot)
            })
            .collect(),
    );
    for &i in indices {
        let Some(o) = observations.get(i) else {
            continue;
        };
        let p = [o.x_m, o.y_m];
        let r2 = radius2(i);
        let r = r2.sqrt();
        let around = AABB::from_corners([p[0] - r, p[1] - r], [p[0] + r, p[1] + r]);
        for near_frame in boxes.locate_in_envelope_intersecting(&around) {
            let Some((frame, tree)) = frames.get(near_frame.data) else {
                continue;
            };
            if *frame == o.frame {
                continue;
            }
            for near in tree.locate_within_distance(p, r2) {
                if near.data > i {
                    visit(i, near.data);
                }
            }
        }
    }
}

/// The naive reference: every pair checked. O(n²); for tests.
pub fn merge_observations_naive(observations: &[Observation], radius_m: f64) -> Vec<Vec<usize>> {
    let mut sets = DisjointSets::new(observations.len());
    for (i, a) in observations.iter().enumerate() {
        for (j, b) in observations.iter().enumerate().skip(i + 1) {
            let d2 = (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2);
            if a.frame != b.frame && d2 <= radius_m * radius_m {
                sets.union(i, j);
            }
        }
    }
    canonical(observations, &mut sets)
}

/// Gaussian estimates of a point fused in information form: Σ Σᵢ⁻¹ and Σ Σᵢ⁻¹ xᵢ. The gated
/// merge's landmarks and their placed positions are both this.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Information {
    information: Sym2,
    weighted: [f64; 2],
}

impl Information {
    /// One point `x` of covariance `cov`, or `None` where `cov` is not positive definite.
    pub(crate) fn of(x: [f64; 2], cov: Sym2) -> Option<Self> {
        let i = inverse(cov)?;
        Some(Self {
            information: i,
            weighted: [i[0] * x[0] + i[1] * x[1], i[1] * x[0] + i[2] * x[1]],
        })
    }

    pub(crate) fn add(self, other: Self) -> Self {
        Self {
            information: add(self.information, other.information),
            weighted: [
                self.weighted[0] + other.weighted[0],
                self.weighted[1] + other.weighted[1],
            ],
        }
    }

    /// The information-weighted mean and its covariance.
    pub(crate) fn estimate(&self) -> Option<([f64; 2], Sym2)> {
        let p = inverse(self.information)?;
        let [a, b] = self.weighted;
        Some(([p[0] * a + p[1] * b, p[1] * a + p[2] * b], p))
    }
}

/// A landmark being built by [`merge_gated`]: its frames (sorted) and its information.
#[derive(Clone, Debug)]
struct Cluster {
    frames: Vec<u32>,
    fused: Information,
}

impl Cluster {
    fn of(o: &Observation) -> Option<Self> {
        Some(Self {
            frames: vec![o.frame],
            fused: Information::of([o.x_m, o.y_m], o.cov_m2)?,
        })
    }

    fn shares_a_frame(&self, other: &Cluster) -> bool {
        let (mut i, mut j) = (0, 0);
        while let (Some(a), Some(b)) = (self.frames.get(i), other.frames.get(j)) {
            match a.cmp(b) {
                std::cmp::Ordering::Equal => return true,
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
            }
        }
        false
    }

    fn absorb(&mut self, other: Cluster) {
        let mut frames = std::mem::take(&mut self.frames);
        frames.extend(other.frames);
        frames.sort_unstable();
        self.frames = frames;
        self.fused = self.fused.add(other.fused);
    }
}

/// Whether observation `o` can take part in [`merge_gated`].
fn gateable(o: &Observation) -> bool {
    o.finite() && inverse(o.cov_m2).is_some()
}

/// A candidate pair: its squared Mahalanobis distance and the two observations, the one with
/// the smaller key first.
type Candidate = (f64, usize, usize);

fn candidate(observations: &[Observation], i: usize, j: usize, gate: f64) -> Option<Candidate> {
    let (a, b) = (observations.get(i)?, observations.get(j)?);
    if a.frame == b.frame || !gateable(a) || !gateable(b) {
        return None;
    }
    let d2 = mahalanobis2([a.x_m - b.x_m, a.y_m - b.y_m], add(a.cov_m2, b.cov_m2));
    (d2 <= gate).then_some(if a.key() <= b.key() {
        (d2, i, j)
    } else {
        (d2, j, i)
    })
}

/// Joins landmarks along `candidates` under the contract's three rules.
fn agglomerate(
    observations: &[Observation],
    mut candidates: Vec<Candidate>,
    gate: f64,
) -> Vec<Vec<usize>> {
    let key = |i: usize| observations.get(i).map(Observation::key);
    candidates.sort_by(|a, b| {
        a.0.total_cmp(&b.0)
            .then_with(|| key(a.1).cmp(&key(b.1)))
            .then_with(|| key(a.2).cmp(&key(b.2)))
    });
    let mut sets = DisjointSets::new(observations.len());
    // The landmarks that have been joined, by their root; a root not in it is one observation
    // alone, whose cluster is made when a candidate reaches it (most never are, and a frame of
    // 100,000 SEPs would otherwise hold a cluster for each).
    let mut joined: HashMap<usize, Cluster> = HashMap::new();
    let alone = |joined: &HashMap<usize, Cluster>, root: usize| {
        if joined.contains_key(&root) {
            None
        } else {
            observations.get(root).and_then(Cluster::of)
        }
    };
    for (_, i, j) in candidates {
        let (ri, rj) = (sets.find(i), sets.find(j));
        if ri == rj {
            continue;
        }
        let (alone_i, alone_j) = (alone(&joined, ri), alone(&joined, rj));
        let (Some(a), Some(b)) = (
            joined.get(&ri).or(alone_i.as_ref()),
            joined.get(&rj).or(alone_j.as_ref()),
        ) else {
            continue;
        };
        if a.shares_a_frame(b) {
            continue;
        }
        let agree = match (a.fused.estimate(), b.fused.estimate()) {
            (Some((ma, pa)), Some((mb, pb))) => {
                mahalanobis2([ma[0] - mb[0], ma[1] - mb[1]], add(pa, pb)) <= gate
            }
            _ => false,
        };
        if !agree {
            continue;
        }
        let (Some(a), Some(b)) = (
            joined.remove(&ri).or(alone_i),
            joined.remove(&rj).or(alone_j),
        ) else {
            continue;
        };
        sets.union(ri, rj);
        let root = sets.find(ri);
        let (mut kept, taken) = if root == ri { (a, b) } else { (b, a) };
        kept.absorb(taken);
        joined.insert(root, kept);
    }
    drop(joined);
    canonical(observations, &mut sets)
}

/// The clusters of `observations` under the `gated` contract above, at squared Mahalanobis
/// distance `gate` (e.g. [`chi2_2dof`] of 0.999). An R-tree finds the candidates: a pair whose
/// Mahalanobis distance is within the gate lies within √(gate · (λ₁ + λ₂)) in metres, λ the
/// largest eigenvalues of the two covariances, so each observation is queried at that radius
/// with the largest λ of all for its partner's.
pub fn merge_gated(observations: &[Observation], gate: f64) -> Vec<Vec<usize>> {
    let valid: Vec<usize> = (0..observations.len())
        .filter(|&i| observations.get(i).is_some_and(gateable))
        .collect();
    let lambda = |i: usize| {
        observations
            .get(i)
            .map_or(0.0, |o| largest_eigenvalue(o.cov_m2))
    };
    let lambda_max = valid.iter().map(|&i| lambda(i)).fold(0.0, f64::max);
    let mut candidates = Vec::new();
    cross_frame_pairs(
        observations,
        &valid,
        // A hair wider than the bound, so rounding never drops a pair the gate keeps.
        |i| gate * (lambda(i) + lambda_max) * (1.0 + 1e-9),
        |i, j| {
            if let Some(c) = candidate(observations, i, j, gate) {
                candidates.push(c);
            }
        },
    );
    agglomerate(observations, candidates, gate)
}

/// The reference of [`merge_gated`]: every pair's distance computed and gated. O(n²); for tests.
pub fn merge_gated_naive(observations: &[Observation], gate: f64) -> Vec<Vec<usize>> {
    let mut candidates = Vec::new();
    for i in 0..observations.len() {
        for j in i + 1..observations.len() {
            if let Some(c) = candidate(observations, i, j, gate) {
                candidates.push(c);
            }
        }
    }
    agglomerate(observations, candidates, gate)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn obs(frame: u32, index: u32, x_mm: f64, y_mm: f64) -> Observation {
        // σ = 3.23 mm a axis: the 7.9 mm GNSS 95 % error as an isotropic Gaussian.
        let var = (0.0079_f64 / 2.447_746_830_680_816).powi(2);
        Observation {
            frame,
            index,
            x_m: x_mm * 1e-3,
            y_m: y_mm * 1e-3,
            cov_m2: [var, 0.0, var],
        }
    }

    /// Clusters as sets of (frame, index) keys.
    fn keyed(observations: &[Observation], clusters: &[Vec<usize>]) -> Vec<Vec<(u32, u32)>> {
        clusters
            .iter()
            .map(|c| c.iter().map(|&i| observations[i].key()).collect())
            .collect()
    }

    #[test]
    fn chains_across_frames_but_never_within_one() {
        let o = [
            obs(0, 0, 0.0, 0.0),
            obs(1, 0, 5.0, 0.0),
            obs(2, 0, 10.0, 0.0), // 5 mm from (1,0): one chain of three
            obs(0, 1, 3.0, 0.0),  // same frame as (0,0), 2 mm from (1,0): joins via frame 1
            obs(3, 0, 100.0, 0.0),
            obs(3, 1, 101.0, 0.0), // same frame, 1 mm apart: two plants
        ];
        let c = merge_observations(&o, 0.0079);
        assert_eq!(
            keyed(&o, &c),
            vec![
                vec![(0, 0), (0, 1), (1, 0), (2, 0)],
                vec![(3, 0)],
                vec![(3, 1)]
            ]
        );
        assert!(merge_observations(&[], 0.0079).is_empty());
    }

    #[test]
    fn the_radius_is_inclusive() {
        let o = [obs(0, 0, 0.0, 0.0), obs(1, 0, 0.0, 7.9)];
        assert_eq!(merge_observations(&o, 0.0079 + 1e-12).len(), 1);
        assert_eq!(merge_observations(&o, 0.0078).len(), 2);
    }

    #[test]
    fn the_chi2_quantiles_are_exact() {
        assert!((chi2_2dof(0.95) - 5.991_464_547_107_979).abs() < 1e-12);
        assert!((chi2_2dof(0.99) - 9.210_340_371_976_182).abs() < 1e-12);
        assert!((chi2_2dof(0.999) - 13.815_510_557_964_274).abs() < 1e-12);
    }

    #[test]
    fn two_plants_5_mm_apart_in_one_frame_stay_two() {
        // Frame 0 sees two plants 5 mm apart; frame 1 sees one of them between the two: the
        // paper's single linkage joins all three through frame 1, the gate never puts two SEPs
        // of frame 0 into one landmark.
        let o = [
            obs(0, 0, 0.0, 0.0),
            obs(0, 1, 5.0, 0.0),
            obs(1, 0, 2.0, 0.0),
        ];
        assert_eq!(merge_observations(&o, 0.0079).len(), 1);
        let gated = keyed(&o, &merge_gated(&o, chi2_2dof(0.999)));
        assert_eq!(gated, vec![vec![(0, 0), (1, 0)], vec![(0, 1)]]);
        // Frame 1 sees both plants too: each pairs with its own.
        let o = [
            obs(0, 0, 0.0, 0.0),
            obs(0, 1, 5.0, 0.0),
            obs(1, 0, 0.6, 0.4),
            obs(1, 1, 5.5, -0.3),
        ];
        let gated = keyed(&o, &merge_gated(&o, chi2_2dof(0.999)));
        assert_eq!(gated, vec![vec![(0, 0), (1, 0)], vec![(0, 1), (1, 1)]]);
    }

    #[test]
    fn the_gate_follows_the_covariances() {
        // 12 mm apart: beyond the paper's 7.9 mm, within the gate of two 3.23 mm errors
        // (d² = 144 / (2 · 10.4) = 6.9 ≤ 13.8).
        let o = [obs(0, 0, 0.0, 0.0), obs(1, 0, 12.0, 0.0)];
        assert_eq!(merge_observations(&o, 0.0079).len(), 2);
        assert_eq!(merge_gated(&o, chi2_2dof(0.999)).len(), 1);
        // With poses ten times surer (σ 0.32 mm), 12 mm is two plants.
        let sure = o.map(|mut p| {
            p.cov_m2 = p.cov_m2.map(|v| v / 100.0);
            p
        });
        assert_eq!(merge_gated(&sure, chi2_2dof(0.999)).len(), 2);
        // An elongated covariance: along x far, across x near.
        let long = |frame, x_mm: f64, y_mm: f64| Observation {
            cov_m2: [1e-4, 0.0, 1e-7],
            ..obs(frame, 0, x_mm, y_mm)
        };
        assert_eq!(
            merge_gated(&[long(0, 0.0, 0.0), long(1, 30.0, 0.0)], 13.8).len(),
            1
        );
        assert_eq!(
            merge_gated(&[long(0, 0.0, 0.0), long(1, 0.0, 3.0)], 13.8).len(),
            2
        );
    }

    #[test]
    fn landmarks_whose_means_disagree_are_not_joined() {
        // Two clusters of three frames each, their means 11 mm apart, bridged by a pair of
        // observations 7 mm apart: the pair passes the gate (and the paper's radius, which
        // chains all six), the clusters' means do not (d² = 11.4² / (2/3 · 10.4) = 18.8).
        let o = [
            obs(0, 0, 0.0, 0.0),
            obs(1, 0, 0.5, 0.0),
            obs(2, 0, 6.5, 0.0),
            obs(3, 0, 14.0, 0.0),
            obs(4, 0, 13.5, 0.0),
            obs(5, 0, 13.8, 0.0),
        ];
        let gated = keyed(&o, &merge_gated(&o, chi2_2dof(0.999)));
        assert_eq!(
            gated,
            vec![vec![(0, 0), (1, 0), (2, 0)], vec![(3, 0), (4, 0), (5, 0)]]
        );
        assert_eq!(merge_observations(&o, 0.0079).len(), 1);
    }

    #[test]
    fn broken_observations_are_linked_to_nothing() {
        let mut o = vec![
            obs(0, 0, 0.0, 0.0),
            obs(1, 0, 1.0, 0.0),
            obs(2, 0, 0.5, 0.0),
        ];
        o[1].cov_m2 = [0.0, 0.0, 0.0];
        o[2].x_m = f64::NAN;
        let c = merge_gated(&o, chi2_2dof(0.999));
        assert_eq!(c.len(), 3);
        assert_eq!(
            merge_gated(&o, chi2_2dof(0.999)),
            merge_gated_naive(&o, chi2_2dof(0.999))
        );
        assert!(merge_gated(&[], 13.8).is_empty());
    }

    fn observations() -> impl Strategy<Value = Vec<Observation>> {
        proptest::collection::vec((0u32..6, 0.0..80.0f64, 0.0..40.0f64), 0..60).prop_map(|v| {
            let mut count = [0u32; 6];
            v.into_iter()
                .map(|(f, x, y)| {
                    let index = count[f as usize];
                    count[f as usize] += 1;
                    obs(f, index, x, y)
                })
                .collect()
        })
    }

    proptest! {
        #[test]
        fn equals_the_naive_reference_and_ignores_order(
            o in observations(), seed in any::<u64>(), radius_mm in 1.0..15.0f64,
        ) {
            let r = radius_mm * 1e-3;
            let fast = keyed(&o, &merge_observations(&o, r));
            prop_assert_eq!(&fast, &keyed(&o, &merge_observations_naive(&o, r)));
            // Shuffled input, same clusters.
            use rand::{SeedableRng, seq::SliceRandom};
            let mut shuffled = o.clone();
            shuffled.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
            prop_assert_eq!(&fast, &keyed(&shuffled, &merge_observations(&shuffled, r)));
        }

        #[test]
        fn gated_equals_the_naive_reference_ignores_order_and_keeps_frames_apart(
            o in gated_observations(), seed in any::<u64>(), p in 0.9..0.9999f64,
        ) {
            let gate = chi2_2dof(p);
            let fast = keyed(&o, &merge_gated(&o, gate));
            prop_assert_eq!(&fast, &keyed(&o, &merge_gated_naive(&o, gate)));
            use rand::{SeedableRng, seq::SliceRandom};
            let mut shuffled = o.clone();
            shuffled.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
            prop_assert_eq!(&fast, &keyed(&shuffled, &merge_gated(&shuffled, gate)));
            for cluster in &fast {
                let mut frames: Vec<u32> = cluster.iter().map(|k| k.0).collect();
                frames.dedup();
                prop_assert_eq!(frames.len(), cluster.len(), "two SEPs of a frame in {:?}", cluster);
            }
        }
    }

    /// Observations with covariances of different sizes, shapes and orientations.
    fn gated_observations() -> impl Strategy<Value = Vec<Observation>> {
        proptest::collection::vec(
            (
                0u32..6,
                0.0..60.0f64,
                0.0..30.0f64,
                0.5..6.0f64,
                0.5..6.0f64,
                -0.9..0.9f64,
            ),
            0..60,
        )
        .prop_map(|v| {
            let mut count = [0u32; 6];
            v.into_iter()
                .map(|(f, x, y, sx, sy, rho)| {
                    let index = count[f as usize];
                    count[f as usize] += 1;
                    let (sx, sy) = (sx * 1e-3, sy * 1e-3);
                    Observation {
                        cov_m2: [sx * sx, rho * sx * sy, sy * sy],
                        ..obs(f, index, x, y)
                    }
                })
                .collect()
        })
    }
}
