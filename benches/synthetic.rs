//! Rendering speed of the synthetic field generator: one full 1296×966 frame on one thread.

#![allow(clippy::expect_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use stemmark::synthetic::{SynthConfig, render_frame};

fn render(c: &mut Criterion) {
    let config = SynthConfig::default();
    let mut group = c.benchmark_group("synthetic");
    group.sample_size(10);
    for sequence in ["A-W4", "D-W8"] {
        group.bench_function(format!("render_frame {sequence} 1296x966"), |b| {
            b.iter(|| render_frame(&config, sequence, 3).expect("render"));
        });
    }
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
