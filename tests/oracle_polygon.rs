//! Holds the polygon SEP (DESIGN §4.1) to the oracle cases computed with shapely.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use stemmark::geometry::polygon_sep_of;

#[test]
fn polygon_oracle_cases() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/oracle/polygon");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let case: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let vertices: Vec<[f64; 2]> = serde_json::from_value(case["vertices"].clone()).unwrap();
        let valid = case["valid"].as_bool().unwrap();
        let result = polygon_sep_of(&vertices);
        assert_eq!(result.is_ok(), valid, "{}: {result:?}", path.display());
        if let Ok(sep) = result {
            let centroid: [f64; 2] = serde_json::from_value(case["centroid"].clone()).unwrap();
            let area = case["area"].as_f64().unwrap();
            assert!(
                (sep.centroid.x - centroid[0]).abs() < 1e-6,
                "{}",
                path.display()
            );
            assert!(
                (sep.centroid.y - centroid[1]).abs() < 1e-6,
                "{}",
                path.display()
            );
            assert!((sep.area_px2 - area).abs() < 1e-6, "{}", path.display());
        }
        count += 1;
    }
    assert!(count >= 7);
}

mod properties {
    use proptest::prelude::*;
    use stemmark::geometry::{Point, polygon_sep};

    /// A star-shaped polygon around `centre`: vertices at increasing angles, so it is simple.
    fn star(centre: Point, polar: &[(f64, f64)]) -> Vec<Point> {
        let mut polar = polar.to_vec();
        polar.sort_by(|a, b| a.0.total_cmp(&b.0));
        polar
            .iter()
            .map(|&(angle, radius)| {
                Point::new(
                    centre.x + radius * angle.cos(),
                    centre.y + radius * angle.sin(),
                )
            })
            .collect()
    }

    /// Naive reference: fan of triangles from the star's centre, area-weighted triangle centroids.
    fn fan_centroid(centre: Point, ring: &[Point]) -> (f64, Point) {
        let (mut area, mut cx, mut cy) = (0.0, 0.0, 0.0);
        for i in 0..ring.len() {
            let a = ring[i];
            let b = ring[(i + 1) % ring.len()];
            let t =
                ((a.x - centre.x) * (b.y - centre.y) - (b.x - centre.x) * (a.y - centre.y)) / 2.0;
            area += t;
            cx += t * (centre.x + a.x + b.x) / 3.0;
            cy += t * (centre.y + a.y + b.y) / 3.0;
        }
        (area.abs(), Point::new(cx / area, cy / area))
    }

    proptest! {
        #[test]
        fn star_polygons_match_the_fan_reference(
            cx in 0.0..1296.0f64,
            cy in 0.0..966.0f64,
            // Distinct angle sectors keep consecutive angles apart, so the star stays simple.
            radii in proptest::collection::vec(5.0..80.0f64, 3..24),
            jitter in proptest::collection::vec(0.05..0.95f64, 24),
        ) {
            let n = radii.len();
            let sector = std::f64::consts::TAU / n as f64;
            let polar: Vec<(f64, f64)> = radii
                .iter()
                .enumerate()
                .map(|(i, &r)| ((i as f64 + jitter[i]) * sector, r))
                .collect();
            let centre = Point::new(cx, cy);
            let ring = star(centre, &polar);
            let sep = polygon_sep(&ring);
            let (area, centroid) = fan_centroid(centre, &ring);
            prop_assume!(area > 1.0);
            let sep = sep.unwrap();
            prop_assert!((sep.area_px2 - area).abs() <= 1e-9 * area.max(1.0));
            prop_assert!((sep.centroid.x - centroid.x).abs() < 1e-6);
            prop_assert!((sep.centroid.y - centroid.y).abs() < 1e-6);
        }
    }
}
