//! A landmark map: its on-disk form (versioned) and how it is built from the SEPs of a sequence.

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::georef::{footprint_radius_m, frame_sees, ground_from_image};
use super::merge::{Observation, merge_observations};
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
    pub frame: String,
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
    pub class: Option<String>,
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
    /// SEPs of different frames closer than this were merged.
    pub merge_radius_m: f64,
    /// SEPs scored below this were left out.
    #[serde(default)]
    pub min_score: Option<f64>,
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
            min_score: None,
            camera: None,
            frames: FrameCounts::default(),
            landmarks: Vec::new(),
        }
    }
}

/// One SEP of a frame, as the map builder takes it.
#[derive(Clone, Debug, PartialEq)]
pub struct SepInput {
    pub u_px: f64,
    pub v_px: f64,
    pub score: Option<f64>,
    pub class: Option<String>,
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

/// What [`build_landmarks`] does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuildOptions {
    pub merge_radius_m: f64,
    /// SEPs with a score below this are left out (SEPs without a score are kept).
    pub min_score: Option<f64>,
}

impl Default for BuildOptions {
    fn default() -> Self {
        Self {
            merge_radius_m: 0.0079,
            min_score: None,
        }
    }
}

/// Georeferences every SEP of every frame with a pose and merges them (see
/// [`super::merge`]). Frames are taken in name order whatever their order in `frames`, so the
/// result does not depend on it. A landmark's position is the mean of its certain SEPs' ground
/// points (of all of them if none is certain), summed in (frame, index) order; landmarks are
/// numbered in order of x, then y.
pub fn build_landmarks(
    frames: &[FrameInput],
    camera: &Camera,
    options: &BuildOptions,
) -> (Vec<Landmark>, FrameCounts) {
    let mut order: Vec<&FrameInput> = frames.iter().collect();
    order.sort_by(|a, b| a.name.cmp(&b.name));
    let mut counts = FrameCounts {
        total: frames.len(),
        ..FrameCounts::default()
    };
    let mut observations = Vec::new();
    let mut sources: Vec<(SourceSep, Option<String>)> = Vec::new();
    let mut posed: Vec<(u32, &FrameInput, FramePose)> = Vec::new();
    for (rank, frame) in order.iter().enumerate() {
        let Some(pose) = frame.pose else {
            counts.without_pose += 1;
            counts.without_pose_names.push(frame.name.clone());
            continue;
        };
        let Some(seps) = &frame.seps else {
            counts.without_seps += 1;
            continue;
        };
        counts.used += 1;
        let rank = rank as u32;
        posed.push((rank, frame, pose));
        for (index, sep) in seps.iter().enumerate() {
            if let (Some(min), Some(score)) = (options.min_score, sep.score)
                && score < min
            {
                continue;
            }
            let [x_m, y_m] = ground_from_image(&pose, camera, sep.u_px, sep.v_px);
            observations.push(Observation {
                frame: rank,
                index: index as u32,
                x_m,
                y_m,
            });
            sources.push((
                SourceSep {
                    frame: frame.name.clone(),
                    index,
                    u_px: sep.u_px,
                    v_px: sep.v_px,
                    x_m,
                    y_m,
                    score: sep.score,
                    plant_id: sep.plant_id,
                    uncertain: sep.uncertain,
                },
                sep.class.clone(),
            ));
        }
    }
    let clusters = merge_observations(&observations, options.merge_radius_m);
    let mut landmarks: Vec<Landmark> = clusters
        .iter()
        .filter_map(|members| landmark_of(members, &sources))
        .collect();
    count_visible(&mut landmarks, &posed, camera);
    landmarks.sort_by(|a, b| a.x_m.total_cmp(&b.x_m).then(a.y_m.total_cmp(&b.y_m)));
    for (k, landmark) in landmarks.iter_mut().enumerate() {
        landmark.id = k as u64 + 1;
    }
    (landmarks, counts)
}

fn landmark_of(members: &[usize], sources: &[(SourceSep, Option<String>)]) -> Option<Landmark> {
    let members: Vec<&(SourceSep, Option<String>)> =
        members.iter().filter_map(|&i| sources.get(i)).collect();
    if members.is_empty() {
        return None;
    }
    let uncertain = members.iter().all(|(s, _)| s.uncertain);
    let placed: Vec<&SourceSep> = members
        .iter()
        .map(|(s, _)| s)
        .filter(|s| uncertain || !s.uncertain)
        .collect();
    let n = placed.len().max(1) as f64;
    let x_m = placed.iter().map(|s| s.x_m).sum::<f64>() / n;
    let y_m = placed.iter().map(|s| s.y_m).sum::<f64>() / n;
    let mut classes: BTreeMap<&str, usize> = BTreeMap::new();
    for (s, class) in &members {
        if let Some(class) = class
            && (uncertain || !s.uncertain)
        {
            *classes.entry(class.as_str()).or_insert(0) += 1;
        }
    }
    // Most frequent; BTreeMap order makes the first name win ties.
    let class = classes
        .iter()
        .fold(None::<(&str, usize)>, |best, (&name, &count)| match best {
            Some((_, c)) if c >= count => best,
            _ => Some((name, count)),
        })
        .map(|(name, _)| name.to_owned());
    let scores: Vec<f64> = members.iter().filter_map(|(s, _)| s.score).collect();
    let mean_score = (!scores.is_empty()).then(|| scores.iter().sum::<f64>() / scores.len() as f64);
    let mut frames: Vec<&str> = members.iter().map(|(s, _)| s.frame.as_str()).collect();
    frames.dedup();
    Some(Landmark {
        id: 0,
        x_m,
        y_m,
        class,
        uncertain,
        frames_seen: frames.len(),
        frames_visible: frames.len(),
        mean_score,
        sources: members.iter().map(|(s, _)| s.clone()).collect(),
    })
}

/// Counts, for each landmark, the frames whose footprint holds it, through an R-tree of the
/// landmarks queried once per frame.
fn count_visible(
    landmarks: &mut [Landmark],
    posed: &[(u32, &FrameInput, FramePose)],
    camera: &Camera,
) {
    let tree = super::compare::tree_of(landmarks.iter());
    let mut visible = vec![0usize; landmarks.len()];
    for (_, frame, pose) in posed {
        let Some((w, h)) = frame.size else { continue };
        let r = footprint_radius_m(camera, w, h);
        for near in tree.locate_within_distance([pose.x_m, pose.y_m], r * r) {
            let i = near.data;
            let Some(l) = landmarks.get(i) else { continue };
            let saw = l.sources.iter().any(|s| s.frame == frame.name);
            if (saw || frame_sees(pose, camera, w, h, [l.x_m, l.y_m]))
                && let Some(v) = visible.get_mut(i)
            {
                *v += 1;
            }
        }
    }
    for (l, v) in landmarks.iter_mut().zip(visible) {
        // Frames without a size count only where they saw it.
        l.frames_visible = v.max(l.frames_seen);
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
            class: Some("sugar_beet".into()),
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
        let options = BuildOptions {
            merge_radius_m: 0.0079,
            min_score: Some(0.5),
        };
        let (landmarks, counts) = build_landmarks(&frames, &camera(), &options);
        assert_eq!(counts.total, 3);
        assert_eq!(counts.used, 2);
        assert_eq!(counts.without_pose_names, vec!["c".to_owned()]);
        assert_eq!(landmarks.len(), 1, "{landmarks:?}");
        let l = &landmarks[0];
        assert!((l.x_m - 0.0099).abs() < 1e-12 && l.y_m.abs() < 1e-12);
        assert_eq!((l.frames_seen, l.frames_visible), (2, 2));
        assert!((l.mean_score.unwrap() - 0.7).abs() < 1e-12);
        assert_eq!(l.class.as_deref(), Some("sugar_beet"));
        assert_eq!(l.sources[0].frame, "a");
        // Frame order does not matter.
        let mut reversed = frames.clone();
        reversed.reverse();
        assert_eq!(build_landmarks(&reversed, &camera(), &options).0, landmarks);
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
        let (landmarks, _) = build_landmarks(&frames, &camera(), &BuildOptions::default());
        let flags: Vec<bool> = landmarks.iter().map(|l| l.uncertain).collect();
        assert_eq!(flags, vec![false, false, true]);
    }
}
