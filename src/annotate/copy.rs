//! Proposals for a frame from the annotation of the previous one, moved by the estimated shift.

use serde_json::json;

use crate::dataset::{FrameAnnotation, ImageSize, Plant};
use crate::geometry::{Point, polygon_sep};
use crate::registration::Shift;

use super::edit::PROPOSAL_KEY;

/// The plants of `prev` moved by `shift` as proposals for a frame of `size`.
///
/// Each proposal keeps the class, the uncertain flag, the note and the unknown keys of its
/// source, and carries a [`PROPOSAL_KEY`] entry `{"from": "previous_frame", "source_plant_id": id}`
/// (its own `id` is the source's; [`super::Edit::AddPlants`] gives accepted ones new ids and drops
/// the marker). Contract:
/// - a point plant is kept when its moved SEP lies in the closed image rectangle
///   `[0, width] × [0, height]`;
/// - a polygon plant is moved vertex by vertex and its vertices are clamped to that rectangle
///   (the part of the emergence region still in view); it is kept when the clamped polygon is
///   valid (DESIGN §4.1) and its re-derived SEP lies in the image;
/// - order follows `prev`; a non-finite shift gives no proposals.
pub fn proposals_from_previous(
    prev: &FrameAnnotation,
    shift: Shift,
    size: ImageSize,
) -> Vec<Plant> {
    if !(shift.dx_px.is_finite() && shift.dy_px.is_finite()) {
        return Vec::new();
    }
    let (width, height) = (f64::from(size.width), f64::from(size.height));
    let inside = |p: Point| (0.0..=width).contains(&p.x) && (0.0..=height).contains(&p.y);
    let moved = |[x, y]: [f64; 2]| Point::new(x + shift.dx_px, y + shift.dy_px);
    prev.plants
        .iter()
        .filter_map(|plant| {
            let mut proposal = plant.clone();
            match &plant.polygon {
                None => {
                    let sep = moved(plant.sep);
                    if !inside(sep) {
                        return None;
                    }
                    proposal.sep = sep.into();
                }
                Some(polygon) => {
                    let ring: Vec<Point> = polygon
                        .iter()
                        .map(|&v| {
                            let p = moved(v);
                            Point::new(p.x.clamp(0.0, width), p.y.clamp(0.0, height))
                        })
                        .collect();
                    let sep = polygon_sep(&ring).ok()?.centroid;
                    if !inside(sep) {
                        return None;
                    }
                    proposal.sep = sep.into();
                    proposal.polygon = Some(ring.into_iter().map(<[f64; 2]>::from).collect());
                }
            }
            proposal.extra.insert(
                PROPOSAL_KEY.to_owned(),
                json!({"from": "previous_frame", "source_plant_id": plant.id}),
            );
            Some(proposal)
        })
        .collect()
}

/// Drops the proposals whose SEP lies within `radius_px` of a plant already in `current`, so
/// that copying twice, or onto a partly annotated frame, does not propose duplicates.
pub fn without_duplicates(
    proposals: Vec<Plant>,
    current: &FrameAnnotation,
    radius_px: f64,
) -> Vec<Plant> {
    let r2 = radius_px * radius_px;
    proposals
        .into_iter()
        .filter(|p| {
            current
                .plants
                .iter()
                .all(|q| p.sep_point().distance_squared(q.sep_point()) > r2)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::annotate::edit::is_proposal;

    fn shift(dx_px: f64, dy_px: f64) -> Shift {
        Shift {
            dx_px,
            dy_px,
            confidence: 100.0,
        }
    }

    const SIZE: ImageSize = ImageSize {
        width: 100,
        height: 50,
    };

    fn prev() -> FrameAnnotation {
        let mut ann = FrameAnnotation::new(SIZE);
        ann.plants
            .push(Plant::point(1, "sugar_beet", Point::new(10.0, 10.0)));
        ann.plants
            .push(Plant::point(2, "sugar_beet", Point::new(90.0, 10.0)));
        let mut grass = Plant::point(3, "grass_weed", Point::new(85.0, 25.0));
        grass.polygon = Some(vec![[80.0, 20.0], [90.0, 20.0], [90.0, 30.0], [80.0, 30.0]]);
        grass.uncertain = true;
        ann.plants.push(grass);
        ann
    }

    #[test]
    fn shifted_and_marked() {
        let proposals = proposals_from_previous(&prev(), shift(5.0, -2.5), SIZE);
        assert_eq!(proposals.len(), 3);
        assert_eq!(proposals[0].sep, [15.0, 7.5]);
        assert_eq!(proposals[1].sep, [95.0, 7.5]);
        assert_eq!(proposals[2].sep, [90.0, 22.5]);
        assert!(proposals[2].uncertain);
        assert!(proposals.iter().all(is_proposal));
        assert_eq!(
            proposals[1].extra[PROPOSAL_KEY]["source_plant_id"],
            json!(2)
        );
    }

    #[test]
    fn outside_dropped_and_polygons_clamped() {
        let proposals = proposals_from_previous(&prev(), shift(15.0, 0.0), SIZE);
        let ids: Vec<u64> = proposals.iter().map(|p| p.id).collect();
        assert_eq!(ids, vec![1, 3]);
        let grass = &proposals[1];
        assert_eq!(
            grass.polygon.as_deref(),
            Some(&[[95.0, 20.0], [100.0, 20.0], [100.0, 30.0], [95.0, 30.0]][..])
        );
        assert_eq!(grass.sep, [97.5, 25.0]);
        // Entirely out of view: clamped to a line, invalid, dropped.
        let proposals = proposals_from_previous(&prev(), shift(30.0, 0.0), SIZE);
        assert_eq!(proposals.len(), 1);
        assert!(proposals_from_previous(&prev(), shift(f64::NAN, 0.0), SIZE).is_empty());
    }

    #[test]
    fn duplicates_of_existing_plants_are_dropped() {
        let proposals = proposals_from_previous(&prev(), shift(1.0, 0.0), SIZE);
        let mut current = FrameAnnotation::new(SIZE);
        current
            .plants
            .push(Plant::point(1, "sugar_beet", Point::new(11.5, 10.0)));
        let kept = without_duplicates(proposals, &current, 3.0);
        assert_eq!(kept.len(), 2);
        assert!(kept.iter().all(|p| p.id != 1));
    }
}
