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
mod leaf;
mod optics;

use leaf::*;
use optics::*;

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
