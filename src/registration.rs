//! The image shift between two frames of a sequence, by phase correlation of their NIR channels.
//!
//! Consecutive frames are taken along a crop row and overlap, so the content of one frame
//! reappears in the next, translated. [`estimate_shift`] finds that translation: both images are
//! downsampled by area averaging (by 4 unless told otherwise: fast, and plenty for placing
//! copied SEPs near their plants), their mean removed, tapered to zero at the borders by a Tukey
//! window, and the peak of the inverse FFT of their normalised cross-power spectrum located with
//! sub-pixel refinement (a parabola through the peak and its two neighbours on each axis).
//! NIR suits this best: vegetation is bright on dark soil.

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

/// Downsampling factor that [`estimate_shift`] uses.
pub const DEFAULT_DOWNSAMPLE: usize = 4;

/// Below this peak-to-mean ratio the estimate is not to be trusted. Measured on synthetic field
/// frames at 1/4: unrelated frames or noise give 12–14, consecutive frames of a sequence (about
/// 50 % overlap) 90–220.
pub const MIN_CONFIDENCE: f64 = 40.0;

/// Fraction of each side over which the window tapers from 1 to 0.
const TAPER_FRACTION: f64 = 0.1;

/// ε of the regularised normalisation of the cross-power spectrum, relative to its largest
/// magnitude.
const REGULARISATION: f32 = 1e-3;

/// Smallest downsampled side length that phase correlation is attempted on.
const MIN_SIDE: usize = 8;

/// How the content of one frame moved in the next, in full-resolution pixels: the content at
/// `p` in `prev` is at `p + (dx_px, dy_px)` in `next`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Shift {
    pub dx_px: f64,
    pub dy_px: f64,
    /// Peak-to-mean ratio of the correlation surface (peak over the mean absolute value):
    /// larger is surer; see [`MIN_CONFIDENCE`]. Zero when no estimate could be made.
    pub confidence: f64,
}

impl Shift {
    /// No shift, with full confidence (e.g. for copying without registration).
    pub const NONE: Shift = Shift {
        dx_px: 0.0,
        dy_px: 0.0,
        confidence: f64::INFINITY,
    };

    pub fn is_confident(&self) -> bool {
        self.confidence >= MIN_CONFIDENCE
    }
}

/// The shift from `prev` to `next`, two single-channel images of `width × height` pixels in
/// row-major order, on a copy downsampled by [`DEFAULT_DOWNSAMPLE`].
///
/// Contract: shifts up to (nearly) the full width and height are found, as long as the frames
/// share enough content; non-finite pixel values count as 0; images whose lengths do not match
/// `width × height`, or that are too small, give a zero shift with confidence 0.
pub fn estimate_shift(prev: &[f32], next: &[f32], width: usize, height: usize) -> Shift {
    estimate_shift_downsampled(prev, next, width, height, DEFAULT_DOWNSAMPLE)
}

/// [`estimate_shift`] with a chosen downsampling factor (1: full resolution). A factor that
/// would leave fewer than 8 pixels on a side is lowered.
pub fn estimate_shift_downsampled(
    prev: &[f32],
    next: &[f32],
    width: usize,
    height: usize,
    factor: usize,
) -> Shift {
    let Some(len) = width.checked_mul(height) else {
        return Shift::default();
    };
    if prev.len() != len || next.len() != len {
        return Shift::default();
    }
    let mut factor = factor.max(1);
    while factor > 1 && (width / factor < MIN_SIDE || height / factor < MIN_SIDE) {
        factor -= 1;
    }
    let (w, h) = (width / factor, height / factor);
    if w < 2 || h < 2 {
        return Shift::default();
    }
    let a = prepared(prev, width, factor, w, h);
    let b = prepared(next, width, factor, w, h);
    let Some((sx, sy, confidence)) = phase_correlation(a, b, w, h) else {
        return Shift::default();
    };
    // DESIGN §2: downsampling by k maps p to p / k, so a shift scales by k.
    let k = factor as f64;
    Shift {
        dx_px: sx * k,
        dy_px: sy * k,
        confidence,
    }
}

/// Downsamples by block averaging (partial blocks at the right and bottom are dropped), removes
/// the mean and applies the window, as complex numbers for the FFT.
fn prepared(image: &[f32], width: usize, factor: usize, w: usize, h: usize) -> Vec<Complex<f32>> {
    let mut small = vec![0.0f64; w * h];
    let scale = 1.0 / (factor * factor) as f64;
    for (row, out_row) in small.chunks_exact_mut(w).enumerate() {
        for dy in 0..factor {
            let start = (row * factor + dy) * width;
            let line = &image[start..start + w * factor];
            for (out, block) in out_row.iter_mut().zip(line.chunks_exact(factor)) {
                *out += block
                    .iter()
                    .map(|&v| if v.is_finite() { f64::from(v) } else { 0.0 })
                    .sum::<f64>();
            }
        }
    }
    let mean = small.iter().sum::<f64>() * scale / (w * h) as f64;
    let wx = tukey(w);
    let wy = tukey(h);
    small
        .chunks_exact(w)
        .zip(&wy)
        .flat_map(|(line, &fy)| {
            line.iter()
                .zip(&wx)
                .map(move |(&v, &fx)| Complex::new(((v * scale - mean) * fx * fy) as f32, 0.0))
        })
        .collect()
}

/// A Tukey (tapered cosine) window: 1 in the middle, falling to 0 over `TAPER_FRACTION` of the
/// length at each end. A Hann window would weight the middle only, but between frames of a row
/// the shared content lies towards opposite sides of the two images.
fn tukey(n: usize) -> Vec<f64> {
    let taper = ((n as f64) * TAPER_FRACTION).max(1.0);
    (0..n)
        .map(|i| {
            let from_edge = (i as f64 + 0.5).min(n as f64 - i as f64 - 0.5);
            if from_edge >= taper {
                1.0
            } else {
                0.5 - 0.5 * (std::f64::consts::PI * from_edge / taper).cos()
            }
        })
        .collect()
}

/// Phase correlation of two prepared `w × h` images, zero-padded: the sub-pixel shift from `a`
/// to `b` in their pixels and the peak-to-mean ratio. `None` when either image has no structure.
fn phase_correlation(
    a: Vec<Complex<f32>>,
    b: Vec<Complex<f32>>,
    w: usize,
    h: usize,
) -> Option<(f64, f64, f64)> {
    let (pw, ph) = (fast_len(2 * w), fast_len(2 * h));
    let mut a = padded(&a, w, pw, ph);
    let b_padded = padded(&b, w, pw, ph);
    let mut planner = FftPlanner::<f32>::new();
    fft_2d(&mut planner, &mut a, pw, ph, false);
    let mut b = b_padded;
    fft_2d(&mut planner, &mut b, pw, ph, false);
    // Cross-power spectrum of b against a, normalised to unit magnitude: its inverse peaks at
    // the shift. The normalisation is regularised (|c| + ε·max|c|), so that frequencies that
    // carry next to no energy in these images (numerical noise, the window's own spectrum)
    // do not drown the peak: without it smooth scenes lock onto a zero shift.
    for (fa, fb) in a.iter_mut().zip(&b) {
        *fa = fb * fa.conj();
    }
    let max_norm = a.iter().map(|c| c.norm()).fold(0.0f32, f32::max);
    if !(max_norm > 0.0 && max_norm.is_finite()) {
        return None;
    }
    let epsilon = REGULARISATION * max_norm;
    for c in a.iter_mut() {
        *c /= c.norm() + epsilon;
    }
    fft_2d(&mut planner, &mut a, pw, ph, true);
    let surface: Vec<f64> = a.iter().map(|c| f64::from(c.re)).collect();
    let (peak_index, peak) = surface
        .iter()
        .copied()
        .enumerate()
        .max_by(|x, y| x.1.total_cmp(&y.1))?;
    let mean_abs = surface.iter().map(|v| v.abs()).sum::<f64>() / surface.len() as f64;
    if !(peak > 0.0 && mean_abs > 0.0) {
        return None;
    }
    let (px, py) = (peak_index % pw, peak_index / pw);
    let at = |x: usize, y: usize| surface[y * pw + x];
    let left = at((px + pw - 1) % pw, py);
    let right = at((px + 1) % pw, py);
    let up = at(px, (py + ph - 1) % ph);
    let down = at(px, (py + 1) % ph);
    let sx = signed(px, pw) + parabola_offset(left, peak, right);
    let sy = signed(py, ph) + parabola_offset(up, peak, down);
    Some((sx, sy, peak / mean_abs))
}

/// A `w`-wide image in the top-left corner of a `pw × ph` buffer of zeros.
fn padded(image: &[Complex<f32>], w: usize, pw: usize, ph: usize) -> Vec<Complex<f32>> {
    let mut out = vec![Complex::new(0.0, 0.0); pw * ph];
    for (row, line) in out.chunks_exact_mut(pw).zip(image.chunks_exact(w)) {
        row[..w].copy_from_slice(line);
    }
    out
}

/// The smallest length ≥ `n` whose only prime factors are 2, 3 and 5 (fast FFT sizes).
fn fast_len(n: usize) -> usize {
    (n.max(1)..)
        .find(|&m| {
            let mut m = m;
            for p in [2, 3, 5] {
                while m % p == 0 {
                    m /= p;
                }
            }
            m == 1
        })
        .unwrap_or(n)
}

/// An index of the (padded, so linear) correlation as a signed shift: indices past the middle
/// are negative shifts.
fn signed(index: usize, n: usize) -> f64 {
    if index > n / 2 {
        index as f64 - n as f64
    } else {
        index as f64
    }
}

/// Vertex of the parabola through (-1, l), (0, c), (1, r), clamped to half a pixel.
fn parabola_offset(l: f64, c: f64, r: f64) -> f64 {
    let denominator = l - 2.0 * c + r;
    if denominator >= 0.0 {
        return 0.0;
    }
    (0.5 * (l - r) / denominator).clamp(-0.5, 0.5)
}

/// In-place 2-D FFT of a row-major `w × h` buffer (unnormalised both ways; only the peak's
/// position and the ratio matter here).
fn fft_2d(
    planner: &mut FftPlanner<f32>,
    data: &mut [Complex<f32>],
    w: usize,
    h: usize,
    inverse: bool,
) {
    let (row_fft, col_fft) = if inverse {
        (planner.plan_fft_inverse(w), planner.plan_fft_inverse(h))
    } else {
        (planner.plan_fft_forward(w), planner.plan_fft_forward(h))
    };
    let scratch_len = row_fft
        .get_inplace_scratch_len()
        .max(col_fft.get_inplace_scratch_len());
    let mut scratch = vec![Complex::new(0.0, 0.0); scratch_len];
    row_fft.process_with_scratch(data, &mut scratch);
    let mut columns = vec![Complex::new(0.0, 0.0); w * h];
    for (y, line) in data.chunks_exact(w).enumerate() {
        for (x, &v) in line.iter().enumerate() {
            columns[x * h + y] = v;
        }
    }
    col_fft.process_with_scratch(&mut columns, &mut scratch);
    for (x, column) in columns.chunks_exact(h).enumerate() {
        for (y, &v) in column.iter().enumerate() {
            data[y * w + x] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A field-like image: bright Gaussian blobs (plants) on a dark background, evaluated at
    /// pixel centres for the scene translated by (dx, dy), so sub-pixel shifts are exact.
    fn scene(width: usize, height: usize, dx: f64, dy: f64, seed: u64) -> Vec<f32> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let blobs: Vec<(f64, f64, f64, f64)> = (0..80)
            .map(|_| {
                (
                    rng.random_range(-200.0..width as f64 + 200.0),
                    rng.random_range(-200.0..height as f64 + 200.0),
                    rng.random_range(4.0..30.0),
                    rng.random_range(0.3..1.0),
                )
            })
            .collect();
        let mut image = vec![0.0f32; width * height];
        for (i, v) in image.iter_mut().enumerate() {
            let x = (i % width) as f64 + 0.5 - dx;
            let y = (i / width) as f64 + 0.5 - dy;
            let mut sum = 0.1;
            for &(bx, by, r, a) in &blobs {
                let d2 = (x - bx).powi(2) + (y - by).powi(2);
                if d2 < 16.0 * r * r {
                    sum += a * (-d2 / (2.0 * r * r)).exp();
                }
            }
            *v = sum as f32;
        }
        image
    }

    #[test]
    fn recovers_known_shifts() {
        let (w, h) = (320, 240);
        let prev = scene(w, h, 0.0, 0.0, 7);
        for &(dx, dy) in &[(0.0, 0.0), (37.0, -12.0), (-61.5, 20.25), (90.0, 3.0)] {
            let next = scene(w, h, dx, dy, 7);
            for factor in [1, 2, 4] {
                let s = estimate_shift_downsampled(&prev, &next, w, h, factor);
                // Content entering and leaving the frame biases the peak by up to about 2 px.
                let tolerance = 3.0;
                assert!(
                    (s.dx_px - dx).abs() <= tolerance && (s.dy_px - dy).abs() <= tolerance,
                    "factor {factor}: expected ({dx}, {dy}), got {s:?}"
                );
                // Ratios grow with the image size: these small images peak lower than full frames
                // (see MIN_CONFIDENCE), and far above unrelated ones (next test).
                assert!(s.confidence > 25.0, "factor {factor}: {s:?}");
            }
        }
    }

    #[test]
    fn unrelated_images_have_low_confidence() {
        let (w, h) = (320, 240);
        let a = scene(w, h, 0.0, 0.0, 1);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let noise: Vec<f32> = (0..w * h).map(|_| rng.random_range(0.0..1.0)).collect();
        let s = estimate_shift(&a, &noise, w, h);
        assert!(!s.is_confident() && s.confidence < 20.0, "{s:?}");
    }

    #[test]
    fn bad_input_gives_no_estimate() {
        let a = vec![1.0f32; 100];
        assert_eq!(estimate_shift(&a, &a[..99], 10, 10), Shift::default());
        assert_eq!(estimate_shift(&a, &a, 10, 11), Shift::default());
        assert_eq!(estimate_shift(&[], &[], 0, 0), Shift::default());
        // Flat images have no structure to correlate.
        assert_eq!(estimate_shift(&a, &a, 10, 10).confidence, 0.0);
        let b = vec![f32::NAN; 100];
        let s = estimate_shift(&b, &a, 10, 10);
        assert!(s.dx_px.is_finite() && s.dy_px.is_finite());
    }

    #[test]
    fn window_is_symmetric_and_flat_in_the_middle() {
        let win = tukey(40);
        for i in 0..20 {
            assert!((win[i] - win[39 - i]).abs() < 1e-12);
        }
        assert_eq!(win[20], 1.0);
        assert!(win[0] > 0.0 && win[0] < 0.1);
    }
}
