//! How a frame is shown: RGB, NIR, NDVI in false colour, or an RGB/NIR blend, with brightness,
//! contrast and gamma. The conversion is plain code over whole rows, in parallel with rayon.

use rayon::prelude::*;

use crate::dataset::FrameImage;

/// Which picture of the frame the canvas shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ViewMode {
    #[default]
    Rgb,
    Nir,
    /// (NIR − R) / (NIR + R) through [`ndvi_color`].
    Ndvi,
    /// RGB and NIR (as gray) mixed by [`Adjust::blend`].
    Blend,
}

impl ViewMode {
    pub const ALL: [ViewMode; 4] = [Self::Rgb, Self::Nir, Self::Ndvi, Self::Blend];

    pub fn label(self) -> &'static str {
        match self {
            Self::Rgb => "RGB",
            Self::Nir => "NIR",
            Self::Ndvi => "NDVI",
            Self::Blend => "RGB/NIR blend",
        }
    }

    /// What its button and menu entry say on hover.
    pub fn tooltip(self) -> &'static str {
        match self {
            Self::Rgb => "Show the colour image",
            Self::Nir => "Show the near-infrared image",
            Self::Ndvi => "Show NDVI = (NIR - R) / (NIR + R) in false colour",
            Self::Blend => "Blend the colour and near-infrared images",
        }
    }

    /// Its name in the settings file, which a change of label leaves alone.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb => "rgb",
            Self::Nir => "nir",
            Self::Ndvi => "ndvi",
            Self::Blend => "blend",
        }
    }

    /// The mode a settings file names: by [`Self::name`], or by the label older files kept.
    pub fn from_setting(text: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == text || m.label() == text)
    }
}

/// How plants are drawn over the frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerStyle {
    /// Radius of a point marker, in screen points.
    pub radius_ui: f32,
    /// Class colours from a palette that colour-blind users tell apart (Okabe and Ito), instead
    /// of the dataset's own.
    pub safe_palette: bool,
}

impl MarkerStyle {
    pub const RADIUS_RANGE_UI: std::ops::RangeInclusive<f32> = 3.0..=14.0;
}

impl Default for MarkerStyle {
    fn default() -> Self {
        Self {
            radius_ui: 6.0,
            safe_palette: true,
        }
    }
}

/// Display adjustments, kept across frames. They change what is shown, never the data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Adjust {
    /// Added to the value (in [0, 1] units) after contrast: −1 to 1, 0 = none.
    pub brightness: f32,
    /// Slope about mid-gray: 0.1 to 5, 1 = none.
    pub contrast: f32,
    /// Output = input^(1/gamma): 0.2 to 5, 1 = none.
    pub gamma: f32,
    /// Weight of NIR in the blend view: 0 (RGB only) to 1 (NIR only).
    pub blend: f32,
}

impl Default for Adjust {
    fn default() -> Self {
        Self {
            brightness: 0.0,
            contrast: 1.0,
            gamma: 1.0,
            blend: 0.5,
        }
    }
}

impl Adjust {
    /// The display value in [0, 1] of a normalised value `v` in [0, 1].
    pub fn apply(&self, v: f32) -> f32 {
        let v = ((v - 0.5) * self.contrast + 0.5 + self.brightness).clamp(0.0, 1.0);
        if (self.gamma - 1.0).abs() < 1e-6 || self.gamma <= 0.0 {
            v
        } else {
            v.powf(1.0 / self.gamma)
        }
    }

    /// A table from every stored value (`0..=max_value`) to its display byte, so that a 16-bit
    /// image costs one lookup per sample.
    pub fn lut(&self, max_value: u16) -> Vec<u8> {
        let scale = 1.0 / f32::from(max_value.max(1));
        (0..=max_value)
            .map(|v| to_byte(self.apply(f32::from(v) * scale)))
            .collect()
    }
}

fn to_byte(v: f32) -> u8 {
    // v is clamped to [0, 1], so the product is in [0, 255.5).
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// NDVI of a red and a NIR sample (same scale): (nir − red) / (nir + red); 0 where both are 0.
pub fn ndvi(red: u16, nir: u16) -> f32 {
    let (r, n) = (f32::from(red), f32::from(nir));
    let sum = r + n;
    if sum <= 0.0 { 0.0 } else { (n - r) / sum }
}

/// False colour of an NDVI value in [−1, 1]: red-yellow-green (colorous `RED_YELLOW_GREEN`), so
/// soil (≈ 0) is yellow-orange and vegetation (≈ 0.5 and up) green.
pub fn ndvi_color(value: f32) -> [u8; 3] {
    let t = ((value + 1.0) / 2.0).clamp(0.0, 1.0);
    colorous::RED_YELLOW_GREEN
        .eval_continuous(f64::from(t))
        .as_array()
}

/// An image made to fit the GPU's largest texture side (`max_side`, egui's
/// `InputState::max_texture_side`; 16384 on most desktop GPUs): a larger one is shrunk by the
/// smallest whole factor that fits (area average of the premultiplied pixels, the image crate's
/// `thumbnail`). Textures are drawn over the image's rectangle whatever their size, so a frame
/// of 18000 × 1200 px still opens, shown at a third of its resolution.
pub fn fit_texture(image: egui::ColorImage, max_side: usize) -> egui::ColorImage {
    let [width, height] = image.size;
    let largest = width.max(height);
    if max_side == 0 || largest <= max_side {
        return image;
    }
    let factor = largest.div_ceil(max_side);
    let (w, h) = ((width / factor).max(1), (height / factor).max(1));
    let bytes: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
    let (Ok(w32), Ok(h32), Ok(width32), Ok(height32)) = (
        u32::try_from(w),
        u32::try_from(h),
        u32::try_from(width),
        u32::try_from(height),
    ) else {
        return image;
    };
    let Some(buffer) = image::RgbaImage::from_raw(width32, height32, bytes) else {
        return image;
    };
    let small = image::imageops::thumbnail(&buffer, w32, h32);
    egui::ColorImage::from_rgba_premultiplied([w, h], small.as_raw())
}

/// Converts `image` to RGBA bytes (`4 · width · height`, opaque) for `mode` and `adjust`.
///
/// Contract: 8- and 16-bit images alike are scaled by their own maximum (255 or 65535) before the
/// adjustments, so a 16-bit image looks like its 8-bit version; NDVI ignores the adjustments
/// (its colours have a fixed legend); a short buffer (a malformed image) leaves the missing
/// pixels black.
pub fn render_rgba(image: &FrameImage, mode: ViewMode, adjust: &Adjust) -> Vec<u8> {
    let width = image.width as usize;
    let height = image.height as usize;
    let mut out = vec![0u8; width * height * 4];
    if width == 0 {
        return out;
    }
    let lut = adjust.lut(image.max_value());
    let look = |v: u16| lut.get(usize::from(v)).copied().unwrap_or(255);
    let ndvi_lut: Vec<[u8; 3]> = if mode == ViewMode::Ndvi {
        // 512 steps over [−1, 1]: finer than the colour map's own resolution on screen.
        (0..512)
            .map(|i| ndvi_color(i as f32 / 511.0 * 2.0 - 1.0))
            .collect()
    } else {
        Vec::new()
    };
    let blend = adjust.blend.clamp(0.0, 1.0);
    let convert = |out: &mut Vec<u8>| {
        out.par_chunks_mut(width * 4)
            .enumerate()
            .for_each(|(row, line)| {
                let rgb = image.rgb.get(row * width * 3..(row + 1) * width * 3);
                let nir = image.nir.get(row * width..(row + 1) * width);
                let (Some(rgb), Some(nir)) = (rgb, nir) else {
                    return;
                };
                for ((px, c), &n) in line.chunks_exact_mut(4).zip(rgb.chunks_exact(3)).zip(nir) {
                    let [r, g, b] = [c[0], c[1], c[2]];
                    let color = match mode {
                        ViewMode::Rgb => [look(r), look(g), look(b)],
                        ViewMode::Nir => {
                            let v = look(n);
                            [v, v, v]
                        }
                        ViewMode::Ndvi => {
                            let t = ((ndvi(r, n) + 1.0) / 2.0 * 511.0 + 0.5) as usize;
                            ndvi_lut.get(t).copied().unwrap_or([0, 0, 0])
                        }
                        ViewMode::Blend => {
                            let v = f32::from(look(n));
                            let mix =
                                |c: u16| (f32::from(look(c)) * (1.0 - blend) + v * blend) as u8;
                            [mix(r), mix(g), mix(b)]
                        }
                    };
                    px[..3].copy_from_slice(&color);
                    px[3] = 255;
                }
            });
    };
    on_view_pool(|| convert(&mut out));
    out
}

/// Runs `work` (parallel work for the screen: a frame's conversion, the ground-truth overlay) on
/// the view threads, so that it never waits behind long parallel work on the shared pool (the
/// demo's frames being generated on the first run held the overlay for 14 s).
pub(super) fn on_view_pool<R: Send>(work: impl FnOnce() -> R + Send) -> R {
    match view_pool() {
        Some(pool) => pool.install(work),
        None => work(),
    }
}

/// The threads that convert frames for the screen (as many as the cores), started on first use;
/// `None` where they cannot be started (the shared pool does the work then).
fn view_pool() -> Option<&'static rayon::ThreadPool> {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .thread_name(|i| format!("stemmark-view-{i}"))
            .build()
            .map_err(|e| tracing::warn!("cannot start the view threads: {e}"))
            .ok()
    })
    .as_ref()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(bit_depth: u8, rgb: [u16; 3], nir: u16) -> FrameImage {
        FrameImage {
            width: 2,
            height: 1,
            bit_depth,
            rgb: [rgb, rgb].concat(),
            nir: vec![nir, nir],
            source_depth: [bit_depth; 2],
        }
    }

    #[test]
    fn sixteen_bit_looks_like_eight_bit() {
        let eight = render_rgba(
            &image(8, [10, 128, 255], 60),
            ViewMode::Rgb,
            &Adjust::default(),
        );
        let sixteen = render_rgba(
            &image(16, [10 * 257, 128 * 257, 255 * 257], 60 * 257),
            ViewMode::Rgb,
            &Adjust::default(),
        );
        assert_eq!(eight, sixteen);
        assert_eq!(&eight[..4], &[10, 128, 255, 255]);
        let nir = render_rgba(
            &image(16, [0, 0, 0], 60 * 257),
            ViewMode::Nir,
            &Adjust::default(),
        );
        assert_eq!(&nir[..4], &[60, 60, 60, 255]);
    }

    #[test]
    fn adjustments_act_as_documented() {
        let a = Adjust {
            brightness: 0.1,
            ..Adjust::default()
        };
        assert!((a.apply(0.5) - 0.6).abs() < 1e-6);
        let c = Adjust {
            contrast: 2.0,
            ..Adjust::default()
        };
        assert!((c.apply(0.75) - 1.0).abs() < 1e-6);
        assert!((c.apply(0.25)).abs() < 1e-6);
        let g = Adjust {
            gamma: 2.0,
            ..Adjust::default()
        };
        assert!((g.apply(0.25) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn ndvi_of_soil_and_leaves() {
        assert!((ndvi(71, 74) - 0.0207).abs() < 1e-3);
        assert!((ndvi(50, 134) - 0.4565).abs() < 1e-3);
        assert_eq!(ndvi(0, 0), 0.0);
        let leaf = ndvi_color(0.8);
        assert!(leaf[1] > leaf[0], "vegetation is green: {leaf:?}");
        let rgba = render_rgba(
            &image(8, [50, 60, 40], 134),
            ViewMode::Ndvi,
            &Adjust::default(),
        );
        assert!(rgba[1] > rgba[0]);
    }

    #[test]
    fn short_buffers_stay_black() {
        let mut bad = image(8, [1, 2, 3], 4);
        bad.nir.clear();
        let rgba = render_rgba(&bad, ViewMode::Rgb, &Adjust::default());
        assert!(rgba.iter().all(|&v| v == 0));
    }
}
