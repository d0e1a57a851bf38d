//! Renders `assets/contact_sheet.png` (one field from week 4 to week 8: RGB, NIR and NDVI) and
//! prints the "real vs generated" statistics table for the README.
//!
//! `cargo run --release --example contact_sheet -- [OUTPUT.png] [FRAMES_FOR_STATISTICS]`

use std::path::PathBuf;

use image::{ImageEncoder, RgbImage, codecs::png};
use stemmark::synthetic::{
    RenderedFrame, SynthConfig, frame_statistics, median_statistics, render_frame,
    statistics_table_markdown,
};

/// Tiles are the frames downsampled by this factor (area average).
const DOWNSAMPLE: u32 = 4;
/// Gap between tiles, px.
const GAP: u32 = 6;
/// Tiles show the central part of each frame, full-resolution px (keeps the sheet under 1.5 MB).
const CROP: (u32, u32) = (1200, 900);

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(
        args.next()
            .unwrap_or_else(|| "assets/contact_sheet.png".into()),
    );
    let stats_frames: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(20);

    // One field seen in four runs (the demo's weeks): the same plants growing.
    let weeks = [4, 5, 6, 8];
    let ids: Vec<String> = weeks
        .iter()
        .zip(["A", "B", "C", "D"])
        .map(|(w, l)| format!("{l}-W{w}"))
        .collect();
    let sheet_config = SynthConfig {
        sequences: ids.clone(),
        frames: 4,
        fields: ids.iter().map(|id| (id.clone(), "A".to_owned())).collect(),
        ..SynthConfig::default()
    };
    let frames: Vec<RenderedFrame> = ids
        .iter()
        .map(|id| render_frame(&sheet_config, id, 2))
        .collect::<Result<_, _>>()?;
    let sheet = contact_sheet(&frames);
    let mut bytes = Vec::new();
    png::PngEncoder::new_with_quality(
        &mut bytes,
        png::CompressionType::Best,
        png::FilterType::Adaptive,
    )
    .write_image(
        sheet.as_raw(),
        sheet.width(),
        sheet.height(),
        image::ExtendedColorType::Rgb8,
    )?;
    std::fs::write(&out, &bytes)?;
    println!(
        "Wrote {} ({}×{}, {} kB): rows weeks {:?}, columns RGB, NIR, NDVI.",
        out.display(),
        sheet.width(),
        sheet.height(),
        bytes.len() / 1000,
        weeks
    );

    // Statistics of early-season frames of the demo dataset.
    let demo = SynthConfig {
        frames: stats_frames,
        ..SynthConfig::default()
    };
    for sequence in ["A-W4", "B-W5"] {
        let stats: Vec<_> = (0..stats_frames)
            .map(|k| render_frame(&demo, sequence, k).map(|f| frame_statistics(&f)))
            .collect::<Result<_, _>>()?;
        let caption = format!(
            "Median over the first {stats_frames} frames of the demo's `{sequence}` (seed {}):",
            demo.seed
        );
        println!(
            "\n{}",
            statistics_table_markdown(&median_statistics(&stats), &caption)
        );
    }
    Ok(())
}

/// Rows: the frames; columns: RGB, NIR (grey), NDVI (false colour), downsampled.
fn contact_sheet(frames: &[RenderedFrame]) -> RgbImage {
    let Some(first) = frames.first() else {
        return RgbImage::new(1, 1);
    };
    let crop = (CROP.0.min(first.width), CROP.1.min(first.height));
    let (x_off, y_off) = ((first.width - crop.0) / 2, (first.height - crop.1) / 2);
    let (tw, th) = (crop.0 / DOWNSAMPLE, crop.1 / DOWNSAMPLE);
    let cols = 3;
    let rows = frames.len() as u32;
    let mut sheet = RgbImage::from_pixel(
        cols * tw + (cols + 1) * GAP,
        rows * th + (rows + 1) * GAP,
        image::Rgb([24, 24, 24]),
    );
    for (r, frame) in frames.iter().enumerate() {
        let y0 = GAP + r as u32 * (th + GAP);
        let scale = f64::from(frame.max_value());
        for ty in 0..th {
            for tx in 0..tw {
                let mut acc = [0f64; 4];
                for dy in 0..DOWNSAMPLE {
                    for dx in 0..DOWNSAMPLE {
                        let row = y_off + ty * DOWNSAMPLE + dy;
                        let col = x_off + tx * DOWNSAMPLE + dx;
                        let i = (row * frame.width + col) as usize;
                        for (a, &v) in acc.iter_mut().zip(&frame.rgb[3 * i..3 * i + 3]) {
                            *a += f64::from(v);
                        }
                        acc[3] += f64::from(frame.nir[i]);
                    }
                }
                let n = f64::from(DOWNSAMPLE * DOWNSAMPLE) * scale;
                let [red, green, blue, nir] = acc.map(|v| v / n);
                // The lowest bit is dropped: invisible, and it keeps the sheet small.
                let to8 = |v: f64| (v * 255.0).round().clamp(0.0, 255.0) as u8 & 0xfe;
                let ndvi = if red + nir > 0.0 {
                    (nir - red) / (nir + red)
                } else {
                    0.0
                };
                let tiles = [
                    [to8(red), to8(green), to8(blue)],
                    [to8(nir); 3],
                    ndvi_color(ndvi),
                ];
                for (c, rgb) in tiles.into_iter().enumerate() {
                    let x = GAP + c as u32 * (tw + GAP) + tx;
                    sheet.put_pixel(x, y0 + ty, image::Rgb(rgb));
                }
            }
        }
    }
    sheet
}

/// A colour map for NDVI: dark brown (−0.1), tan (bare soil), yellow (0.2), green (0.5) and
/// dark green (0.7).
fn ndvi_color(ndvi: f64) -> [u8; 3] {
    const STOPS: [(f64, [f64; 3]); 6] = [
        (-0.1, [70.0, 40.0, 10.0]),
        (0.05, [150.0, 105.0, 55.0]),
        (0.2, [235.0, 220.0, 120.0]),
        (0.35, [150.0, 205.0, 90.0]),
        (0.5, [40.0, 150.0, 50.0]),
        (0.7, [0.0, 70.0, 20.0]),
    ];
    let v = ndvi.clamp(STOPS[0].0, STOPS[5].0);
    for pair in STOPS.windows(2) {
        let ((a, ca), (b, cb)) = (pair[0], pair[1]);
        if v <= b {
            let t = (v - a) / (b - a);
            return [0, 1, 2].map(|k| (ca[k] + t * (cb[k] - ca[k])).round() as u8 & 0xfe);
        }
    }
    [0, 70, 20]
}
