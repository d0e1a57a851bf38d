//! Inputs of the network benches and `examples/network_timing.rs`.

use stemmark::dataset::FrameImage;
use stemmark::export::StackedImage;
use stemmark::synthetic::{SynthConfig, render_frame};

/// A `side`×`side` network input with values spread over [0, 1] in every channel.
pub fn ramp(side: usize) -> StackedImage {
    StackedImage {
        width: side,
        height: side,
        pixels: (0..side * side)
            .map(|i| {
                let v = (i % 251) as f32 / 250.0;
                [v, 1.0 - v, 0.5 * v, 0.25 + 0.5 * v]
            })
            .collect(),
    }
}

/// A generated 1296×966 demo frame (A-W4, frame 3).
pub fn demo_frame() -> Option<FrameImage> {
    let frame = render_frame(&SynthConfig::default(), "A-W4", 3).ok()?;
    Some(FrameImage {
        width: frame.width,
        height: frame.height,
        bit_depth: frame.bit_depth,
        rgb: frame.rgb,
        nir: frame.nir,
        source_depth: [frame.bit_depth; 2],
    })
}
