//! Speed of landmark maps: georeferencing and merging a 300-frame sequence with 50 SEPs per
//! frame (the gated merge, the default, and the paper's) and a frame of 20,000 SEPs, and
//! comparing two maps of 20,000 landmarks each (seeded data). The frames are cloned outside the
//! timing: the builder takes them by value.

use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use stemmark::dataset::poses::FramePose;
use stemmark::landmarks::merge::MergeMethod;
use stemmark::landmarks::{
    BuildOptions, FrameInput, Landmark, SepInput, build_landmarks, compare_maps, image_from_ground,
};
use stemmark::synthetic::{SynthConfig, camera_for};

const FRAMES: usize = 300;
const SEPS: usize = 50;
const LANDMARKS: usize = 20_000;
const DENSE: usize = 20_000;

/// A row of plants every 8 mm or so along x (dense: each frame of 389 mm sees about 50), 300
/// frames at half-frame steps; each frame's SEPs are its plants seen with a noisy pose.
fn sequence(seed: u64) -> Vec<FrameInput> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let camera = camera_for(&SynthConfig::default());
    let step_m = 0.1944;
    let plants: Vec<[f64; 2]> = (0..(FRAMES as f64 * step_m / 0.0078) as usize + 60)
        .map(|k| [k as f64 * 0.0078 - 0.2, rng.random_range(-0.12..0.12)])
        .collect();
    let Ok(noise) = Normal::new(0.0, 0.003) else {
        unreachable!("a valid sigma")
    };
    (0..FRAMES)
        .map(|k| {
            let truth = FramePose::new(k as f64 * step_m, 0.0, 0.0);
            let recorded = FramePose::new(
                truth.x_m + noise.sample(&mut rng),
                truth.y_m + noise.sample(&mut rng),
                0.0,
            );
            let seps: Vec<SepInput> = plants
                .iter()
                .map(|&p| image_from_ground(&truth, &camera, p))
                .filter(|[u, v]| (0.0..1296.0).contains(u) && (0.0..966.0).contains(v))
                .take(SEPS)
                .map(|[u, v]| SepInput {
                    u_px: u,
                    v_px: v,
                    score: Some(0.8),
                    class: None,
                    plant_id: None,
                    uncertain: false,
                })
                .collect();
            FrameInput {
                name: format!("{k:06}"),
                pose: Some(recorded),
                size: Some((1296, 966)),
                seps: Some(seps),
            }
        })
        .collect()
}

/// One frame of 20,000 SEPs on a 1.6 mm grid (a frame annotated densely, or a model's noise)
/// beside a frame of 50: the gated merge must not walk a frame's own SEPs.
fn dense_frame() -> Vec<FrameInput> {
    let sep = |u_px: f64, v_px: f64| SepInput {
        u_px,
        v_px,
        score: Some(0.8),
        class: None,
        plant_id: None,
        uncertain: false,
    };
    let dense: Vec<SepInput> = (0..DENSE)
        .map(|k| sep((k % 160) as f64 * 8.0 + 4.0, (k / 160) as f64 * 7.5 + 4.0))
        .collect();
    let sparse: Vec<SepInput> = (0..SEPS)
        .map(|k| sep(k as f64 * 25.0 + 10.0, 480.0))
        .collect();
    [(0.0, dense), (0.1944, sparse)]
        .into_iter()
        .enumerate()
        .map(|(k, (x_m, seps))| FrameInput {
            name: format!("{k:06}"),
            pose: Some(FramePose::new(x_m, 0.0, 0.0)),
            size: Some((1296, 966)),
            seps: Some(seps),
        })
        .collect()
}

fn landmark(id: u64, x_m: f64, y_m: f64) -> Landmark {
    Landmark {
        id,
        x_m,
        y_m,
        class: None,
        uncertain: false,
        frames_seen: 2,
        frames_visible: 2,
        mean_score: None,
        observations: 0,
        spread_mm: None,
        covariance_m2: None,
        sources: Vec::new(),
    }
}

/// 20,000 plants over a 10 m × 2 m strip (one per 10 cm², nearest neighbours ~ 100 mm), and
/// the same seen again with 10 mm of error, 5 % missing and 5 % extra.
fn maps(seed: u64) -> (Vec<Landmark>, Vec<Landmark>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let Ok(noise) = Normal::new(0.0, 0.01) else {
        unreachable!("a valid sigma")
    };
    let a: Vec<Landmark> = (0..LANDMARKS)
        .map(|k| {
            landmark(
                k as u64 + 1,
                rng.random_range(0.0..100.0),
                rng.random_range(0.0..2.0),
            )
        })
        .collect();
    let mut b = Vec::with_capacity(LANDMARKS);
    for l in &a {
        if rng.random_bool(0.05) {
            b.push(landmark(
                0,
                rng.random_range(0.0..100.0),
                rng.random_range(0.0..2.0),
            ));
        } else {
            b.push(landmark(
                0,
                l.x_m + noise.sample(&mut rng),
                l.y_m + noise.sample(&mut rng),
            ));
        }
    }
    for (k, l) in b.iter_mut().enumerate() {
        l.id = k as u64 + 1;
    }
    (a, b)
}

fn bench(c: &mut Criterion) {
    let frames = sequence(1);
    let camera = camera_for(&SynthConfig::default());
    let options = BuildOptions::default();
    let n: usize = frames
        .iter()
        .map(|f| f.seps.as_ref().map_or(0, Vec::len))
        .sum();
    assert!(n >= FRAMES * SEPS * 9 / 10, "{n} SEPs");
    c.bench_function("georeference and merge 300 frames x 50 SEPs", |b| {
        b.iter_batched(
            || frames.clone(),
            |f| build_landmarks(black_box(f), &camera, &options),
            BatchSize::LargeInput,
        )
    });
    let paper = BuildOptions {
        method: MergeMethod::Paper,
        ..options
    };
    c.bench_function(
        "georeference and merge 300 frames x 50 SEPs, the paper's merge",
        |b| {
            b.iter_batched(
                || frames.clone(),
                |f| build_landmarks(black_box(f), &camera, &paper),
                BatchSize::LargeInput,
            )
        },
    );
    let dense = dense_frame();
    c.bench_function("georeference and merge a frame of 20000 SEPs", |b| {
        b.iter_batched(
            || dense.clone(),
            |f| build_landmarks(black_box(f), &camera, &options),
            BatchSize::LargeInput,
        )
    });
    let (a, b_map) = maps(2);
    c.bench_function("compare two maps of 20000 landmarks", |b| {
        b.iter(|| compare_maps(black_box(&a), black_box(&b_map), 0.07))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
