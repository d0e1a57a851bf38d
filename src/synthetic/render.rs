//! Rendering one frame from the world: soil, plants, shadows, light, blur and sensor noise.

use noise::NoiseFn;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::field::{FieldPlant, Leaf, LeafTexture};
use super::hash::smoothstep;
use super::plan::{SequencePlan, World};
use super::trajectory::Pose;
use super::{GSD_MM_PER_PX, SynthConfig, SynthError};
use crate::dataset::model::{FrameAnnotation, FrameStatus, ImageSize, Plant};
use crate::geometry::{Point, polygon_sep_of};

/// A plant whose SEP lies closer than this to the frame border is marked uncertain, px.
pub const BORDER_MARGIN_PX: f64 = 12.0;
/// A plant of which less than this fraction is visible (the rest hidden by other plants) is
/// marked uncertain.
pub const MIN_VISIBLE_FRACTION: f64 = 0.35;

/// One rendered frame, in memory.
#[derive(Clone, Debug)]
pub struct RenderedFrame {
    pub width: u32,
    pub height: u32,
    /// 8 or 16: samples run from 0 to 255 or to 65535.
    pub bit_depth: u8,
    /// R, G, B samples interleaved, row-major.
    pub rgb: Vec<u16>,
    /// NIR samples, row-major.
    pub nir: Vec<u16>,
    /// Per pixel, the id of the topmost plant covering at least half of it; 0 for soil.
    pub plant_mask: Vec<u32>,
    /// The frame's ground truth (status `done`), ids as in [`RenderedFrame::plant_mask`].
    pub annotation: FrameAnnotation,
    /// The pose the frame was rendered from.
    pub pose_true: Pose,
    /// The pose the run recorded (with position and heading errors).
    pub pose_recorded: Pose,
}

impl RenderedFrame {
    /// The largest sample value: 255 or 65535.
    pub fn max_value(&self) -> u16 {
        if self.bit_depth == 16 { u16::MAX } else { 255 }
    }
}

/// Renders frame `frame` of sequence `sequence` of `config` in memory, without touching the
/// disk. The result is identical to the files [`super::generate_dataset`] writes for it.
pub fn render_frame(
    config: &SynthConfig,
    sequence: &str,
    frame: usize,
) -> Result<RenderedFrame, SynthError> {
    let plan = super::plan::plan_one(config, sequence)?;
    if frame >= config.frames {
        return Err(SynthError::FrameOutOfRange {
            sequence: sequence.to_owned(),
            frame,
            frames: config.frames,
        });
    }
    Ok(render_planned(&plan, frame))
}

/// Image ↔ world (mm) for a nadir camera at `pose` (DESIGN §4.6 with h/f = the GSD).
#[derive(Clone, Copy, Debug)]
struct ImageCamera {
    tx: f64,
    ty: f64,
    cos: f64,
    sin: f64,
    cx: f64,
    cy: f64,
}

impl ImageCamera {
    fn new(pose: Pose, width: usize, height: usize) -> Self {
        let (sin, cos) = pose.yaw_rad.sin_cos();
        ImageCamera {
            tx: pose.x_m * 1e3,
            ty: pose.y_m * 1e3,
            cos,
            sin,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
        }
    }

    fn world(&self, u: f64, v: f64) -> [f64; 2] {
        let a = (u - self.cx) * GSD_MM_PER_PX;
        let b = (v - self.cy) * GSD_MM_PER_PX;
        [
            self.tx + self.cos * a - self.sin * b,
            self.ty + self.sin * a + self.cos * b,
        ]
    }

    fn image(&self, p: [f64; 2]) -> [f64; 2] {
        let dx = p[0] - self.tx;
        let dy = p[1] - self.ty;
        let a = self.cos * dx + self.sin * dy;
        let b = -self.sin * dx + self.cos * dy;
        [a / GSD_MM_PER_PX + self.cx, b / GSD_MM_PER_PX + self.cy]
    }
}

/// Four float planes (R, G, B, NIR), row-major.
struct Planes {
    bands: [Vec<f32>; 4],
}

impl Planes {
    fn new(n: usize) -> Self {
        Planes {
            bands: [vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]],
        }
    }
}

/// The vegetation layer: premultiplied colour, coverage and the topmost plant per pixel.
struct Vegetation {
    color: Planes,
    alpha: Vec<f32>,
    /// 1 + index into the frame's plant list; 0 for none.
    label: Vec<u32>,
    /// Drawing order of the topmost leaf (1-based), 0 for none: what lies above what.
    rank: Vec<u32>,
}

/// The NIR band's point spread is this much wider than the visible bands'.
const NIR_PSF_FACTOR: f32 = 1.2;

/// Rough width of the soil's coarse grid, px: the low-frequency factor is interpolated between.
const COARSE_PX: usize = 8;

pub(crate) fn render_planned(plan: &SequencePlan, k: usize) -> RenderedFrame {
    let w = plan.width as usize;
    let h = plan.height as usize;
    let n = w * h;
    let pose = plan.poses_true.get(k).copied().unwrap_or(Pose {
        x_m: 0.0,
        y_m: 0.0,
        yaw_rad: 0.0,
    });
    let pose_recorded = plan.poses_recorded.get(k).copied().unwrap_or(pose);
    let look = plan
        .looks
        .get(k)
        .copied()
        .unwrap_or(super::plan::FrameLook {
            gain: [1.0; 4],
            blur_sigma_px: 1.2,
            motion_sigma_px: 0.0,
            noise_seed: 0,
        });
    let cam = ImageCamera::new(pose, w, h);
    let world = &*plan.world;
    let week = f64::from(plan.week);

    // Light in image axes (x right, y down, z up), from the run's sun.
    let light_az = plan.sun_azimuth - pose.yaw_rad;
    let (lz, lh) = (50f64.to_radians().sin(), 50f64.to_radians().cos());
    let light = [lh * light_az.cos(), lh * light_az.sin(), lz];

    // Plants near the frame, drawn in their order.
    let centre = cam.world(w as f64 / 2.0, h as f64 / 2.0);
    let reach_mm = 0.5 * (w as f64).hypot(h as f64) * GSD_MM_PER_PX + 400.0;
    let mut plants: Vec<&FieldPlant> = world
        .field
        .plants
        .iter()
        .filter(|p| {
            (p.sep_mm[0] - centre[0]).abs() < reach_mm && (p.sep_mm[1] - centre[1]).abs() < reach_mm
        })
        .collect();
    plants.sort_by(|a, b| a.z.total_cmp(&b.z).then(a.id.cmp(&b.id)));
    let mut veg = Vegetation {
        color: Planes::new(n),
        alpha: vec![0.0; n],
        label: vec![0; n],
        rank: vec![0; n],
    };
    let mut drawn = vec![0u64; plants.len()];
    let mut rank = 0u32;
    for (index, plant) in plants.iter().enumerate() {
        let label = index as u32 + 1;
        for mut leaf in plant.leaves(week) {
            // Leaves facing the sun are a little brighter.
            leaf.shade *= (1.0 + 0.16 * (leaf.angle - plan.sun_azimuth).cos()) as f32;
            rank += 1;
            drawn[index] += raster_leaf(&leaf, world, &cam, (w, h), (label, rank), &mut veg);
        }
    }
    shade_leaves(
        &mut veg,
        w,
        h,
        [light[0] / lh, light[1] / lh],
        2.0 + 0.8 * week,
    );

    // Soil, only where it shows: not under opaque leaves (nor next to them, for the relief's
    // gradient).
    let mut visible_soil = vec![false; n];
    for row in 0..h {
        for col in 0..w {
            let open = |i: usize| veg.alpha.get(i).is_some_and(|&a| a < 0.999);
            let i = row * w + col;
            visible_soil[i] = open(i)
                || (col > 0 && open(i - 1))
                || (col + 1 < w && open(i + 1))
                || (row > 0 && open(i - w))
                || (row + 1 < h && open(i + w));
        }
    }
    let mut soil = Planes::new(n);
    let mut relief = vec![0f32; n];
    soil_pass(plan, &cam, (w, h), &visible_soil, &mut soil, &mut relief);
    shade_relief(&mut soil, &relief, w, h, light);
    drop(relief);

    // Shadows of the plants on the soil, away from the sun.
    let shadow_len_px = 4.0 + 1.6 * week;
    let shift = (
        (-light[0] / lh * shadow_len_px).round() as isize,
        (-light[1] / lh * shadow_len_px).round() as isize,
    );
    cast_shadows(
        &mut soil,
        &veg.alpha,
        w,
        h,
        shift,
        (2.0 + 0.6 * week) as usize,
        0.38,
    );

    // Composite, light, blur.
    let mut img = soil;
    for (band, veg_band) in img.bands.iter_mut().zip(&veg.color.bands) {
        for ((out, &v), &a) in band.iter_mut().zip(veg_band).zip(&veg.alpha) {
            *out = v + (1.0 - a) * *out;
        }
    }
    apply_light(&mut img, w, h, look.gain);
    // The lens's point spread (NIR a little wider: focus shift and deeper absorption in the
    // silicon) and motion along the row during the exposure, along image x.
    for (c, band) in img.bands.iter_mut().enumerate() {
        let psf = if c == 3 {
            NIR_PSF_FACTOR * look.blur_sigma_px
        } else {
            look.blur_sigma_px
        };
        gaussian_blur(band, w, h, psf.hypot(look.motion_sigma_px), psf);
    }

    // Sensor noise and quantization.
    let max = if plan.bit_depth == 16 { 65535.0 } else { 255.0 };
    let mut rng = ChaCha8Rng::seed_from_u64(look.noise_seed);
    let mut rgb = vec![0u16; 3 * n];
    let mut nir = vec![0u16; n];
    // Read noise and shot noise, as variances in units of the full scale.
    // About 1 DN at soil levels and 1.3 DN on bright NIR leaves, on the 8-bit scale.
    let read_var = (0.8f32 / 255.0).powi(2);
    let shot_gain = 3.1e-5f32;
    for i in 0..n {
        for c in 0..4 {
            let v = img.bands[c][i];
            let z = approx_normal(rng.next_u64());
            let noisy = v + z * (read_var + shot_gain * v.max(0.0)).sqrt();
            // Round half up without a library call (the value is non-negative).
            let q = (noisy.clamp(0.0, 1.0) * max + 0.5) as u16;
            if c < 3 {
                rgb[3 * i + c] = q;
            } else {
                nir[i] = q;
            }
        }
    }

    // Ground truth.
    let mut visible = vec![0u64; plants.len()];
    for &l in &veg.label {
        if let Some(v) = (l as usize).checked_sub(1).and_then(|i| visible.get_mut(i)) {
            *v += 1;
        }
    }
    let plant_mask: Vec<u32> = veg
        .label
        .iter()
        .map(|&l| {
            (l as usize)
                .checked_sub(1)
                .and_then(|i| plants.get(i))
                .map_or(0, |p| u32::try_from(p.id).unwrap_or(u32::MAX))
        })
        .collect();
    let mut annotation = FrameAnnotation::new(ImageSize {
        width: plan.width,
        height: plan.height,
    });
    annotation.status = FrameStatus::Done;
    for (index, plant) in plants.iter().enumerate() {
        if let Some(a) = annotate(
            plant,
            &cam,
            w,
            h,
            &veg.label,
            index,
            drawn[index],
            visible[index],
        ) {
            annotation.plants.push(a);
        }
    }
    annotation.plants.sort_by_key(|p| p.id);

    RenderedFrame {
        width: plan.width,
        height: plan.height,
        bit_depth: plan.bit_depth,
        rgb,
        nir,
        plant_mask,
        annotation,
        pose_true: pose,
        pose_recorded,
    }
}

/// A standard-normal-like number from 64 random bits: the sum of four 16-bit uniforms, centred
/// and scaled to unit variance (Irwin–Hall; its tails end at ±3.46, which sensor noise never
/// misses). Several times cheaper than an exact normal, and this runs four times per pixel.
#[inline]
fn approx_normal(bits: u64) -> f32 {
    let sum = (bits & 0xffff) + ((bits >> 16) & 0xffff) + ((bits >> 32) & 0xffff) + (bits >> 48);
    // Each part is uniform on [0, 65535]: mean 2 · 65535, variance 4 · 65536² / 12.
    (sum as i64 as f32 / 65535.0 - 2.0) * 3f32.sqrt()
}

/// The annotation of one plant in this frame, if its SEP lies inside it.
#[allow(clippy::too_many_arguments)]
fn annotate(
    plant: &FieldPlant,
    cam: &ImageCamera,
    w: usize,
    h: usize,
    label: &[u32],
    index: usize,
    drawn: u64,
    visible: u64,
) -> Option<Plant> {
    let class = plant.species.class_name();
    let (sep, polygon) = match &plant.polygon_mm {
        Some(poly_mm) => {
            let poly: Vec<[f64; 2]> = poly_mm.iter().map(|&p| cam.image(p)).collect();
            // The image of a valid polygon under a similarity is valid; the centroid is
            // re-derived in image space so that it is exactly what a loader derives.
            let sep = polygon_sep_of(&poly).ok()?.centroid;
            (sep, Some(poly))
        }
        None => (Point::from(cam.image(plant.sep_mm)), None),
    };
    if !(sep.x >= 0.0 && sep.y >= 0.0 && sep.x < w as f64 && sep.y < h as f64) {
        return None;
    }
    let mut out = Plant::point(plant.id, class, sep);
    out.polygon = polygon;
    let border = sep.x.min(sep.y).min(w as f64 - sep.x).min(h as f64 - sep.y);
    let fraction = if drawn == 0 {
        0.0
    } else {
        visible as f64 / drawn as f64
    };
    let at_sep = label
        .get(sep.y as usize * w + sep.x as usize)
        .copied()
        .unwrap_or(0);
    let sep_hidden = at_sep != 0 && at_sep != index as u32 + 1;
    if border < BORDER_MARGIN_PX {
        out.uncertain = true;
        out.note = Some("cut by the frame border".into());
    } else if fraction < MIN_VISIBLE_FRACTION || (sep_hidden && fraction < 0.6) {
        out.uncertain = true;
        out.note = Some("heavily occluded".into());
    }
    Some(out)
}

/// Soil reflectance and relief at every pixel where `visible` (zero elsewhere).
fn soil_pass(
    plan: &SequencePlan,
    cam: &ImageCamera,
    (w, h): (usize, usize),
    visible: &[bool],
    out: &mut Planes,
    relief: &mut [f32],
) {
    let world: &World = &plan.world;
    // Coarse grid of the low-frequency terms at every COARSE_PX-th pixel centre.
    let gw = w / COARSE_PX + 2;
    let gh = h / COARSE_PX + 2;
    let mut grid = vec![[1f32, 0.0, 0.0, 0.0]; gw * gh];
    for gj in 0..gh {
        for gi in 0..gw {
            let p = cam.world((gi * COARSE_PX) as f64 + 0.5, (gj * COARSE_PX) as f64 + 0.5);
            grid[gj * gw + gi] = world.soil.low_frequency(&plan.moisture, p[0], p[1]);
        }
    }
    let step_u = [cam.cos * GSD_MM_PER_PX, cam.sin * GSD_MM_PER_PX];
    let g = |i: usize, j: usize| {
        grid.get(j * gw + i)
            .copied()
            .unwrap_or([1.0, 0.0, 0.0, 0.0])
    };
    for row in 0..h {
        let gj = row / COARSE_PX;
        let fy = (row % COARSE_PX) as f32 / COARSE_PX as f32;
        let mut p = cam.world(0.5, row as f64 + 0.5);
        for col in 0..w {
            let i = row * w + col;
            if !visible.get(i).copied().unwrap_or(true) {
                p[0] += step_u[0];
                p[1] += step_u[1];
                continue;
            }
            let gi = col / COARSE_PX;
            let fx = (col % COARSE_PX) as f32 / COARSE_PX as f32;
            let (a, b, c, d) = (g(gi, gj), g(gi + 1, gj), g(gi, gj + 1), g(gi + 1, gj + 1));
            let mut low = [0f32; 4];
            for (k, l) in low.iter_mut().enumerate() {
                *l = (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy)
                    + (c[k] * (1.0 - fx) + d[k] * fx) * fy;
            }
            let (refl, height) = world.soil.detail(p[0], p[1], [low[1], low[2]], low[3]);
            for (band, r) in out.bands.iter_mut().zip(refl) {
                band[i] = r * low[0];
            }
            relief[i] = height;
            p[0] += step_u[0];
            p[1] += step_u[1];
        }
    }
}

/// Lambertian shading of the soil's micro-relief (heights in mm) under `light` (unit vector,
/// image axes), with some ambient light. Borders use one-sided differences.
fn shade_relief(soil: &mut Planes, relief: &[f32], w: usize, h: usize, light: [f64; 3]) {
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
fn shade_leaves(veg: &mut Vegetation, w: usize, h: usize, to_sun: [f64; 2], length_px: f64) {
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
fn cast_shadows(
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
fn apply_light(img: &mut Planes, w: usize, h: usize, gain: [f32; 4]) {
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
fn gaussian_taps(sigma: f32) -> Vec<f32> {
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
fn gaussian_blur(band: &mut [f32], w: usize, h: usize, sigma_x: f32, sigma_y: f32) {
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

/// A leaf's half-width profile t^p (1 − t)^q / max, tabulated at 64 steps over [0, 1].
/// Entries of a leaf's half-width table over t ∈ [0, 1] (one more than the steps).
const PROFILE_STEPS: usize = 128;

/// A leaf's half-width profile t^p (1 − t)^q / max times its margin's waves
/// 1 + amp · sin(2π · count · t + phase), tabulated (the per-pixel powers and sines were a
/// third of a late-season frame's time).
fn profile_table(p: f64, q: f64, wave: (f64, f64, f64)) -> [f32; PROFILE_STEPS + 1] {
    let (amp, count, phase) = wave;
    let tm = p / (p + q);
    let peak = tm.powf(p) * (1.0 - tm).powf(q);
    let mut lut = [0f32; PROFILE_STEPS + 1];
    for (k, v) in lut.iter_mut().enumerate() {
        let t = k as f64 / PROFILE_STEPS as f64;
        let waves = 1.0 + amp * (std::f64::consts::TAU * count * t + phase).sin();
        *v = (t.powf(p) * (1.0 - t).powf(q) / peak * waves) as f32;
    }
    lut
}

fn profile_at(lut: &[f32; PROFILE_STEPS + 1], t: f64) -> f64 {
    if !(0.0..1.0).contains(&t) {
        return 0.0;
    }
    let x = t * PROFILE_STEPS as f64;
    let i = x as usize;
    let f = x - i as f64;
    let a = f64::from(lut.get(i).copied().unwrap_or(0.0));
    let b = f64::from(lut.get(i + 1).copied().unwrap_or(0.0));
    a + (b - a) * f
}

/// Draws one leaf over the vegetation layer with anti-aliased edges; returns the number of
/// pixels it made `label`'s that were not before.
fn raster_leaf(
    leaf: &Leaf,
    world: &World,
    cam: &ImageCamera,
    (w, h): (usize, usize),
    (label, rank): (u32, u32),
    veg: &mut Vegetation,
) -> u64 {
    let length = leaf.length();
    let span = leaf.half_span() + 1.0;
    let (st, ct) = leaf.angle.sin_cos();
    let to_world = |a: f64, b: f64| {
        [
            leaf.origin[0] + ct * a - st * b,
            leaf.origin[1] + st * a + ct * b,
        ]
    };
    // Bounding box in the image.
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for (a, b) in [
        (leaf.start - 1.0, -span),
        (leaf.start - 1.0, span),
        (length + 1.0, -span),
        (length + 1.0, span),
    ] {
        let [u, v] = cam.image(to_world(a, b));
        u0 = u0.min(u);
        v0 = v0.min(v);
        u1 = u1.max(u);
        v1 = v1.max(v);
    }
    let col0 = u0.floor().max(0.0) as usize;
    let row0 = v0.floor().max(0.0) as usize;
    let col1 = (u1.ceil().max(0.0) as usize).min(w);
    let row1 = (v1.ceil().max(0.0) as usize).min(h);
    if col0 >= col1 || row0 >= row1 {
        return 0;
    }

    // Leaf coordinates (a, b) are affine in (col, row).
    let phi_c = cam.cos * ct + cam.sin * st; // cos(yaw − angle)
    let phi_s = cam.sin * ct - cam.cos * st; // sin(yaw − angle)
    let g = GSD_MM_PER_PX;
    let da_col = g * phi_c;
    let db_col = g * phi_s;
    let local = |u: f64, v: f64| {
        let p = cam.world(u, v);
        let dx = p[0] - leaf.origin[0];
        let dy = p[1] - leaf.origin[1];
        (ct * dx + st * dy, -st * dx + ct * dy)
    };

    let lut = profile_table(
        leaf.p,
        leaf.q,
        (leaf.wave_amp, leaf.wave_count, leaf.wave_phase),
    );
    let inv_g = 1.0 / g;
    let pl = leaf.petiole_len;
    let bl = leaf.blade_len.max(1e-6);
    let bw_half = 0.5 * leaf.blade_w;
    let mid_w = 0.25 + 0.015 * leaf.blade_w;
    let vein_w = 0.28;
    let mut newly = 0u64;
    for row in row0..row1 {
        let (mut a, mut b) = local(col0 as f64 + 0.5, row as f64 + 0.5);
        for col in col0..col1 {
            let (la, lb) = (a, b);
            a += da_col;
            b += db_col;
            let ar = la - leaf.start;
            if ar < -g || ar > pl + bl + g {
                continue;
            }
            let bb = lb - leaf.bend * la * la;
            let ab = bb.abs();
            let in_petiole = ar < pl;
            let (hw, t) = if in_petiole {
                let f = (ar / pl.max(1e-6)).clamp(0.0, 1.0);
                (
                    0.5 * (leaf.petiole_w0 + (leaf.petiole_w1 - leaf.petiole_w0) * f),
                    0.0,
                )
            } else {
                let t = (ar - pl) / bl;
                let mut hw = bw_half * profile_at(&lut, t);
                if pl > 0.0 && t < 0.2 {
                    hw = hw.max(0.5 * leaf.petiole_w1 * (1.0 - t / 0.2));
                }
                (hw, t)
            };
            let d_px = (ab - hw) * inv_g;
            let mut alpha = (0.5 - d_px).clamp(0.0, 1.0);
            if ar < 0.0 {
                alpha *= (0.5 + ar * inv_g).clamp(0.0, 1.0);
            }
            if alpha <= 0.0 {
                continue;
            }
            let s = (bb / hw.max(1e-6)).clamp(-1.0, 1.0);
            let nz = world
                .leaf_noise
                .get([la / 2.2 + leaf.tex_offset[0], lb / 2.2 + leaf.tex_offset[1]]);
            let sheen = if leaf.texture == LeafTexture::Broad && !in_petiole {
                world
                    .leaf_noise
                    .get([la / 7.0 + leaf.tex_offset[1], lb / 7.0 - leaf.tex_offset[0]])
            } else {
                0.0
            };
            let (col_rgbn, spec) = leaf_color(
                leaf,
                in_petiole,
                LeafPoint {
                    s,
                    t,
                    along: ar - pl,
                    bb,
                    nz,
                    sheen,
                },
                mid_w,
                vein_w,
            );
            let alpha = alpha as f32;
            let i = row * w + col;
            for (c, band) in veg.color.bands.iter_mut().enumerate() {
                let v = col_rgbn[c] + spec;
                band[i] = alpha * v + (1.0 - alpha) * band[i];
            }
            veg.alpha[i] = alpha + (1.0 - alpha) * veg.alpha[i];
            if alpha >= 0.5 {
                veg.rank[i] = rank;
                if veg.label[i] != label {
                    veg.label[i] = label;
                    newly += 1;
                }
            }
        }
    }
    newly
}

/// A bell of height 1 and width about that of exp(−x²), zero beyond |x| = √3, without a library
/// call: (1 − x²/3)³.
#[inline]
fn bump(x: f64) -> f64 {
    let u = (1.0 - x * x / 3.0).max(0.0);
    u * u * u
}

/// Where on a leaf a pixel lies.
struct LeafPoint {
    /// Across the leaf, −1 to 1.
    s: f64,
    /// Along the blade, 0 to 1.
    t: f64,
    /// Distance from the blade's base along the axis, mm.
    along: f64,
    /// Distance from the (bent) axis, mm.
    bb: f64,
    /// Fine surface noise (crinkles), about −0.7 to 0.7.
    nz: f64,
    /// Coarse surface noise (glossy patches).
    sheen: f64,
}

/// Colour (R, G, B, NIR) and specular glint of a leaf at `p`.
fn leaf_color(
    leaf: &Leaf,
    in_petiole: bool,
    p: LeafPoint,
    mid_w: f64,
    vein_w: f64,
) -> ([f32; 4], f32) {
    let LeafPoint {
        s,
        t,
        along,
        bb,
        nz,
        sheen,
    } = p;
    let shade = f64::from(leaf.shade);
    if in_petiole {
        let f = shade * (1.0 - 0.3 * s * s) * (1.0 + 0.05 * nz) + 0.06 * bump(s / 0.35);
        return (leaf.petiole_color.map(|c| c * f as f32), 0.0);
    }
    match leaf.texture {
        LeafTexture::Broad => {
            let mid = bump(bb / mid_w) * (1.0 - t);
            let q = (along - bb.abs() * 0.9) / leaf.vein_spacing;
            let fr = q - q.floor() - 0.5;
            let vein = bump(fr * leaf.vein_spacing / vein_w) * (1.0 - s * s);
            let cup = shade * (1.0 - 0.35 * s * s);
            let f = cup * (1.0 + 0.2 * nz) * (0.89 + 0.22 * t);
            let vis = f * (1.0 + 0.3 * mid + 0.1 * vein);
            // NIR light scatters through the leaf and between leaves: its crinkle shading is
            // softer than the visible bands'.
            let nir = cup * (1.0 + 0.12 * nz) * (0.92 + 0.16 * t) * (1.0 + 0.04 * mid);
            let spec = (0.06 * smoothstep(0.1, 0.5, sheen + 0.3 * nz) * (1.0 - s * s)) as f32;
            let c = leaf.blade_color;
            (
                [
                    c[0] * vis as f32,
                    c[1] * vis as f32,
                    c[2] * vis as f32,
                    c[3] * nir as f32,
                ],
                spec,
            )
        }
        LeafTexture::Grass => {
            let keel = bump(s / 0.2);
            let stripes = (s * 9.4).cos();
            let f = shade * (1.0 - 0.2 * s * s) * (1.0 + 0.04 * nz);
            let vis = f * (1.0 + 0.18 * keel + 0.03 * stripes);
            // Tips dry out a little: more red, less green.
            let dry = ((t - 0.8) / 0.2).clamp(0.0, 1.0) * 0.25;
            let c = leaf.blade_color;
            (
                [
                    c[0] * (vis * (1.0 + dry)) as f32,
                    c[1] * (vis * (1.0 - 0.3 * dry)) as f32,
                    c[2] * vis as f32,
                    c[3] * f as f32,
                ],
                0.0,
            )
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn camera_round_trip() {
        let cam = ImageCamera::new(
            Pose {
                x_m: 1.5,
                y_m: -0.02,
                yaw_rad: 0.3,
            },
            1296,
            966,
        );
        let p = cam.world(10.25, 900.5);
        let q = cam.image(p);
        assert!((q[0] - 10.25).abs() < 1e-9 && (q[1] - 900.5).abs() < 1e-9);
        let c = cam.world(648.0, 483.0);
        assert!((c[0] - 1500.0).abs() < 1e-9 && (c[1] + 20.0).abs() < 1e-9);
    }

    #[test]
    fn blur_keeps_the_level_and_spreads_an_impulse_by_sigma() {
        let (w, h) = (41, 33);
        let mut flat = vec![0.4f32; w * h];
        gaussian_blur(&mut flat, w, h, 1.6, 1.2);
        assert!(flat.iter().all(|&v| (v - 0.4).abs() < 1e-5));
        let mut spot = vec![0f32; w * h];
        spot[16 * w + 20] = 1.0;
        gaussian_blur(&mut spot, w, h, 1.6, 1.2);
        let (mut sum, mut vx, mut vy) = (0f64, 0f64, 0f64);
        for (i, &v) in spot.iter().enumerate() {
            let (dx, dy) = ((i % w) as f64 - 20.0, (i / w) as f64 - 16.0);
            sum += f64::from(v);
            vx += f64::from(v) * dx * dx;
            vy += f64::from(v) * dy * dy;
        }
        assert!((sum - 1.0).abs() < 1e-5, "{sum}");
        assert!((vx.sqrt() - 1.6).abs() < 0.02, "{}", vx.sqrt());
        assert!((vy.sqrt() - 1.2).abs() < 0.02, "{}", vy.sqrt());
    }

    #[test]
    fn profile_peaks_at_one() {
        let lut = profile_table(0.42, 0.75, (0.0, 0.0, 0.0));
        let max = lut.iter().copied().fold(0.0, f32::max);
        assert!((max - 1.0).abs() < 0.01);
        assert_eq!(profile_at(&lut, 1.0), 0.0);
        assert_eq!(profile_at(&lut, -0.1), 0.0);
    }
}
