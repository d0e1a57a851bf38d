//! A landmark map: its on-disk form (versioned) and how it is built from the SEPs of a sequence.

use std::collections::BTreeMap;
use std::sync::Arc;

use rstar::primitives::GeomWithData;
use rstar::{PointDistance, RTree};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::georef::{footprint_radius_m, frame_sees, ground_from_image};
use super::merge::{
    Information, MergeMethod, Observation, Sym2, add, chi2_2dof, merge_gated, merge_observations,
};
use crate::dataset::Camera;
use crate::dataset::poses::FramePose;

/// `format` of a map file.
pub const MAP_FORMAT: &str = "stemmark-landmark-map";
/// The map format version this build writes and reads.
pub const MAP_SCHEMA_VERSION: u32 = 1;
/// The only unit of map coordinates.
pub const METRES: &str = "m";
/// The name of the local frame of a dataset whose sequences name no field.
pub const LOCAL_FRAME: &str = "local";

/// Where map coordinates live: a named local metric frame (the field's), in metres.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct CoordinateFrame {
    /// `field <name>` when the sequence names its field, else `local`; maps are comparable only
    /// within one frame.
    pub name: String,
    /// Always `m`.
    pub units: String,
}

impl CoordinateFrame {
    /// The frame of a sequence recorded on `field` (or on an unnamed one).
    pub fn of_field(field: Option<&str>) -> Self {
        Self {
            name: field.map_or_else(|| LOCAL_FRAME.to_owned(), |f| format!("field {f}")),
            units: METRES.to_owned(),
        }
    }
}

/// Where the SEPs of a map came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MapSource {
    /// `annotations`, `predictions`, or `csv` for a map read from a CSV file.
    pub kind: String,
    /// The predictions folder or CSV file, as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
}

/// How the frames of the sequence were used.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct FrameCounts {
    /// Frames of the sequence.
    pub total: usize,
    /// Frames whose SEPs are in the map.
    pub used: usize,
    /// Frames left out for want of a pose.
    pub without_pose: usize,
    /// Frames left out for want of SEPs (no predictions file).
    pub without_seps: usize,
    /// The names of the frames without a pose.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub without_pose_names: Vec<String>,
}

/// One SEP of one frame that went into a landmark.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SourceSep {
    // Shared by the SEPs of one frame (a doc comment would enter the map's schema).
    pub frame: Arc<str>,
    /// Its index among the frame's SEPs (plants or detections, in file order).
    pub index: usize,
    pub u_px: f64,
    pub v_px: f64,
    /// Its own ground point.
    pub x_m: f64,
    pub y_m: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant_id: Option<u64>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub uncertain: bool,
}

/// One plant of the map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Landmark {
    /// 1, 2, … in order of x, then y.
    pub id: u64,
    pub x_m: f64,
    pub y_m: f64,
    /// The most frequent class of its SEPs (ties: the first by name); none for detections.
    #[serde(default)]
    pub class: Option<Arc<str>>,
    /// Every SEP of it is uncertain: carried, but left out of comparisons.
    #[serde(default)]
    pub uncertain: bool,
    /// Frames with a SEP of it.
    pub frames_seen: usize,
    /// Frames whose footprint holds it (those that saw it included).
    pub frames_visible: usize,
    /// Mean score of its SEPs that have one.
    #[serde(default)]
    pub mean_score: Option<f64>,
    /// The SEPs it was placed from (its certain ones; all of them when none is certain).
    #[serde(default)]
    pub observations: usize,
    /// Their root-mean-square distance from its position, mm (none for a single SEP).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spread_mm: Option<f64>,
    /// The covariance of its position, `[xx, xy, yy]`, m²: the information-weighted mean's, from
    /// its SEPs' covariances (gated merge only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance_m2: Option<[f64; 3]>,
    #[serde(default)]
    pub sources: Vec<SourceSep>,
}

/// `map.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LandmarkMap {
    /// Always `stemmark-landmark-map`.
    pub format: String,
    /// Format version; this build writes and reads version 1.
    #[schemars(extend("const" = 1))]
    pub schema_version: u32,
    pub coordinate_frame: CoordinateFrame,
    pub dataset: String,
    pub sequence: String,
    pub source: MapSource,
    /// The paper's merge radius: with `merge.method` `paper` (or no `merge`, in maps written
    /// before it), SEPs of different frames closer than this were merged.
    pub merge_radius_m: f64,
    /// How SEPs were merged; absent in maps written before the gated merge (they used the
    /// paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub merge: Option<MergeSettings>,
    /// SEPs scored below this were left out.
    #[serde(default)]
    pub min_score: Option<f64>,
    /// Where `min_score` came from: `--min-score`, or the model's card (its path, or the
    /// built-in model's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_score_from: Option<String>,
    #[serde(default)]
    pub camera: Option<Camera>,
    #[serde(default)]
    pub frames: FrameCounts,
    pub landmarks: Vec<Landmark>,
}

impl LandmarkMap {
    /// An empty map in `frame`.
    pub fn empty(frame: CoordinateFrame, source: MapSource) -> Self {
        Self {
            format: MAP_FORMAT.to_owned(),
            schema_version: MAP_SCHEMA_VERSION,
            coordinate_frame: frame,
            dataset: String::new(),
            sequence: String::new(),
            source,
            merge_radius_m: 0.0,
            merge: None,
            min_score: None,
            min_score_from: None,
            camera: None,
            frames: FrameCounts::default(),
            landmarks: Vec::new(),
        }
    }
}

/// How a map's SEPs were merged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct MergeSettings {
    pub method: MergeMethod,
    /// `gated`: the gate's probability, and the squared Mahalanobis distance it is (χ², two
    /// degrees of freedom).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gate_probability: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gate_chi2: Option<f64>,
    /// `gated`: the 95 % position error taken for poses without a covariance, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub assumed_error_p95_m: Option<f64>,
    /// `gated`: the SEPs' own localisation error on the ground, σ a axis, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sep_sigma_m: Option<f64>,
    /// Frames used whose pose carried a position covariance.
    #[serde(default)]
    pub poses_with_covariance: usize,
}

/// One SEP of a frame, as the map builder takes it.
#[derive(Clone, Debug, PartialEq)]
pub struct SepInput {
    pub u_px: f64,
    pub v_px: f64,
    pub score: Option<f64>,
    /// Shared by the SEPs of a class (a frame of 100,000 plants has a handful of classes).
    pub class: Option<Arc<str>>,
    pub plant_id: Option<u64>,
    pub uncertain: bool,
}

/// One frame, as the map builder takes it.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameInput {
    pub name: String,
    /// `None`: the frame is skipped and counted.
    pub pose: Option<FramePose>,
    /// Width and height in pixels, for the footprint (`None`: it counts only where it saw).
    pub size: Option<(u32, u32)>,
    /// `None`: no SEPs were found for it (no predictions file); skipped and counted.
    pub seps: Option<Vec<SepInput>>,
}

/// The radius of a 2-D isotropic Gaussian's 95 % circle over its σ a axis: √(2 ln 20).
pub const P95_OVER_SIGMA: f64 = 2.447_746_830_680_816;
/// The default gate probability of the gated merge (chosen on validation fields, README).
pub const DEFAULT_GATE_PROBABILITY: f64 = 0.9999;
/// The default localisation error of a SEP on the ground, σ a axis (about 3 px at 0.3 mm).
pub const DEFAULT_SEP_SIGMA_M: f64 = 0.001;

/// What [`build_landmarks`] does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuildOptions {
    pub method: MergeMethod,
    /// `paper`: SEPs of different frames closer than this are one plant.
    pub merge_radius_m: f64,
    /// `gated`: the probability of the Mahalanobis gate.
    pub gate_probability: f64,
    /// `gated`: the 95 % position error of poses without a covariance (the GNSS's stated
    /// error), taken as an isotropic Gaussian.
    pub assumed_error_p95_m: f64,
    /// `gated`: the SEP's own localisation error on the ground, σ a axis.
    pub sep_sigma_m: f64,
    /// SEPs with a score below this are left out (SEPs without a score are kept).
    pub min_score: Option<f64>,
}

impl Default for BuildOptions {
    fn default() -> Self {
        Self {
            method: MergeMethod::Gated,
            merge_radius_m: 0.0079,
            gate_probability: DEFAULT_GATE_PROBABILITY,
            assumed_error_p95_m: 0.0079,
            sep_sigma_m: DEFAULT_SEP_SIGMA_M,
            min_score: None,
        }
    }
}

impl BuildOptions {
    /// The settings a map built with these options records.
    pub fn settings(&self, poses_with_covariance: usize) -> MergeSettings {
        let gated = self.method == MergeMethod::Gated;
        MergeSettings {
            method: self.method,
            gate_probability: gated.then_some(self.gate_probability),
            gate_chi2: gated.then(|| chi2_2dof(self.gate_probability)),
            assumed_error_p95_m: gated.then_some(self.assumed_error_p95_m),
            sep_sigma_m: gated.then_some(self.sep_sigma_m),
            poses_with_covariance,
        }
    }

    /// The covariance of the ground point `ground` of a SEP seen from `pose`: the pose's position
    /// covariance (or the assumed error), its heading's variance through the lever arm from the
    /// pose to the point, and the SEP's own error.
    fn observation_covariance(&self, pose: &FramePose, ground: [f64; 2]) -> Sym2 {
        let assumed = (self.assumed_error_p95_m / P95_OVER_SIGMA).powi(2);
        let position = pose.covariance_m2.unwrap_or([assumed, 0.0, assumed]);
        // d(ground)/d(yaw) is the lever arm turned by 90°: (−oy, ox).
        let (ox, oy) = (ground[0] - pose.x_m, ground[1] - pose.y_m);
        let yaw = pose.yaw_variance_rad2.unwrap_or(0.0);
        let heading = [yaw * oy * oy, -yaw * ox * oy, yaw * ox * ox];
        let sep = self.sep_sigma_m * self.sep_sigma_m;
        add(add(position, heading), [sep, 0.0, sep])
    }
}

/// Georeferences every SEP of every frame with a pose and merges them (see
/// [`super::merge`]). Frames are taken in name order whatever their order in `frames`, so the
/// result does not depend on it. A landmark's position is the mean of its certain SEPs' ground
/// points (of all of them if none is certain), summed in (frame, index) order, weighted by their
/// information (inverse covariance) with the gated merge; landmarks are numbered in order of x,
/// then y. Also returns the frame counts and the settings the map records.
///
/// The frames are taken by value: each SEP moves into its landmark, and the memory of what has
/// moved is given back as the landmarks are made, so a frame of 100,000 SEPs is not held twice.
pub fn build_landmarks(
    mut frames: Vec<FrameInput>,
    camera: &Camera,
    options: &BuildOptions,
) -> (Vec<Landmark>, FrameCounts, MergeSettings) {
    frames.sort_by(|a, b| a.name.cmp(&b.name));
    let mut counts = FrameCounts {
        total: frames.len(),
        ..FrameCounts::default()
    };
    let sep_count: usize = frames
        .iter()
        .filter(|f| f.pose.is_some())
        .filter_map(|f| f.seps.as_ref().map(Vec::len))
        .sum();
    let mut observations = Vec::with_capacity(sep_count);
    let mut placed: Vec<Placed> = Vec::with_capacity(sep_count);
    let mut with_covariance = 0;
    let mut posed: Vec<Posed> = Vec::new();
    for (rank, frame) in frames.into_iter().enumerate() {
        let FrameInput {
            name,
            pose,
            size,
            seps,
        } = frame;
        let Some(pose) = pose else {
            counts.without_pose += 1;
            counts.without_pose_names.push(name);
            continue;
        };
        let Some(seps) = seps else {
            counts.without_seps += 1;
            continue;
        };
        counts.used += 1;
        with_covariance += usize::from(pose.covariance_m2.is_some());
        let name: Arc<str> = Arc::from(name);
        posed.push(Posed {
            name: Arc::clone(&name),
            pose,
            size,
        });
        for (index, sep) in seps.into_iter().enumerate() {
            if let (Some(min), Some(score)) = (options.min_score, sep.score)
                && score < min
            {
                continue;
            }
            let [x_m, y_m] = ground_from_image(&pose, camera, sep.u_px, sep.v_px);
            let cov_m2 = options.observation_covariance(&pose, [x_m, y_m]);
            observations.push(Observation {
                frame: rank as u32,
                index: index as u32,
                x_m,
                y_m,
                cov_m2,
            });
            placed.push(Placed {
                source: SourceSep {
                    frame: Arc::clone(&name),
                    index,
                    u_px: sep.u_px,
                    v_px: sep.v_px,
                    x_m,
                    y_m,
                    score: sep.score,
                    plant_id: sep.plant_id,
                    uncertain: sep.uncertain,
                },
                class: sep.class,
                cov_m2,
            });
        }
    }
    let gated = options.method == MergeMethod::Gated;
    let clusters = if gated {
        merge_gated(&observations, chi2_2dof(options.gate_probability))
    } else {
        merge_observations(&observations, options.merge_radius_m)
    };
    drop(observations);
    let mut landmarks = landmarks_of(clusters, placed, gated);
    count_visible(&mut landmarks, &posed, camera);
    landmarks.sort_by(|a, b| a.x_m.total_cmp(&b.x_m).then(a.y_m.total_cmp(&b.y_m)));
    for (k, landmark) in landmarks.iter_mut().enumerate() {
        landmark.id = k as u64 + 1;
    }
    (landmarks, counts, options.settings(with_covariance))
}

/// A frame with a pose, as the footprint count needs it.
struct Posed {
    name: Arc<str>,
    pose: FramePose,
    size: Option<(u32, u32)>,
}

/// A georeferenced SEP: its source entry (frame, index, pixel and ground point), its class and
/// its ground point's covariance.
struct Placed {
    source: SourceSep,
    class: Option<Arc<str>>,
    cov_m2: Sym2,
}

/// The landmarks of `clusters` (indices into `placed`), in their order. The placed SEPs are first
/// put in cluster order in place, then each cluster is taken off the end of the vector and moved
/// into its landmark, and the vector's memory is given back as it shrinks: the SEPs are never
/// held twice. An index in no cluster (or repeated) gives no landmark.
fn landmarks_of(clusters: Vec<Vec<usize>>, mut placed: Vec<Placed>, gated: bool) -> Vec<Landmark> {
    let n = placed.len();
    // Where each placed SEP goes: clusters first, in order, then those in none.
    let mut target = vec![usize::MAX; n];
    let mut next = 0;
    let mut sizes = Vec::with_capacity(clusters.len());
    for members in &clusters {
        let mut size = 0;
        for &i in members {
            if let Some(t) = target.get_mut(i)
                && *t == usize::MAX
            {
                *t = next;
                next += 1;
                size += 1;
            }
        }
        sizes.push(size);
    }
    drop(clusters);
    for t in target.iter_mut().filter(|t| **t == usize::MAX) {
        *t = next;
        next += 1;
    }
    // Applies the permutation by following its cycles: each swap puts one SEP in its place.
    for i in 0..n {
        while let Some(&t) = target.get(i)
            && t != i
        {
            placed.swap(i, t);
            target.swap(i, t);
        }
    }
    drop(target);
    placed.truncate(sizes.iter().sum());
    let mut landmarks: Vec<Landmark> = Vec::with_capacity(sizes.len());
    while let Some(size) = sizes.pop() {
        let members: Vec<Placed> = placed.drain(placed.len().saturating_sub(size)..).collect();
        if placed.capacity() > 2 * placed.len() + 4096 {
            placed.shrink_to_fit();
        }
        landmarks.extend(landmark_of(members, gated));
    }
    // Back to cluster order, which the sort by position keeps for ties.
    landmarks.reverse();
    landmarks
}

/// The information-weighted mean of `placed` and its covariance, or `None` where a covariance
/// is not positive definite.
fn weighted_mean(placed: &[&Placed]) -> Option<([f64; 2], Sym2)> {
    let mut fused = Information::default();
    for p in placed {
        fused = fused.add(Information::of([p.source.x_m, p.source.y_m], p.cov_m2)?);
    }
    fused.estimate()
}

fn landmark_of(members: Vec<Placed>, gated: bool) -> Option<Landmark> {
    if members.is_empty() {
        return None;
    }
    let uncertain = members.iter().all(|p| p.source.uncertain);
    let placed: Vec<&Placed> = members
        .iter()
        .filter(|p| uncertain || !p.source.uncertain)
        .collect();
    let n = placed.len().max(1) as f64;
    let mean = [
        placed.iter().map(|p| p.source.x_m).sum::<f64>() / n,
        placed.iter().map(|p| p.source.y_m).sum::<f64>() / n,
    ];
    let (position, covariance_m2) = match gated.then(|| weighted_mean(&placed)).flatten() {
        Some((position, covariance)) => (position, Some(covariance)),
        None => (mean, None),
    };
    let [x_m, y_m] = position;
    let spread_mm = (placed.len() > 1).then(|| {
        let ss: f64 = placed
            .iter()
            .map(|p| (p.source.x_m - x_m).powi(2) + (p.source.y_m - y_m).powi(2))
            .sum();
        (ss / n).sqrt() * 1e3
    });
    let observations = placed.len();
    let mut classes: BTreeMap<&Arc<str>, usize> = BTreeMap::new();
    for p in &members {
        if let Some(class) = &p.class
            && (uncertain || !p.source.uncertain)
        {
            *classes.entry(class).or_insert(0) += 1;
        }
    }
    // Most frequent; BTreeMap order makes the first name win ties.
    let class = classes
        .iter()
        .fold(
            None::<(&Arc<str>, usize)>,
            |best, (&name, &count)| match best {
                Some((_, c)) if c >= count => best,
                _ => Some((name, count)),
            },
        )
        .map(|(name, _)| Arc::clone(name));
    let scores: Vec<f64> = members.iter().filter_map(|p| p.source.score).collect();
    let mean_score = (!scores.is_empty()).then(|| scores.iter().sum::<f64>() / scores.len() as f64);
    let mut frames: Vec<&str> = members.iter().map(|p| &*p.source.frame).collect();
    frames.dedup();
    let frames_seen = frames.len();
    Some(Landmark {
        id: 0,
        x_m,
        y_m,
        class,
        uncertain,
        frames_seen,
        frames_visible: frames_seen,
        mean_score,
        observations,
        spread_mm,
        covariance_m2,
        sources: members.into_iter().map(|p| p.source).collect(),
    })
}

/// Counts, for each landmark, the frames whose footprint holds it, through an R-tree of the
/// frames' centres queried once per landmark (a tree of the frames, not of the landmarks: a
/// frame of 100,000 SEPs gives as many landmarks, and few frames).
fn count_visible(landmarks: &mut [Landmark], posed: &[Posed], camera: &Camera) {
    // Each frame with a size, with its footprint's radius.
    let centres: Vec<_> = posed
        .iter()
        .filter(|f| f.pose.x_m.is_finite() && f.pose.y_m.is_finite())
        .filter_map(|f| {
            let (w, h) = f.size?;
            let r = footprint_radius_m(camera, w, h);
            Some(GeomWithData::new([f.pose.x_m, f.pose.y_m], (f, w, h, r)))
        })
        .collect();
    let r_max = centres.iter().map(|c| c.data.3).fold(0.0, f64::max);
    let tree = RTree::bulk_load(centres);
    for l in landmarks.iter_mut() {
        let at = [l.x_m, l.y_m];
        let mut visible = 0;
        for near in tree.locate_within_distance(at, r_max * r_max) {
            let (frame, w, h, r) = near.data;
            if near.distance_2(&at) > r * r {
                continue;
            }
            let saw = l.sources.iter().any(|s| s.frame == frame.name);
            if saw || frame_sees(&frame.pose, camera, w, h, at) {
                visible += 1;
            }
        }
        // Frames without a size count only where they saw it.
        l.frames_visible = visible.max(l.frames_seen);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::dataset::Extra;

    fn camera() -> Camera {
        Camera {
            height_m: 0.9,
            fx_px: 3000.0,
            fy_px: 3000.0,
            cx_px: 50.0,
            cy_px: 50.0,
            extra: Extra::new(),
        }
    }

    fn sep(u: f64, v: f64, score: f64) -> SepInput {
        SepInput {
            u_px: u,
            v_px: v,
            score: Some(score),
            class: Some(Arc::from("sugar_beet")),
            plant_id: None,
            uncertain: false,
        }
    }

    fn frame(name: &str, x_m: f64, seps: Vec<SepInput>) -> FrameInput {
        FrameInput {
            name: name.into(),
            pose: Some(FramePose::new(x_m, 0.0, 0.0)),
            size: Some((100, 100)),
            seps: Some(seps),
        }
    }

    #[test]
    fn two_frames_one_plant_and_a_frame_without_pose() {
        // 0.3 mm/px; frames 100 px = 30 mm wide, 15 mm apart. A plant at x = 20 mm.
        let frames = vec![
            frame("b", 0.015, vec![sep(33.0, 50.0, 0.8)]), // 0.015 + (33−50)·0.0003 = 0.0099
            frame("a", 0.0, vec![sep(83.0, 50.0, 0.6), sep(10.0, 10.0, 0.1)]),
            FrameInput {
                pose: None,
                ..frame("c", 0.03, vec![sep(1.0, 1.0, 1.0)])
            },
        ];
        for method in [MergeMethod::Gated, MergeMethod::Paper] {
            let options = BuildOptions {
                method,
                min_score: Some(0.5),
                ..BuildOptions::default()
            };
            two_frames_one_plant(&frames, &options);
        }
    }

    fn two_frames_one_plant(frames: &[FrameInput], options: &BuildOptions) {
        let (landmarks, counts, settings) = build_landmarks(frames.to_vec(), &camera(), options);
        assert_eq!(settings.method, options.method);
        assert_eq!(settings.poses_with_covariance, 0);
        assert_eq!(counts.total, 3);
        assert_eq!(counts.used, 2);
        assert_eq!(counts.without_pose_names, vec!["c".to_owned()]);
        assert_eq!(landmarks.len(), 1, "{landmarks:?}");
        let l = &landmarks[0];
        assert!((l.x_m - 0.0099).abs() < 1e-12 && l.y_m.abs() < 1e-12);
        assert_eq!((l.frames_seen, l.frames_visible), (2, 2));
        assert!((l.mean_score.unwrap() - 0.7).abs() < 1e-12);
        assert_eq!(l.class.as_deref(), Some("sugar_beet"));
        assert_eq!(&*l.sources[0].frame, "a");
        assert_eq!((l.observations, l.spread_mm), (2, Some(0.0)));
        assert_eq!(
            l.covariance_m2.is_some(),
            options.method == MergeMethod::Gated
        );
        // Frame order does not matter.
        let mut reversed = frames.to_vec();
        reversed.reverse();
        assert_eq!(build_landmarks(reversed, &camera(), options).0, landmarks);
    }

    #[test]
    fn the_gate_reads_the_poses_covariances() {
        // One plant seen by two frames 12 mm apart on the ground (pose errors): beyond the
        // paper's radius; within the gate of the assumed 7.9 mm error; not within the gate of
        // poses that say they are good to 1 mm.
        let mut frames = vec![
            frame("a", 0.0, vec![sep(50.0, 50.0, 1.0)]),
            frame("b", 0.012, vec![sep(10.0, 50.0, 1.0)]), // 0.012 − 40 · 0.0003 = 0
        ];
        frames[1].pose = Some(FramePose::new(0.024, 0.0, 0.0)); // now 12 mm off
        let paper = BuildOptions {
            method: MergeMethod::Paper,
            ..BuildOptions::default()
        };
        let count = |frames: &[FrameInput], o: &BuildOptions| {
            build_landmarks(frames.to_vec(), &camera(), o).0.len()
        };
        assert_eq!(count(&frames, &paper), 2);
        assert_eq!(count(&frames, &BuildOptions::default()), 1);
        let (merged, _, _) = build_landmarks(frames.clone(), &camera(), &BuildOptions::default());
        let spread = merged[0].spread_mm.unwrap();
        assert!((spread - 6.0).abs() < 1e-9, "{spread}");
        for f in &mut frames {
            if let Some(p) = &mut f.pose {
                p.covariance_m2 = Some([1e-6, 0.0, 1e-6]);
            }
        }
        let (kept, _, settings) =
            build_landmarks(frames.clone(), &camera(), &BuildOptions::default());
        assert_eq!((kept.len(), settings.poses_with_covariance), (2, 2));
    }

    #[test]
    fn a_sep_s_covariance_adds_the_heading_s_lever_arm_and_its_own_error() {
        let options = BuildOptions {
            sep_sigma_m: 0.002,
            ..BuildOptions::default()
        };
        let mut pose = FramePose::new(1.0, 2.0, 0.3);
        pose.covariance_m2 = Some([4e-6, 1e-6, 9e-6]);
        pose.yaw_variance_rad2 = Some(1e-4);
        // 0.1 m ahead in x: a heading error moves it across, in y, by 0.1 m a radian.
        let c = options.observation_covariance(&pose, [1.1, 2.0]);
        let want = [4e-6 + 4e-6, 1e-6, 9e-6 + 1e-4 * 0.01 + 4e-6];
        assert!(
            c.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-15),
            "{c:?}"
        );
        // 0.1 m to the side in y: moved in x.
        let c = options.observation_covariance(&pose, [1.0, 2.1]);
        let want = [4e-6 + 1e-4 * 0.01 + 4e-6, 1e-6, 9e-6 + 4e-6];
        assert!(
            c.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-15),
            "{c:?}"
        );
        // Without a covariance: the assumed 95 % error as an isotropic Gaussian.
        let c = options.observation_covariance(&FramePose::new(0.0, 0.0, 0.0), [0.0, 0.0]);
        let var = (0.0079 / P95_OVER_SIGMA).powi(2) + 4e-6;
        assert!((c[0] - var).abs() < 1e-15 && c[1] == 0.0 && (c[2] - var).abs() < 1e-15);
    }

    #[test]
    fn uncertain_only_where_every_sep_is() {
        let mut u = sep(50.0, 50.0, 1.0);
        u.uncertain = true;
        let frames = vec![
            frame("a", 0.0, vec![u.clone(), sep(10.0, 50.0, 1.0)]),
            frame("b", 0.0, vec![sep(50.0, 50.0, 1.0)]),
            frame("c", 1.0, vec![u]),
        ];
        let (landmarks, _, _) =
            build_landmarks(frames.clone(), &camera(), &BuildOptions::default());
        let flags: Vec<bool> = landmarks.iter().map(|l| l.uncertain).collect();
        assert_eq!(flags, vec![false, false, true]);
    }
}
