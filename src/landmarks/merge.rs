//! Merging georeferenced SEPs of overlapping frames into landmarks, independent of frame order.
//!
//! # Contract
//!
//! Each observation is a ground point with its identity, (frame, index within the frame). Two
//! observations are *linked* when they come from different frames and lie at most `radius_m`
//! apart (borders included). A landmark is a connected component of the links (single linkage):
//! a chain of observations, each within the radius of the next, is one plant seen by several
//! frames. The components depend only on the set of observations, so the result is the same for
//! any order of the input; observations of one frame are never linked directly (two SEPs of one
//! frame are two plants), though a chain through other frames can join them.
//!
//! Output order: the members of a cluster sorted by (frame, index); clusters sorted by their
//! first member. An empty input gives no clusters; an observation linked to nothing is a
//! cluster of its own. Non-finite points are never linked.

use rstar::RTree;
use rstar::primitives::GeomWithData;

/// One georeferenced SEP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// The frame, as its rank in the sequence.
    pub frame: u32,
    /// The SEP's index within its frame.
    pub index: u32,
    pub x_m: f64,
    pub y_m: f64,
}

impl Observation {
    fn key(&self) -> (u32, u32) {
        (self.frame, self.index)
    }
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

/// Groups from sets: members sorted by key, groups sorted by their first member.
fn canonical(observations: &[Observation], sets: &mut DisjointSets) -> Vec<Vec<usize>> {
    let mut by_root: std::collections::HashMap<usize, Vec<usize>> =
        std::collections::HashMap::new();
    for i in 0..observations.len() {
        by_root.entry(sets.find(i)).or_default().push(i);
    }
    let key = |i: &usize| observations.get(*i).map(Observation::key);
    let mut clusters: Vec<Vec<usize>> = by_root.into_values().collect();
    for members in &mut clusters {
        members.sort_by_key(key);
    }
    clusters.sort_by_key(|members| members.first().and_then(key));
    clusters
}

/// The clusters of `observations` (indices into it) under the contract above. Uses an R-tree:
/// O(n log n) for well-spread points.
pub fn merge_observations(observations: &[Observation], radius_m: f64) -> Vec<Vec<usize>> {
    let mut sets = DisjointSets::new(observations.len());
    let points: Vec<GeomWithData<[f64; 2], usize>> = observations
        .iter()
        .enumerate()
        .filter(|(_, o)| o.x_m.is_finite() && o.y_m.is_finite())
        .map(|(i, o)| GeomWithData::new([o.x_m, o.y_m], i))
        .collect();
    let tree = RTree::bulk_load(points);
    let r2 = radius_m * radius_m;
    for (i, o) in observations.iter().enumerate() {
        if !(o.x_m.is_finite() && o.y_m.is_finite()) {
            continue;
        }
        for near in tree.locate_within_distance([o.x_m, o.y_m], r2) {
            let j = near.data;
            if j > i && observations.get(j).is_some_and(|p| p.frame != o.frame) {
                sets.union(i, j);
            }
        }
    }
    canonical(observations, &mut sets)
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

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn obs(frame: u32, index: u32, x_mm: f64, y_mm: f64) -> Observation {
        Observation {
            frame,
            index,
            x_m: x_mm * 1e-3,
            y_m: y_mm * 1e-3,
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
    }
}
