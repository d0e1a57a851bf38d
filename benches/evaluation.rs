//! Speed of the evaluation: 300 frames × 50 SEPs × 60 detections at 4 thresholds (seeded data),
//! and review mode's recomputation after a slider moves.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::hint::black_box;
use stemmark::dataset::model::ScoredSep;
use stemmark::evaluation::{
    FrameInput, Review, disagreement, evaluate, evaluate_thresholds, frame_errors,
};
use stemmark::geometry::Point;

const FRAMES: usize = 300;
const SEPS: usize = 50;
const DETECTIONS: usize = 60;

/// Frames of 1296×966 px; every tenth SEP uncertain; 45 detections scattered around SEPs
/// (σ = 6 px), 15 anywhere.
fn frames(seed: u64) -> Vec<FrameInput> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let Ok(noise) = Normal::new(0.0, 6.0) else {
        unreachable!("a valid sigma")
    };
    (0..FRAMES)
        .map(|_| {
            let seps: Vec<Point> = (0..SEPS)
                .map(|_| Point::new(rng.random_range(0.0..1296.0), rng.random_range(0.0..966.0)))
                .collect();
            let detections = (0..DETECTIONS)
                .map(|k| {
                    let (x, y) = if k < 45 {
                        let sep = seps[rng.random_range(0..SEPS)];
                        (
                            sep.x + noise.sample(&mut rng),
                            sep.y + noise.sample(&mut rng),
                        )
                    } else {
                        (rng.random_range(0.0..1296.0), rng.random_range(0.0..966.0))
                    };
                    ScoredSep {
                        x,
                        y,
                        score: rng.random_range(0.0..1.0),
                    }
                })
                .collect();
            let uncertain = seps.iter().skip(9).step_by(10).copied().collect();
            let gt = seps
                .iter()
                .enumerate()
                .filter(|(i, _)| i % 10 != 9)
                .map(|(_, p)| *p)
                .collect();
            FrameInput {
                gt,
                uncertain,
                detections,
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let data = frames(7);
    let thresholds = [12.0, 24.0, 36.0, 40.0];
    c.bench_function("evaluate_thresholds 300x50x60 at 4 thresholds", |b| {
        b.iter(|| evaluate_thresholds(black_box(&data), black_box(&thresholds)))
    });
    c.bench_function("evaluate 300x50x60 at 1 threshold", |b| {
        b.iter(|| evaluate(black_box(&data), black_box(40.0)))
    });
    // Review mode: ranking once when the annotations or predictions change, then what one move
    // of the distance or score slider recomputes (the outcomes at the cut-off, per-frame counts,
    // the curves at the three default thresholds and the chosen one). Target: 16 ms.
    c.bench_function("review rank 300x50x60", |b| {
        b.iter(|| Review::new(black_box(data.clone())))
    });
    let Ok(review) = Review::new(data.clone()) else {
        unreachable!("finite bench data")
    };
    c.bench_function("review slider move 300x50x60", |b| {
        b.iter(|| review.slide(black_box(40.0), black_box(0.3), black_box(&thresholds)))
    });
    // With a second predictions set compared: both slid, and per frame the errors only one
    // makes. B's detections are A's moved 3 px, every seventh left out. Target: 16 ms.
    let other: Vec<FrameInput> = data
        .iter()
        .map(|f| FrameInput {
            detections: f
                .detections
                .iter()
                .enumerate()
                .filter(|(i, _)| i % 7 != 3)
                .map(|(_, d)| ScoredSep { x: d.x + 3.0, ..*d })
                .collect(),
            ..f.clone()
        })
        .collect();
    let Ok(review_b) = Review::new(other) else {
        unreachable!("finite bench data")
    };
    c.bench_function("review slider move with a comparison 300x50x60", |b| {
        b.iter(|| {
            let a = review.slide(black_box(40.0), black_box(0.3), black_box(&thresholds))?;
            let b = review_b.slide(black_box(40.0), black_box(0.3), black_box(&thresholds))?;
            let ea = frame_errors(&a.evaluation, review.frames());
            let eb = frame_errors(&b.evaluation, review_b.frames());
            let d: Vec<_> = ea
                .iter()
                .zip(&eb)
                .map(|(x, y)| disagreement(x, y, 40.0))
                .collect();
            Ok::<_, stemmark::evaluation::EvaluationError>((a, b, d))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
