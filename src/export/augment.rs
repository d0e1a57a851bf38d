//! One frame into augmented samples: downsample, stack R G B NIR, rotate, mirror, crop (DESIGN §4.5).
//!
//! Coordinates follow DESIGN §2 everywhere: the origin is the top-left corner of the top-left
//! pixel, pixel (row i, col j) has its centre at (j + 0.5, i + 0.5).
//!
//! **The transform.** A sample is a `crop_size` × `crop_size` window of the frame downsampled by
//! k, turned by θ = r · 360°/n about the window's centre and optionally mirrored left-right.
//! With d = p / k the downsampled position of a full-resolution point p, t the window's centre
//! in the downsampled frame, c = (crop_size/2, crop_size/2) the sample's centre, and
//! M = F · R(θ) (R turns the image content counter-clockwise on screen,
//! R = [[cos θ, sin θ], [−sin θ, cos θ]] in y-down pixel coordinates; F = diag(−1, 1) when
//! mirrored, else the identity):
//!
//! s = M · (p / k − t) + c
//!
//! [`Transform`] holds this as a 3×3 matrix from full-resolution source pixels to sample pixels.
//! Multiples of 90° use exact cosines and sines (0, ±1), so with an even crop size such samples
//! are exact copies of downsampled pixels, without interpolation.
//!
//! **The crop rule.** The window's top-left corner o = t − c is drawn uniformly among the
//! integers with 0 ≤ o ≤ n − crop_size on each axis of length n (the unturned window lies inside
//! the downsampled frame, so the disc inscribed in every turned crop does: at least π/4 ≈ 79 % of
//! every sample is valid); on an axis shorter than the crop, o = ⌊(n − crop_size)/2⌋ (the window
//! is centred and overhangs on both sides). Integer corners keep 0° and 90° samples on the pixel
//! grid.
//!
//! **Seeding.** Each frame's random generator is ChaCha8 seeded from (seed, sequence id, frame
//! name), so a frame's samples do not depend on which other frames are exported, in which order,
//! or on how many threads run: the same seed gives the same bytes.

use ndarray::Array2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::dataset::FrameImage;
use crate::geometry::Point;
use crate::ground_truth::{self, GroundTruthError};

/// The augmentation factors; [`Default`] is the paper's (8 rotations × 2 mirrors × 4 crops of
/// 512 × 512 at half resolution, σ = 17 px).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AugmentParams {
    /// n: rotations by r · 360°/n, r = 0 … n − 1.
    pub rotations: u32,
    /// 1 (none) or 2 (none and left-right).
    pub mirrors: u32,
    /// Random crops per rotation and mirror.
    pub crops: u32,
    /// Side of a sample, in pixels of the downsampled frame.
    pub crop_size: u32,
    /// k: area-average downsampling factor from the full-resolution frame.
    pub downsample: u32,
    /// Sigma of the ground truth, in sample pixels.
    pub sigma_px: f64,
    pub seed: u64,
}

impl Default for AugmentParams {
    fn default() -> Self {
        Self {
            rotations: 8,
            mirrors: 2,
            crops: 4,
            crop_size: 512,
            downsample: 2,
            sigma_px: 17.0,
            seed: 0,
        }
    }
}

/// Largest accepted crop side, to keep a sample's buffers within reason.
pub const MAX_CROP_SIZE: u32 = 8192;

impl AugmentParams {
    /// Samples each frame gives: rotations × mirrors × crops.
    pub fn samples_per_frame(&self) -> usize {
        self.rotations as usize * self.mirrors as usize * self.crops as usize
    }

    /// Checks the factors; the message says which one is wrong.
    pub fn check(&self) -> Result<(), String> {
        if self.rotations == 0 || self.rotations > 360 {
            return Err(format!(
                "rotations must be 1 to 360, not {}",
                self.rotations
            ));
        }
        if !matches!(self.mirrors, 1 | 2) {
            return Err(format!("mirrors must be 1 or 2, not {}", self.mirrors));
        }
        if self.crops == 0 || self.crops > 1024 {
            return Err(format!("crops must be 1 to 1024, not {}", self.crops));
        }
        if self.crop_size == 0 || self.crop_size > MAX_CROP_SIZE {
            return Err(format!(
                "the crop size must be 1 to {MAX_CROP_SIZE} px, not {}",
                self.crop_size
            ));
        }
        if self.downsample == 0 || self.downsample > 64 {
            return Err(format!(
                "the downsampling factor must be 1 to 64, not {}",
                self.downsample
            ));
        }
        if !(self.sigma_px.is_finite() && self.sigma_px > 0.0) {
            return Err(format!(
                "sigma must be a finite number of pixels above 0, not {}",
                self.sigma_px
            ));
        }
        Ok(())
    }
}

/// An affine map of the image plane as a 3×3 matrix acting on (x, y, 1) column vectors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub matrix: [[f64; 3]; 3],
}

impl Transform {
    pub const IDENTITY: Transform = Transform {
        matrix: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };

    pub fn apply(&self, p: Point) -> Point {
        let m = &self.matrix;
        Point::new(
            m[0][0] * p.x + m[0][1] * p.y + m[0][2],
            m[1][0] * p.x + m[1][1] * p.y + m[1][2],
        )
    }

    /// The inverse of the affine map (the last row must be (0, 0, 1)); `None` when singular.
    pub fn inverse(&self) -> Option<Transform> {
        let m = &self.matrix;
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let a = m[1][1] / det;
        let b = -m[0][1] / det;
        let c = -m[1][0] / det;
        let d = m[0][0] / det;
        let tx = -(a * m[0][2] + b * m[1][2]);
        let ty = -(c * m[0][2] + d * m[1][2]);
        Some(Transform {
            matrix: [[a, b, tx], [c, d, ty], [0.0, 0.0, 1.0]],
        })
    }
}

/// One sample of a frame: which rotation, mirror and crop, and its transform.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleSpec {
    /// Position among the frame's samples: (rotation · mirrors + mirror) · crops + crop.
    pub index: usize,
    pub rotation: u32,
    pub angle_deg: f64,
    pub mirrored: bool,
    pub crop: u32,
    /// Top-left corner of the unturned window, in downsampled pixels (may be negative when the
    /// frame is smaller than the crop).
    pub window_origin: [i64; 2],
    /// Full-resolution source pixels → sample pixels.
    pub transform: Transform,
}

impl SampleSpec {
    /// The sample's id: `<sequence>_<frame>_r<rotation>_m<mirror>_c<crop>`.
    pub fn sample_id(&self, sequence: &str, frame: &str) -> String {
        format!(
            "{sequence}_{frame}_r{}_m{}_c{}",
            self.rotation,
            u8::from(self.mirrored),
            self.crop
        )
    }
}

/// FNV-1a, 64 bits: a stable hash of the sequence and frame names for seeding. Written by hand
/// (five lines) because std's hashers do not promise the same output across Rust releases.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The random generator of one frame, from (seed, sequence, frame).
pub fn frame_rng(seed: u64, sequence: &str, frame: &str) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&fnv1a(sequence.as_bytes()).to_le_bytes());
    key[16..24].copy_from_slice(&fnv1a(frame.as_bytes()).to_le_bytes());
    key[24..].copy_from_slice(b"stemmark");
    ChaCha8Rng::from_seed(key)
}

/// cos and sin of `r` · 360°/`n`, exact (0, ±1) at multiples of 90°.
fn cos_sin(r: u32, n: u32) -> (f64, f64) {
    let quarter = u64::from(r) * 4;
    if quarter % u64::from(n) == 0 {
        return match (quarter / u64::from(n)) % 4 {
            0 => (1.0, 0.0),
            1 => (0.0, 1.0),
            2 => (-1.0, 0.0),
            _ => (0.0, -1.0),
        };
    }
    let theta = std::f64::consts::TAU * f64::from(r) / f64::from(n);
    (theta.cos(), theta.sin())
}

/// The window's top-left corner on one axis of `n` downsampled pixels (see the crop rule above).
fn window_origin(rng: &mut ChaCha8Rng, n: usize, crop: u32) -> i64 {
    let (n, crop) = (n as i64, i64::from(crop));
    if n >= crop {
        rng.random_range(0..=n - crop)
    } else {
        (n - crop).div_euclid(2)
    }
}

/// Every sample of a frame of `width` × `height` full-resolution pixels, in index order.
///
/// Deterministic in (params, sequence, frame, size). The random corners are drawn in sample
/// order, x before y.
pub fn sample_specs(
    params: &AugmentParams,
    sequence: &str,
    frame: &str,
    width: u32,
    height: u32,
) -> Vec<SampleSpec> {
    let (w, h) = ground_truth::downsampled_size(width, height, params.downsample);
    let mut rng = frame_rng(params.seed, sequence, frame);
    let k = f64::from(params.downsample.max(1));
    let half = f64::from(params.crop_size) / 2.0;
    let mut specs = Vec::with_capacity(params.samples_per_frame());
    for rotation in 0..params.rotations {
        let (cos, sin) = cos_sin(rotation, params.rotations);
        for mirror in 0..params.mirrors {
            let f = if mirror == 1 { -1.0 } else { 1.0 };
            // M = F · R: the first row flips sign when mirrored.
            let m = [[f * cos, f * sin], [-sin, cos]];
            for crop in 0..params.crops {
                let ox = window_origin(&mut rng, w, params.crop_size);
                let oy = window_origin(&mut rng, h, params.crop_size);
                let t = [ox as f64 + half, oy as f64 + half];
                // s = M (p / k − t) + c  =  (M / k) p + (c − M t)
                let tx = half - (m[0][0] * t[0] + m[0][1] * t[1]);
                let ty = half - (m[1][0] * t[0] + m[1][1] * t[1]);
                let transform = Transform {
                    matrix: [
                        [m[0][0] / k, m[0][1] / k, tx],
                        [m[1][0] / k, m[1][1] / k, ty],
                        [0.0, 0.0, 1.0],
                    ],
                };
                specs.push(SampleSpec {
                    index: specs.len(),
                    rotation,
                    angle_deg: 360.0 * f64::from(rotation) / f64::from(params.rotations),
                    mirrored: mirror == 1,
                    crop,
                    window_origin: [ox, oy],
                    transform,
                });
            }
        }
    }
    specs
}

/// A frame downsampled and stacked: R, G, B, NIR per pixel, each in [0, 1] (value / max value).
#[derive(Clone, Debug, PartialEq)]
pub struct StackedImage {
    pub width: usize,
    pub height: usize,
    /// Row-major, `width * height` pixels.
    pub pixels: Vec<[f32; 4]>,
}

/// Area-average downsampling by `k` (⌊W/k⌋ × ⌊H/k⌋, [`ground_truth::downsampled_size`]: a
/// partial block at the right or bottom border is dropped), with the four channels stacked.
/// Sums are exact integers; each value is sum / (k² · max value), rounded once to f32.
/// A factor of 0 gives an empty image.
pub fn downsample_stack(image: &FrameImage, k: u32) -> StackedImage {
    let (w, h) = ground_truth::downsampled_size(image.width, image.height, k);
    let full_w = image.width as usize;
    let k = k as usize;
    let scale = 1.0 / ((k * k) as f64 * f64::from(image.max_value()));
    let mut pixels = vec![[0.0f32; 4]; w * h];
    let mut sums = vec![[0u64; 4]; w];
    for (row, out) in pixels.chunks_exact_mut(w.max(1)).enumerate().take(h) {
        sums.iter_mut().for_each(|s| *s = [0; 4]);
        for y in row * k..row * k + k {
            let rgb_row = image.rgb.get(3 * y * full_w..3 * (y + 1) * full_w);
            let nir_row = image.nir.get(y * full_w..(y + 1) * full_w);
            let (Some(rgb_row), Some(nir_row)) = (rgb_row, nir_row) else {
                continue;
            };
            for (col, sum) in sums.iter_mut().enumerate() {
                for x in col * k..col * k + k {
                    if let (Some(px), Some(&n)) = (rgb_row.get(3 * x..3 * x + 3), nir_row.get(x)) {
                        sum[0] += u64::from(px[0]);
                        sum[1] += u64::from(px[1]);
                        sum[2] += u64::from(px[2]);
                        sum[3] += u64::from(n);
                    }
                }
            }
        }
        for (o, s) in out.iter_mut().zip(&sums) {
            *o = s.map(|v| (v as f64 * scale) as f32);
        }
    }
    StackedImage {
        width: w,
        height: h,
        pixels,
    }
}

/// One rendered sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub size: usize,
    /// Planar (4, size, size), C order, values in [0, 1]; 0 where invalid.
    pub input: Vec<f32>,
    /// 1 where the pixel's centre falls inside the source frame, else 0.
    pub mask: Vec<u8>,
    /// Ground truth (size, size), rendered from all the frame's certain SEPs.
    pub gt: Array2<f32>,
}

/// Renders one sample of `image` (the frame downsampled by `params.downsample` with
/// [`downsample_stack`]).
///
/// Contract:
/// - Sample pixel (i, j) takes the value at d = M⁻¹ · ((j + 0.5, i + 0.5) − c) + t in the
///   downsampled frame, bilinear between the four nearest pixel centres; where d lies within
///   half a pixel of the frame's border, the border pixels are repeated.
/// - It is valid (mask 1) when d lies inside the frame, 0 ≤ d.x ≤ w and 0 ≤ d.y ≤ h (borders
///   included); invalid pixels are 0 in every channel.
/// - The ground truth is [`ground_truth::render`] over `certain_seps_full_res` mapped through
///   the sample's transform — all of them, inside the crop or not, never resampled.
pub fn render_sample(
    image: &StackedImage,
    spec: &SampleSpec,
    certain_seps_full_res: &[Point],
    params: &AugmentParams,
) -> Result<Sample, GroundTruthError> {
    let size = params.crop_size as usize;
    let seps: Vec<Point> = certain_seps_full_res
        .iter()
        .map(|&p| spec.transform.apply(p))
        .collect();
    let gt = ground_truth::render(size, size, &seps, params.sigma_px)?;
    let plane = size * size;
    let mut input = vec![0.0f32; 4 * plane];
    let mut mask = vec![0u8; plane];
    // Sample pixels → downsampled frame: d = A⁻¹ s / k, A the full-resolution transform.
    let k = f64::from(params.downsample);
    let inv = spec
        .transform
        .inverse()
        .unwrap_or(Transform::IDENTITY)
        .matrix;
    let inv = [
        [inv[0][0] / k, inv[0][1] / k, inv[0][2] / k],
        [inv[1][0] / k, inv[1][1] / k, inv[1][2] / k],
    ];
    let (w, h) = (image.width, image.height);
    if w == 0 || h == 0 {
        return Ok(Sample {
            size,
            input,
            mask,
            gt,
        });
    }
    let (wf, hf) = (w as f64, h as f64);
    let (max_x, max_y) = (w - 1, h - 1);
    let (r_plane, rest) = input.split_at_mut(plane);
    let (g_plane, rest) = rest.split_at_mut(plane);
    let (b_plane, n_plane) = rest.split_at_mut(plane);
    for i in 0..size {
        let sy = i as f64 + 0.5;
        let row_x = inv[0][1] * sy + inv[0][2];
        let row_y = inv[1][1] * sy + inv[1][2];
        let base = i * size;
        for j in 0..size {
            let sx = j as f64 + 0.5;
            let dx = inv[0][0] * sx + row_x;
            let dy = inv[1][0] * sx + row_y;
            if !(dx >= 0.0 && dx <= wf && dy >= 0.0 && dy <= hf) {
                continue;
            }
            let u = dx - 0.5;
            let v = dy - 0.5;
            let (x0f, y0f) = (u.floor(), v.floor());
            let (fx, fy) = ((u - x0f) as f32, (v - y0f) as f32);
            // x0f ≥ −1 and ≤ w − 0.5 here: clamp both neighbours into the frame.
            let x0 = (x0f.max(0.0) as usize).min(max_x);
            let x1 = ((x0f + 1.0).max(0.0) as usize).min(max_x);
            let y0 = (y0f.max(0.0) as usize).min(max_y);
            let y1 = ((y0f + 1.0).max(0.0) as usize).min(max_y);
            let px = |x: usize, y: usize| image.pixels.get(y * w + x).copied().unwrap_or_default();
            let (p00, p10, p01, p11) = (px(x0, y0), px(x1, y0), px(x0, y1), px(x1, y1));
            let mut value = [0.0f32; 4];
            for c in 0..4 {
                let top = p00[c] + (p10[c] - p00[c]) * fx;
                let bottom = p01[c] + (p11[c] - p01[c]) * fx;
                value[c] = top + (bottom - top) * fy;
            }
            let at = base + j;
            r_plane[at] = value[0];
            g_plane[at] = value[1];
            b_plane[at] = value[2];
            n_plane[at] = value[3];
            mask[at] = 1;
        }
    }
    Ok(Sample {
        size,
        input,
        mask,
        gt,
    })
}

/// A value in [0, 1] as uint8: round(v · 255), clamped.
pub fn to_u8(v: f32) -> u8 {
    let y = v * 255.0;
    if y.is_nan() || y <= 0.0 {
        return 0;
    }
    if y >= 255.0 {
        return 255;
    }
    // round() half away from zero, without the libm call that dominated this loop: y is in
    // (0, 255), so `y as u8` truncates and y − t is exact.
    let t = y as u8;
    t + u8::from(y - f32::from(t) >= 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn to_u8_rounds_like_round_and_clamps() {
        for i in -1000..=300_000 {
            let v = i as f32 / 255_000.0;
            let expected = (v * 255.0).round().clamp(0.0, 255.0) as u8;
            assert_eq!(to_u8(v), expected, "{v}");
        }
        for v in [
            f32::NAN,
            f32::NEG_INFINITY,
            f32::INFINITY,
            0.5 / 255.0,
            1.5 / 255.0,
        ] {
            let expected = (v * 255.0).round().clamp(0.0, 255.0) as u8;
            assert_eq!(to_u8(v), expected, "{v}");
        }
    }

    fn frame(width: u32, height: u32) -> FrameImage {
        let n = (width * height) as usize;
        FrameImage {
            width,
            height,
            bit_depth: 8,
            rgb: (0..3 * n).map(|v| (v * 7 % 256) as u16).collect(),
            nir: (0..n).map(|v| (v * 13 % 256) as u16).collect(),
            source_depth: [8; 2],
        }
    }

    #[test]
    fn downsampling_averages_blocks_and_drops_partial_ones() {
        let img = frame(5, 3);
        let s = downsample_stack(&img, 2);
        assert_eq!((s.width, s.height), (2, 1));
        let r = |x: usize, y: usize| f64::from(img.rgb[3 * (y * 5 + x)]);
        let expected = (r(0, 0) + r(1, 0) + r(0, 1) + r(1, 1)) / 4.0 / 255.0;
        assert!((f64::from(s.pixels[0][0]) - expected).abs() < 1e-7);
    }

    #[test]
    fn unturned_aligned_sample_copies_pixels_exactly() {
        let img = downsample_stack(&frame(40, 30), 1);
        let params = AugmentParams {
            rotations: 4,
            mirrors: 2,
            crops: 2,
            crop_size: 8,
            downsample: 1,
            sigma_px: 2.0,
            seed: 7,
        };
        let specs = sample_specs(&params, "A-W4", "f1", 40, 30);
        assert_eq!(specs.len(), 16);
        for spec in &specs {
            let sample = render_sample(&img, spec, &[], &params).unwrap();
            assert!(sample.mask.iter().all(|&m| m == 1), "{spec:?}");
            // Every sample pixel equals the source pixel its centre maps to.
            let inv = spec.transform.inverse().unwrap();
            for i in 0..8 {
                for j in 0..8 {
                    let d = inv.apply(Point::new(j as f64 + 0.5, i as f64 + 0.5));
                    let (x, y) = ((d.x - 0.5).round() as usize, (d.y - 0.5).round() as usize);
                    assert!((d.x - 0.5 - x as f64).abs() < 1e-9);
                    assert_eq!(sample.input[i * 8 + j], img.pixels[y * 40 + x][0]);
                    assert_eq!(sample.input[3 * 64 + i * 8 + j], img.pixels[y * 40 + x][3]);
                }
            }
        }
    }

    #[test]
    fn same_seed_same_specs_other_seed_other_crops() {
        let params = AugmentParams::default();
        let a = sample_specs(&params, "A-W4", "0001", 1296, 966);
        let b = sample_specs(&params, "A-W4", "0001", 1296, 966);
        assert_eq!(a, b);
        let other = AugmentParams { seed: 1, ..params };
        let c = sample_specs(&other, "A-W4", "0001", 1296, 966);
        assert_ne!(a, c);
        // 483 rows < 512: the window is centred vertically.
        assert!(a.iter().all(|s| s.window_origin[1] == -15));
        assert!(a.iter().all(|s| (0..=136).contains(&s.window_origin[0])));
    }

    #[test]
    fn transform_inverse_round_trips() {
        let params = AugmentParams::default();
        for spec in sample_specs(&params, "B-W5", "x", 1296, 966) {
            let inv = spec.transform.inverse().unwrap();
            let p = Point::new(123.456, 789.012);
            let back = inv.apply(spec.transform.apply(p));
            assert!(p.distance(back) < 1e-9);
        }
    }
}
