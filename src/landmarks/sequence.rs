//! A sequence's SEPs as the map builder takes them, the map of a sequence, and a frame's ground
//! footprint: the pieces `stemmark landmarks` and the workbench's map view share.

use std::sync::Arc;

use super::georef::ground_from_image;
use super::map::{
    BuildOptions, CoordinateFrame, FrameInput, LandmarkMap, MAP_FORMAT, MAP_SCHEMA_VERSION,
    MapSource, SepInput, build_landmarks,
};
use crate::dataset::poses::FramePose;
use crate::dataset::{Camera, Dataset, FrameAnnotation, ScoredSep, Sequence};

/// The annotated SEPs of a frame, in file order, with their class (one shared name per class),
/// plant id and uncertainty.
pub fn seps_of_annotation(annotation: &FrameAnnotation) -> Vec<SepInput> {
    let mut classes: Vec<Arc<str>> = Vec::new();
    annotation
        .plants
        .iter()
        .map(|p| {
            let class = match classes.iter().find(|c| ***c == *p.class) {
                Some(c) => Arc::clone(c),
                None => {
                    let c: Arc<str> = Arc::from(p.class.as_str());
                    classes.push(Arc::clone(&c));
                    c
                }
            };
            SepInput {
                u_px: p.sep[0],
                v_px: p.sep[1],
                score: None,
                class: Some(class),
                plant_id: Some(p.id),
                uncertain: p.uncertain,
            }
        })
        .collect()
}

/// Predicted SEPs of a frame, in file order, with their score.
pub fn seps_of_predictions(seps: &[ScoredSep]) -> Vec<SepInput> {
    seps.iter()
        .map(|s| SepInput {
            u_px: s.x,
            v_px: s.y,
            score: Some(s.score),
            class: None,
            plant_id: None,
            uncertain: false,
        })
        .collect()
}

/// Builds the map of `sequence` of `dataset` from `frames` ([`build_landmarks`]) and names it:
/// its coordinate frame (the sequence's field), dataset, sequence, source and options.
pub fn sequence_map(
    dataset: &Dataset,
    sequence: &Sequence,
    camera: &Camera,
    frames: Vec<FrameInput>,
    options: &BuildOptions,
    source: MapSource,
) -> LandmarkMap {
    let (landmarks, counts, merge) = build_landmarks(frames, camera, options);
    LandmarkMap {
        format: MAP_FORMAT.to_owned(),
        schema_version: MAP_SCHEMA_VERSION,
        coordinate_frame: CoordinateFrame::of_field(sequence.meta.field.as_deref()),
        dataset: dataset.meta.name.clone(),
        sequence: sequence.meta.id.clone(),
        source,
        merge_radius_m: options.merge_radius_m,
        merge: Some(merge),
        min_score: options.min_score,
        min_score_from: None,
        camera: Some(camera.clone()),
        frames: counts,
        landmarks,
    }
}

/// The ground footprint of a frame of `width`×`height` pixels taken at `pose`: its four image
/// corners (0, 0), (w, 0), (w, h), (0, h) through [`ground_from_image`], in that order, metres.
pub fn footprint_m(pose: &FramePose, camera: &Camera, width: u32, height: u32) -> [[f64; 2]; 4] {
    let (w, h) = (f64::from(width), f64::from(height));
    [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)].map(|(u, v)| ground_from_image(pose, camera, u, v))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::dataset::Extra;
    use crate::landmarks::georef::image_from_ground;

    #[test]
    fn the_footprint_s_corners_go_back_to_the_image_corners() {
        let camera = Camera {
            height_m: 0.9,
            fx_px: 3000.0,
            fy_px: 3000.0,
            cx_px: 240.0,
            cy_px: 160.0,
            extra: Extra::new(),
        };
        let pose = FramePose::new(1.0, 2.0, 0.3);
        let corners = footprint_m(&pose, &camera, 480, 320);
        let back: Vec<[f64; 2]> = corners
            .iter()
            .map(|c| image_from_ground(&pose, &camera, *c))
            .collect();
        for (got, want) in back
            .iter()
            .zip([[0.0, 0.0], [480.0, 0.0], [480.0, 320.0], [0.0, 320.0]])
        {
            assert!((got[0] - want[0]).abs() < 1e-9 && (got[1] - want[1]).abs() < 1e-9);
        }
        // 480 px at 0.3 mm a pixel: the footprint's first edge is 144 mm long.
        let edge = (corners[1][0] - corners[0][0]).hypot(corners[1][1] - corners[0][1]);
        assert!((edge - 0.144).abs() < 1e-12, "{edge}");
    }
}
