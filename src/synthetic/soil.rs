//! Soil reflectance and micro-relief evaluated in world coordinates (mm): clods, crevices,
//! aggregates, stones, grain, tone and moisture.

use noise::{NoiseFn, Perlin};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::hash::{
    derive, floor_i64, hash2, mix64, nearest_lump, nearest_two_lumps, smoothstep, unit, unit_lo,
    value_noise,
};

/// Soil of one field: what stays between runs (clods, stones, colour).
#[derive(Clone, Debug)]
pub(crate) struct Soil {
    /// Reflectance (R, G, B, NIR) of dry, flat, average soil.
    base: [f32; 4],
    clod_mm: f64,
    clod_density: f64,
    clod_seed: u64,
    /// Amplitude of the domain warp, mm.
    warp: f64,
    /// How much of the field is crusted, 0 to 1.
    crust: f64,
    aggregate_mm: f64,
    aggregate_seed: u64,
    stone_cell_mm: f64,
    stone_probability: f64,
    stone_seed: u64,
    speckle_seed: u64,
    grain_seed: u64,
    tone: [Perlin; 3],
}

/// What changes between runs of a field: which patches are wet.
#[derive(Clone, Debug)]
pub(crate) struct Moisture {
    noise: [Perlin; 2],
    /// Fraction of the surface that is wet, roughly.
    wetness: f64,
}

/// Rotates `(x, y)` by a fixed angle so that layers do not share the lattice axes.
#[inline]
fn rotated(x: f64, y: f64, c: f64, s: f64) -> (f64, f64) {
    (c * x - s * y, s * x + c * y)
}

/// 32-bit seed for a `noise` generator, taken from the high bits of a 64-bit one.
fn seed32(seed: u64) -> u32 {
    (seed >> 32) as u32
}

impl Soil {
    pub(crate) fn new(field_seed: u64) -> Soil {
        let mut rng = ChaCha8Rng::seed_from_u64(derive(field_seed, "soil", 0));
        let red = rng.random_range(0.39..0.44_f32);
        let base = [
            red,
            red * rng.random_range(0.86..0.92),
            red * rng.random_range(0.72..0.8),
            // NDVI of bare soil ≈ 0.03 (DESIGN §5): NIR ≈ 1.06 × red.
            red * rng.random_range(1.02..1.06),
        ];
        Soil {
            base,
            clod_mm: rng.random_range(7.0..12.0),
            clod_density: rng.random_range(0.45..0.8),
            warp: rng.random_range(2.0..4.0),
            crust: rng.random_range(0.0..1.0),
            clod_seed: derive(field_seed, "clods", 0),
            aggregate_mm: rng.random_range(2.2..3.2),
            aggregate_seed: derive(field_seed, "aggregates", 0),
            stone_cell_mm: rng.random_range(22.0..34.0),
            stone_probability: rng.random_range(0.15..0.4),
            stone_seed: derive(field_seed, "stones", 0),
            speckle_seed: derive(field_seed, "speckle", 0),
            grain_seed: derive(field_seed, "grain", 0),
            tone: [0, 1, 2].map(|k| Perlin::new(seed32(derive(field_seed, "tone", k)))),
        }
    }

    /// Slowly varying terms at world `(x, y)` mm, meant to be sampled on a coarse grid and
    /// interpolated: brightness factor (tone and moisture), domain warp in x and y (mm) that
    /// makes clods irregular, and how crusted (cracked) the surface is, in [0, 1].
    pub(crate) fn low_frequency(&self, moisture: &Moisture, x: f64, y: f64) -> [f32; 4] {
        let (ax, ay) = rotated(x, y, 0.8, 0.6);
        let (bx, by) = rotated(x, y, 0.28, -0.96);
        let tone = 0.55 * self.tone[0].get([ax / 90.0, ay / 90.0])
            + 0.3 * self.tone[1].get([bx / 38.0, by / 38.0])
            + 0.15 * self.tone[2].get([ax / 17.0 + 31.7, ay / 17.0]);
        let m = 0.7 * moisture.noise[0].get([x / 320.0, y / 320.0])
            + 0.3 * moisture.noise[1].get([bx / 110.0, by / 110.0]);
        // Wet patches are darker in every band.
        let wet = smoothstep(0.3 - moisture.wetness, 0.55 - moisture.wetness, m);
        let warp_x = self.warp * self.tone[1].get([x / 13.0 + 57.1, y / 13.0 + 11.3]);
        let warp_y = self.warp * self.tone[2].get([x / 13.0 + 3.7, y / 13.0 + 91.9]);
        let c = self.tone[0].get([bx / 240.0 + 17.0, by / 240.0 + 5.0]);
        let crust = self.crust * smoothstep(0.05, 0.35, c);
        [
            ((1.0 + 0.55 * tone) * (1.0 - 0.28 * wet)) as f32,
            warp_x as f32,
            warp_y as f32,
            crust as f32,
        ]
    }

    /// Reflectance (R, G, B, NIR) and surface height (mm) at world `(x, y)` mm, given the
    /// interpolated warp and crust of [`Soil::low_frequency`]; without the brightness factor and
    /// without shading.
    #[inline]
    pub(crate) fn detail(&self, x: f64, y: f64, warp: [f32; 2], crust: f32) -> ([f32; 4], f32) {
        let crust = f64::from(crust);
        let wx = x + f64::from(warp[0]);
        let wy = y + f64::from(warp[1]);
        // Clods: rounded lumps of varying size around the points of a cellular pattern; some
        // cells hold none (fine soil). On crusted patches they flatten and crack.
        let (cx, cy) = (wx / self.clod_mm, wy / self.clod_mm);
        let (f1, f2, clod_hash) = nearest_two_lumps(cx, cy, self.clod_seed);
        let mixed = mix64(clod_hash);
        let present = unit(mixed) < self.clod_density;
        let r = 0.3 + 0.32 * unit_lo(mixed);
        let t = f1 / r;
        let clod_h = if present && t < 1.0 {
            (1.0 - t * t).sqrt()
        } else {
            0.0
        };
        let clod_tone = if present {
            1.0 + 0.4 * (unit(mix64(mixed)) - 0.5)
        } else {
            1.0
        };
        // Crust cracks between the clods, where there is crust.
        let crack = 1.0 - crust * 0.55 * (1.0 - smoothstep(0.0, 0.06, f2 - f1));

        // Aggregates: small crumbs everywhere.
        let (ax, ay) = rotated(wx, wy, 0.6, 0.8);
        let (af1, agg_hash) = nearest_lump(
            ax / self.aggregate_mm,
            ay / self.aggregate_mm,
            self.aggregate_seed,
        );
        let agg_mixed = mix64(agg_hash);
        let ar = 0.3 + 0.3 * unit_lo(agg_mixed);
        let at = af1 / ar;
        let agg_h = if unit(agg_mixed) < 0.8 && at < 1.0 {
            (1.0 - at * at).sqrt()
        } else {
            0.0
        };
        let agg_tone = 1.0 + 0.24 * (unit(mix64(agg_mixed)) - 0.5);

        // Grain and speckle at the pixel scale.
        let (gx, gy) = rotated(x, y, 0.96, 0.28);
        let grain = value_noise(gx / 0.9, gy / 0.9, self.grain_seed);
        let speck = unit(hash2(
            floor_i64(x / 0.35),
            floor_i64(y / 0.35),
            self.speckle_seed,
        ));
        let speckle = 1.0 + 0.12 * (speck - 0.5);

        // Cavities between lumps get less light.
        let occlusion = 0.72 + 0.28 * clod_h.max(0.8 * agg_h).max(crust);
        let k = clod_tone * agg_tone * crack * occlusion * speckle * (1.0 + 0.08 * grain);
        let mut refl = self.base.map(|c| c * k as f32);
        let mut height = (1.0 - 0.8 * crust) * self.clod_mm * 0.3 * clod_h
            + self.aggregate_mm * 0.28 * agg_h
            + 0.08 * grain;

        // Stones: at most one per stone cell, an ellipse well inside the cell.
        let sx = x / self.stone_cell_mm;
        let sy = y / self.stone_cell_mm;
        let (si, sj) = (floor_i64(sx), floor_i64(sy));
        let h = hash2(si, sj, self.stone_seed);
        let (si, sj) = (si as f64, sj as f64);
        if unit(h) < self.stone_probability {
            let h2 = mix64(h);
            let h3 = mix64(h2);
            let cxs = si + 0.3 + 0.4 * unit_lo(h);
            let cys = sj + 0.3 + 0.4 * unit(h2);
            let r = 0.04 + 0.16 * unit_lo(h2) * unit_lo(h2);
            let (ex, ey) = (sx - cxs, sy - cys);
            // The stone's ellipse lies within its circumscribed circle of radius r.
            let d2 = if ex * ex + ey * ey < r * r {
                let aspect = 0.55 + 0.45 * unit(h3);
                let (s, c) = (std::f64::consts::PI * unit_lo(h3)).sin_cos();
                let (dx, dy) = rotated(ex, ey, c, s);
                (dx / r).powi(2) + (dy / (r * aspect)).powi(2)
            } else {
                1.0
            };
            if d2 < 1.0 {
                let rim = smoothstep(1.0, 0.75, d2.sqrt());
                let lightness = 1.05 + 0.45 * unit(h3);
                let stone = [
                    self.base[0] * lightness as f32,
                    self.base[0] * (lightness * 0.95) as f32,
                    self.base[0] * (lightness * 0.86) as f32,
                    self.base[0] * (lightness * 1.02) as f32,
                ];
                let rim = rim as f32;
                let texture = (1.0 + 0.06 * grain) as f32;
                for (out, s) in refl.iter_mut().zip(stone) {
                    *out = *out * (1.0 - rim) + s * texture * rim;
                }
                let r_mm = r * self.stone_cell_mm;
                height += r_mm * 0.6 * (1.0 - d2).max(0.0).sqrt();
            }
        }
        (refl, height as f32)
    }
}

impl Moisture {
    pub(crate) fn new(run_seed: u64) -> Moisture {
        let mut rng = ChaCha8Rng::seed_from_u64(derive(run_seed, "moisture", 0));
        Moisture {
            noise: [0, 1].map(|k| Perlin::new(seed32(derive(run_seed, "moisture noise", k)))),
            wetness: rng.random_range(0.0..0.3),
        }
    }
}
