//! Image statistics of generated frames, for comparison with real field images (DESIGN §5).

use serde::{Deserialize, Serialize};

use super::render::RenderedFrame;

/// Red and NIR statistics of one class of pixels, on the 8-bit scale.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BandStatistics {
    pub pixels: u64,
    pub red_mean: f64,
    pub red_std: f64,
    pub nir_mean: f64,
    pub nir_std: f64,
    /// Mean over pixels of (NIR − red) / (NIR + red), pixels with NIR + red = 0 left out.
    pub ndvi_mean: f64,
}

/// What [`frame_statistics`] measures.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameStatistics {
    pub soil: BandStatistics,
    pub vegetation: BandStatistics,
    /// Fraction of the frame's pixels that are vegetation.
    pub vegetation_fraction: f64,
    /// Visible area in px² of each plant whose SEP lies inside the frame and is not uncertain.
    pub plant_areas_px2: Vec<u64>,
}

/// Figures of real 8-bit frames of the paper's kind (DESIGN §5), for the comparison table.
pub mod real {
    pub const SOIL_RED_MEAN: f64 = 71.0;
    pub const SOIL_RED_STD: f64 = 22.0;
    pub const SOIL_NIR_MEAN: f64 = 74.0;
    pub const SOIL_NDVI: f64 = 0.03;
    pub const VEGETATION_RED_MEAN: f64 = 50.0;
    pub const VEGETATION_RED_STD: f64 = 13.0;
    pub const VEGETATION_NIR_MEAN: f64 = 134.0;
    pub const VEGETATION_NDVI: f64 = 0.45;
    pub const VEGETATION_FRACTION_MEDIAN: f64 = 0.08;
    pub const VEGETATION_FRACTION_RANGE: (f64, f64) = (0.03, 0.13);
    pub const PLANT_AREA_RANGE_PX2: (u64, u64) = (7_000, 75_000);
}

#[derive(Default)]
struct Accumulator {
    n: u64,
    red: f64,
    red2: f64,
    nir: f64,
    nir2: f64,
    ndvi: f64,
    ndvi_n: u64,
}

impl Accumulator {
    fn add(&mut self, red: f64, nir: f64) {
        self.n += 1;
        self.red += red;
        self.red2 += red * red;
        self.nir += nir;
        self.nir2 += nir * nir;
        if red + nir > 0.0 {
            self.ndvi += (nir - red) / (nir + red);
            self.ndvi_n += 1;
        }
    }

    fn finish(&self) -> BandStatistics {
        if self.n == 0 {
            return BandStatistics::default();
        }
        let n = self.n as f64;
        let red_mean = self.red / n;
        let nir_mean = self.nir / n;
        BandStatistics {
            pixels: self.n,
            red_mean,
            red_std: (self.red2 / n - red_mean * red_mean).max(0.0).sqrt(),
            nir_mean,
            nir_std: (self.nir2 / n - nir_mean * nir_mean).max(0.0).sqrt(),
            ndvi_mean: if self.ndvi_n == 0 {
                0.0
            } else {
                self.ndvi / self.ndvi_n as f64
            },
        }
    }
}

/// Measures a frame the way the real figures were measured: red and NIR means, standard
/// deviations and NDVI within soil and within vegetation, the vegetation cover, and the area of
/// each annotated plant. Vegetation is the generator's own mask ([`RenderedFrame::plant_mask`]
/// non-zero). Values are on the 8-bit scale (16-bit samples are divided by 257). A class with no
/// pixels gets all-zero statistics.
pub fn frame_statistics(frame: &RenderedFrame) -> FrameStatistics {
    let scale = if frame.bit_depth == 16 { 257.0 } else { 1.0 };
    let mut soil = Accumulator::default();
    let mut veg = Accumulator::default();
    let mut areas: std::collections::BTreeMap<u32, u64> = Default::default();
    for (i, &id) in frame.plant_mask.iter().enumerate() {
        let (Some(&red), Some(&nir)) = (frame.rgb.get(3 * i), frame.nir.get(i)) else {
            break;
        };
        let (red, nir) = (f64::from(red) / scale, f64::from(nir) / scale);
        if id == 0 {
            soil.add(red, nir);
        } else {
            veg.add(red, nir);
            *areas.entry(id).or_insert(0) += 1;
        }
    }
    let total = frame.plant_mask.len().max(1) as f64;
    let vegetation = veg.finish();
    let plant_areas_px2 = frame
        .annotation
        .plants
        .iter()
        .filter(|p| !p.uncertain)
        .filter_map(|p| u32::try_from(p.id).ok())
        .map(|id| areas.get(&id).copied().unwrap_or(0))
        .collect();
    FrameStatistics {
        soil: soil.finish(),
        vegetation,
        vegetation_fraction: vegetation.pixels as f64 / total,
        plant_areas_px2,
    }
}

fn median(mut values: Vec<f64>) -> f64 {
    values.retain(|v| v.is_finite());
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let m = values.len() / 2;
    if values.len() % 2 == 1 {
        values[m]
    } else {
        0.5 * (values[m - 1] + values[m])
    }
}

/// Median over frames of every figure; plant areas pooled over all frames (sorted).
pub fn median_statistics(frames: &[FrameStatistics]) -> FrameStatistics {
    let band = |get: &dyn Fn(&FrameStatistics) -> BandStatistics| BandStatistics {
        pixels: median(frames.iter().map(|f| get(f).pixels as f64).collect()) as u64,
        red_mean: median(frames.iter().map(|f| get(f).red_mean).collect()),
        red_std: median(frames.iter().map(|f| get(f).red_std).collect()),
        nir_mean: median(frames.iter().map(|f| get(f).nir_mean).collect()),
        nir_std: median(frames.iter().map(|f| get(f).nir_std).collect()),
        ndvi_mean: median(frames.iter().map(|f| get(f).ndvi_mean).collect()),
    };
    let mut areas: Vec<u64> = frames
        .iter()
        .flat_map(|f| f.plant_areas_px2.iter().copied())
        .collect();
    areas.sort_unstable();
    FrameStatistics {
        soil: band(&|f| f.soil),
        vegetation: band(&|f| f.vegetation),
        vegetation_fraction: median(frames.iter().map(|f| f.vegetation_fraction).collect()),
        plant_areas_px2: areas,
    }
}

/// A markdown table "real vs generated" for the README: the real figures of DESIGN §5 beside
/// `generated` (typically [`median_statistics`] over frames), with a caption line.
pub fn statistics_table_markdown(generated: &FrameStatistics, caption: &str) -> String {
    let areas = &generated.plant_areas_px2;
    let area_at = |q: f64| -> u64 {
        if areas.is_empty() {
            return 0;
        }
        let i = ((areas.len() - 1) as f64 * q).round() as usize;
        areas.get(i).copied().unwrap_or(0)
    };
    let g = generated;
    let rows = [
        (
            "Soil red, mean",
            format!("{:.0}", real::SOIL_RED_MEAN),
            format!("{:.1}", g.soil.red_mean),
        ),
        (
            "Soil red, std",
            format!("{:.0}", real::SOIL_RED_STD),
            format!("{:.1}", g.soil.red_std),
        ),
        (
            "Soil NIR, mean",
            format!("{:.0}", real::SOIL_NIR_MEAN),
            format!("{:.1}", g.soil.nir_mean),
        ),
        (
            "Soil NDVI",
            format!("{:.2}", real::SOIL_NDVI),
            format!("{:.3}", g.soil.ndvi_mean),
        ),
        (
            "Vegetation red, mean",
            format!("{:.0}", real::VEGETATION_RED_MEAN),
            format!("{:.1}", g.vegetation.red_mean),
        ),
        (
            "Vegetation red, std",
            format!("{:.0}", real::VEGETATION_RED_STD),
            format!("{:.1}", g.vegetation.red_std),
        ),
        (
            "Vegetation NIR, mean",
            format!("{:.0}", real::VEGETATION_NIR_MEAN),
            format!("{:.1}", g.vegetation.nir_mean),
        ),
        (
            "Vegetation NDVI",
            format!("{:.2}", real::VEGETATION_NDVI),
            format!("{:.3}", g.vegetation.ndvi_mean),
        ),
        (
            "Vegetation cover of a frame",
            format!(
                "{:.0} % ({:.0}–{:.0} %)",
                real::VEGETATION_FRACTION_MEDIAN * 100.0,
                real::VEGETATION_FRACTION_RANGE.0 * 100.0,
                real::VEGETATION_FRACTION_RANGE.1 * 100.0
            ),
            format!("{:.1} %", g.vegetation_fraction * 100.0),
        ),
        (
            "Area of one plant, px²",
            format!(
                "{}–{}",
                real::PLANT_AREA_RANGE_PX2.0,
                real::PLANT_AREA_RANGE_PX2.1
            ),
            format!(
                "{}–{} (median {}, 5–95 %)",
                area_at(0.05),
                area_at(0.95),
                area_at(0.5)
            ),
        ),
    ];
    let mut out = String::new();
    out.push_str(caption);
    out.push_str("\n\n| Figure (8-bit) | Real | Generated |\n|---|---|---|\n");
    for (name, r, gen_value) in rows {
        out.push_str(&format!("| {name} | {r} | {gen_value} |\n"));
    }
    out
}
