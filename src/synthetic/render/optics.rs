//! Light and lens of the synthetic camera: relief and leaf shading, cast shadows, the
//! illumination gain and the Gaussian blur of the optics.

use super::*;

/// Lambertian shading of the soil's micro-relief (heights in mm) under `light` (unit vector,
/// image axes), with some ambient light. Borders use one-sided differences.
pub(super) fn shade_relief(soil: &mut Planes, relief: &[f32], w: usize, h: usize, light: [f64; 3]) {
    let ambient = 0.4f32;
    let [lx, ly, lz] = light.map(|c| c as f32);
    let inv = 1.0 / (2.0 * GSD_MM_PER_PX as f32);
    for row in 0..h {
        let up = row.saturating_sub(1);
        let down = (row + 1).min(h - 1);
        for col in 0..w {
            let left = col.saturating_sub(1);
            let right = (col + 1).min(w - 1);
            let gx = (relief[row * w + right] - relief[row * w + left]) * inv;
            let gy = (relief[down * w + col] - relief[up * w + col]) * inv;
            let dot = (-gx * lx - gy * ly + lz) / ((gx * gx + gy * gy + 1.0).sqrt() * lz);
            let s = ambient + (1.0 - ambient) * dot.max(0.0);
            let i = row * w + col;
            for band in &mut soil.bands {
                band[i] *= s;
            }
        }
    }
}

/// Darkens leaves in the shadow of leaves above them: a leaf pixel is shaded by the share of
/// three points towards the sun (`to_sun`, a horizontal unit vector in image axes, at 0.5, 0.75
/// and 1 × `length_px`) that a later-drawn leaf covers.
pub(super) fn shade_leaves(
    veg: &mut Vegetation,
    w: usize,
    h: usize,
    to_sun: [f64; 2],
    length_px: f64,
) {
    let offsets: Vec<isize> = [0.5, 0.75, 1.0]
        .iter()
        .map(|f| {
            let dx = (to_sun[0] * length_px * f).round() as isize;
            let dy = (to_sun[1] * length_px * f).round() as isize;
            dy * w as isize + dx
        })
        .collect();
    let n = w * h;
    let mut factor = vec![1f32; n];
    for (i, &r) in veg.rank.iter().enumerate() {
        if r == 0 {
            continue;
        }
        let covered = offsets
            .iter()
            .filter(|&&o| {
                let q = i as isize + o;
                q >= 0 && (q as usize) < n && veg.rank[q as usize] > r
            })
            .count();
        factor[i] = 1.0 - 0.09 * covered as f32;
    }
    for band in &mut veg.color.bands {
        for (v, f) in band.iter_mut().zip(&factor) {
            *v *= f;
        }
    }
}

/// Darkens the soil under the plants' shadows: their coverage, shifted by `shift` px and
/// box-blurred with `radius` px (an integral image), times `strength`.
pub(super) fn cast_shadows(
    soil: &mut Planes,
    alpha: &[f32],
    w: usize,
    h: usize,
    shift: (isize, isize),
    radius: usize,
    strength: f32,
) {
    let sw = w + 1;
    let mut sat = vec![0f64; sw * (h + 1)];
    for row in 0..h {
        let mut acc = 0.0;
        for col in 0..w {
            acc += f64::from(alpha[row * w + col]);
            sat[(row + 1) * sw + col + 1] = sat[row * sw + col + 1] + acc;
        }
    }
    let r = radius as isize;
    let clamp_x = |x: isize| x.clamp(0, w as isize) as usize;
    let clamp_y = |y: isize| y.clamp(0, h as isize) as usize;
    for row in 0..h {
        let sy = row as isize - shift.1;
        let (y0, y1) = (clamp_y(sy - r), clamp_y(sy + r + 1));
        for col in 0..w {
            let sx = col as isize - shift.0;
            let (x0, x1) = (clamp_x(sx - r), clamp_x(sx + r + 1));
            let area = ((y1 - y0) * (x1 - x0)) as f64;
            if area <= 0.0 {
                continue;
            }
            let sum = sat[y1 * sw + x1] - sat[y0 * sw + x1] - sat[y1 * sw + x0] + sat[y0 * sw + x0];
            let s = (sum / area) as f32;
            if s > 0.0 {
                let k = 1.0 - strength * s.min(1.0);
                let i = row * w + col;
                for band in &mut soil.bands {
                    band[i] *= k;
                }
            }
        }
    }
}

/// Per-band gain and a mild vignetting towards the corners.
pub(super) fn apply_light(img: &mut Planes, w: usize, h: usize, gain: [f32; 4]) {
    let cx = w as f32 / 2.0;
    let cy = h as f32 / 2.0;
    let norm = 1.0 / (cx * cx + cy * cy);
    for row in 0..h {
        let dy = row as f32 + 0.5 - cy;
        for col in 0..w {
            let dx = col as f32 + 0.5 - cx;
            let v = 1.0 - 0.12 * (dx * dx + dy * dy) * norm;
            let i = row * w + col;
            for (band, g) in img.bands.iter_mut().zip(gain) {
                band[i] *= g * v;
            }
        }
    }
}

/// Normalised Gaussian taps for `sigma` px, radius ⌈3σ⌉ (at least 1, at most 12).
pub(super) fn gaussian_taps(sigma: f32) -> Vec<f32> {
    let sigma = sigma.max(0.05);
    let r = ((3.0 * sigma).ceil() as usize).clamp(1, 12);
    let mut k: Vec<f32> = (0..=2 * r)
        .map(|t| {
            let x = t as f32 - r as f32;
            (-x * x / (2.0 * sigma * sigma)).exp()
        })
        .collect();
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    k
}

/// Separable Gaussian blur, `sigma_x` along rows and `sigma_y` along columns (px), borders
/// clamped: the lens's point spread plus motion along the direction of travel.
pub(super) fn gaussian_blur(band: &mut [f32], w: usize, h: usize, sigma_x: f32, sigma_y: f32) {
    if w == 0 || h == 0 {
        return;
    }
    let kx = gaussian_taps(sigma_x);
    let rx = kx.len() / 2;
    let mut tmp = vec![0f32; band.len()];
    for (line, out) in band.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        for (col, o) in out.iter_mut().enumerate() {
            let mut acc = 0.0;
            if col >= rx && col + rx < w {
                for (kt, &v) in kx.iter().zip(&line[col - rx..=col + rx]) {
                    acc += kt * v;
                }
            } else {
                for (t, kt) in kx.iter().enumerate() {
                    let c = (col + t).saturating_sub(rx).min(w - 1);
                    acc += kt * line[c];
                }
            }
            *o = acc;
        }
    }
    let ky = gaussian_taps(sigma_y);
    let ry = ky.len() / 2;
    for row in 0..h {
        let out = &mut band[row * w..(row + 1) * w];
        out.fill(0.0);
        for (t, &kt) in ky.iter().enumerate() {
            let r = (row + t).saturating_sub(ry).min(h - 1);
            for (o, &v) in out.iter_mut().zip(&tmp[r * w..(r + 1) * w]) {
                *o += kt * v;
            }
        }
    }
}
