//! Speed of ground-truth rendering and SEP extraction (DESIGN §4.2, §4.3), and of the two ways of
//! labelling components that `detection` chose between.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use image::{GrayImage, Luma};
use imageproc::region_labelling::{Connectivity, connected_components};
use ndarray::Array2;
use stemmark::detection::{Detection, extract_seps, extract_seps_above, otsu_threshold};
use stemmark::geometry::Point;
use stemmark::ground_truth::render;

#[path = "support/inputs.rs"]
mod inputs;

/// The alternative to the fused labelling in `detection`: imageproc's two-pass labelling of a
/// mask image, then one more pass summing the moments per label.
fn imageproc_components(map: &Array2<f32>, threshold: f32) -> Vec<Detection> {
    let (h, w) = map.dim();
    let mask = GrayImage::from_fn(w as u32, h as u32, |x, y| {
        Luma([u8::from(map[[y as usize, x as usize]] > threshold)])
    });
    let labels = connected_components(&mask, Connectivity::Eight, Luma([0u8]));
    // (count, sum v, sum v·x, sum v·y) per label.
    let mut sums: Vec<(usize, f64, f64, f64)> = Vec::new();
    for ((&label, &v), index) in labels.as_raw().iter().zip(map.iter()).zip(0usize..) {
        if label == 0 {
            continue;
        }
        let label = label as usize;
        if sums.len() <= label {
            sums.resize(label + 1, (0, 0.0, 0.0, 0.0));
        }
        let v = f64::from(v);
        let s = &mut sums[label];
        s.0 += 1;
        s.1 += v;
        s.2 += v * ((index % w) as f64 + 0.5);
        s.3 += v * ((index / w) as f64 + 0.5);
    }
    sums.iter()
        .skip(1)
        .filter(|s| s.0 > 0)
        .map(|&(n, sv, sx, sy)| Detection {
            position: Point::new(sx / sv, sy / sv),
            score: sv / n as f64,
            area_px: n,
        })
        .collect()
}

fn ground_truth(c: &mut Criterion) {
    let seps = inputs::gt_seps();
    let mut group = c.benchmark_group("ground_truth");
    group.bench_function("render 1296x966, 50 SEPs, sigma 17", |b| {
        b.iter(|| {
            render(
                inputs::GT_WIDTH,
                inputs::GT_HEIGHT,
                black_box(&seps),
                inputs::GT_SIGMA_PX,
            )
        })
    });
    group.finish();
}

fn detection(c: &mut Criterion) {
    let map = inputs::likelihood_map();
    let values = map.as_slice().unwrap_or_else(|| panic!("standard layout"));
    let threshold = otsu_threshold(values).unwrap_or_else(|| panic!("a constant bench map"));
    let ours = extract_seps_above(map.view(), threshold).unwrap_or_else(|e| panic!("{e}"));
    let theirs = imageproc_components(&map, threshold as f32);
    assert_eq!(ours.len(), theirs.len(), "the two labellings disagree");

    let mut group = c.benchmark_group("detection");
    group.bench_function("extract_seps 648x483, 50 peaks", |b| {
        b.iter(|| extract_seps(black_box(map.view())))
    });
    group.bench_function("otsu_threshold 648x483", |b| {
        b.iter(|| otsu_threshold(black_box(values)))
    });
    group.bench_function("components: fused union-find", |b| {
        b.iter(|| extract_seps_above(black_box(map.view()), threshold))
    });
    group.bench_function("components: imageproc + moments pass", |b| {
        b.iter(|| imageproc_components(black_box(&map), threshold as f32))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = ground_truth, detection
}
criterion_main!(benches);
