//! One leaf of a rosette rastered into the vegetation planes: its outline profile, its
//! colour in R, G, B and NIR, and its texture.

use super::*;

/// A leaf's half-width profile t^p (1 − t)^q / max, tabulated at 64 steps over [0, 1].
/// Entries of a leaf's half-width table over t ∈ [0, 1] (one more than the steps).
pub(super) const PROFILE_STEPS: usize = 128;

/// A leaf's half-width profile t^p (1 − t)^q / max times its margin's waves
/// 1 + amp · sin(2π · count · t + phase), tabulated (the per-pixel powers and sines were a
/// third of a late-season frame's time).
pub(super) fn profile_table(p: f64, q: f64, wave: (f64, f64, f64)) -> [f32; PROFILE_STEPS + 1] {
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

pub(super) fn profile_at(lut: &[f32; PROFILE_STEPS + 1], t: f64) -> f64 {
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
pub(super) fn raster_leaf(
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
pub(super) fn bump(x: f64) -> f64 {
    let u = (1.0 - x * x / 3.0).max(0.0);
    u * u * u
}

/// Where on a leaf a pixel lies.
pub(super) struct LeafPoint {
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
pub(super) fn leaf_color(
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
