//! Speed of the built-in network (issue: the built-in network): one 4×512×512 input, and a
//! whole 1296×966 frame from decoded pixels to SEPs (downsampling, padding, inference, cropping,
//! extraction), on tract with all cores.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use stemmark::dataset::FrameImage;
use stemmark::export::StackedImage;
use stemmark::network::Network;
use stemmark::synthetic::{SynthConfig, render_frame};

fn network(c: &mut Criterion) {
    let Ok(network) = Network::builtin() else {
        eprintln!("the built-in model does not load");
        return;
    };
    let mut group = c.benchmark_group("network");
    group.measurement_time(Duration::from_secs(10));
    group.sample_size(20);

    let side = 512;
    let input = StackedImage {
        width: side,
        height: side,
        pixels: (0..side * side)
            .map(|i| {
                let v = (i % 251) as f32 / 250.0;
                [v, 1.0 - v, 0.5 * v, 0.25 + 0.5 * v]
            })
            .collect(),
    };
    group.bench_function("infer 4x512x512", |b| {
        b.iter(|| black_box(network.infer(black_box(&input))))
    });

    let Ok(frame) = render_frame(&SynthConfig::default(), "A-W4", 3) else {
        eprintln!("cannot render a synthetic frame");
        return;
    };
    let image = FrameImage {
        width: frame.width,
        height: frame.height,
        bit_depth: frame.bit_depth,
        rgb: frame.rgb,
        nir: frame.nir,
    };
    group.bench_function("frame 1296x966 to SEPs", |b| {
        b.iter(|| black_box(network.predict_frame(black_box(&image))))
    });
    group.finish();
}

criterion_group!(benches, network);
criterion_main!(benches);
