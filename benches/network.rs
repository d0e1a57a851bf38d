//! Speed of the built-in network (issue: the built-in network): one 4×512×512 input, and a
//! whole 1296×966 frame from decoded pixels to SEPs (downsampling, padding, inference, cropping,
//! extraction), on tract with all cores.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use stemmark::network::Network;

#[path = "support/network_input.rs"]
mod network_input;

fn network(c: &mut Criterion) {
    let Ok(network) = Network::builtin() else {
        eprintln!("the built-in model does not load");
        return;
    };
    let mut group = c.benchmark_group("network");
    group.measurement_time(Duration::from_secs(10));
    group.sample_size(20);

    let input = network_input::ramp(512);
    group.bench_function("infer 4x512x512", |b| {
        b.iter(|| black_box(network.infer(black_box(&input))))
    });

    let Some(image) = network_input::demo_frame() else {
        eprintln!("cannot render a synthetic frame");
        return;
    };
    group.bench_function("frame 1296x966 to SEPs", |b| {
        b.iter(|| black_box(network.predict_frame(black_box(&image))))
    });
    group.finish();
}

criterion_group!(benches, network);
criterion_main!(benches);
