//! Speed of what the annotation workbench recomputes while the user works: the ground-truth
//! overlay for a σ change (full and half resolution, across the slider's range), the shift
//! between two frames for copying, and applying an edit with its undo snapshot.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stemmark::annotate::{Edit, History, OverlayDistances, overlay_likelihood};
use stemmark::dataset::{DatasetMeta, FrameAnnotation, ImageSize, Plant};
use stemmark::geometry::Point;
use stemmark::registration::estimate_shift;
use stemmark::synthetic::{SynthConfig, render_frame};

const WIDTH: u32 = 1296;
const HEIGHT: u32 = 966;

/// A frame with `n` plants spread over it (seeded).
fn frame_with(n: usize) -> FrameAnnotation {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut ann = FrameAnnotation::new(ImageSize {
        width: WIDTH,
        height: HEIGHT,
    });
    ann.plants = (0..n as u64)
        .map(|id| {
            let sep = Point::new(
                rng.random_range(0.0..f64::from(WIDTH)),
                rng.random_range(0.0..f64::from(HEIGHT)),
            );
            Plant::point(id + 1, "sugar_beet", sep)
        })
        .collect();
    ann
}

fn overlay(c: &mut Criterion) {
    let mut group = c.benchmark_group("overlay");
    group
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    // 60 SEPs: a sugar-beet frame with weeds; 500: the pan/zoom load. σ in
    // full-resolution px: 2 and 34 (the default 17 px at the network's half resolution) and 60
    // and 120 (the slider's top, at network resolution 60 px is 120 px here).
    for plants in [60usize, 500] {
        let ann = frame_with(plants);
        for sigma_px in [2.0, 34.0, 60.0, 120.0] {
            for downsample in [1usize, 2] {
                let id = BenchmarkId::new(
                    format!("{plants} SEPs, 1/{downsample}"),
                    format!("sigma {sigma_px} px"),
                );
                group.bench_with_input(id, &sigma_px, |b, &sigma_px| {
                    b.iter(|| overlay_likelihood(black_box(&ann), sigma_px, downsample))
                });
            }
        }
        // The cached way: distances once per change of the SEPs, then one exp per pixel per σ.
        for downsample in [1usize, 2] {
            group.bench_function(format!("distances, {plants} SEPs, 1/{downsample}"), |b| {
                b.iter(|| OverlayDistances::new(black_box(&ann), downsample))
            });
        }
    }
    for downsample in [1usize, 2] {
        let distances = OverlayDistances::new(&frame_with(60), downsample);
        group.bench_function(
            format!("likelihood from distances, 1/{downsample}, any sigma"),
            |b| b.iter(|| distances.likelihood(black_box(34.0))),
        );
    }
    group.finish();
}

fn registration(c: &mut Criterion) {
    let config = SynthConfig {
        sequences: vec!["A-W4".into()],
        frames: 2,
        fields: Default::default(),
        ..SynthConfig::default()
    };
    let nir = |k| -> Vec<f32> {
        let frame = render_frame(&config, "A-W4", k).unwrap_or_else(|e| panic!("{e}"));
        frame.nir.iter().map(|&v| f32::from(v)).collect()
    };
    let (prev, next) = (nir(0), nir(1));
    let mut group = c.benchmark_group("registration");
    group.sample_size(20);
    group.bench_function("estimate_shift 1296x966, 1/4", |b| {
        b.iter(|| estimate_shift(black_box(&prev), black_box(&next), 1296, 966))
    });
    group.finish();
}

fn edit(c: &mut Criterion) {
    let meta = DatasetMeta::new("bench");
    let mut group = c.benchmark_group("edit");
    for plants in [60usize, 500] {
        let ann = frame_with(plants);
        let plant_id = ann.plants[plants / 2].id;
        group.bench_function(format!("move one of {plants} plants, with undo"), |b| {
            let mut ann = ann.clone();
            let mut history = History::new(200);
            let mut x = 10.0;
            b.iter(|| {
                x = if x > 1000.0 { 10.0 } else { x + 1.0 };
                let edit = Edit::MovePlant {
                    plant_id,
                    to: Point::new(x, 100.0),
                };
                history.apply(&mut ann, &meta, &edit)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, overlay, registration, edit);
criterion_main!(benches);
