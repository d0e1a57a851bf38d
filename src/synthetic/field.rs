//! The world-space field: where every plant stands, and what its leaves look like in a given week.
//!
//! World coordinates here are millimetres in the field's local frame (the poses' metres × 1000).
//! A plant's genome (position, vigour, leaf angles and sizes) is drawn once per field; its leaves
//! in week `w` follow from the genome alone, so two runs of one field see the same plants with
//! the same SEPs, grown.

use std::f64::consts::{PI, TAU};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson, StandardNormal};

use super::hash::derive;
use crate::geometry::polygon_sep_of;

/// The golden angle, the divergence between successive leaves of a rosette.
const GOLDEN_ANGLE: f64 = 2.399_963_229_728_653;
/// Most leaves a sugar beet rosette carries (DESIGN §5: 2–12).
pub(crate) const MAX_BEET_LEAVES: usize = 12;

/// What grows at a plant position.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Species {
    SugarBeet,
    DicotWeed,
    GrassWeed,
}

impl Species {
    /// The class name in the dataset (DESIGN §3 default classes).
    pub(crate) fn class_name(self) -> &'static str {
        match self {
            Species::SugarBeet => "sugar_beet",
            Species::DicotWeed => "dicot_weed",
            Species::GrassWeed => "grass_weed",
        }
    }
}

/// One plant of the field.
#[derive(Clone, Debug)]
pub(crate) struct FieldPlant {
    /// Stable id (1-based, in order along the row); the annotation id in every frame and run.
    pub id: u64,
    pub species: Species,
    /// The stem emerging point, world mm. For grass weeds the area centroid of `polygon_mm`.
    pub sep_mm: [f64; 2],
    /// Emergence region of a grass weed, world mm, counter-clockwise, valid per DESIGN §4.1.
    pub polygon_mm: Option<Vec<[f64; 2]>>,
    /// Drawing order among plants (higher is drawn later, on top).
    pub z: f64,
    genome_seed: u64,
    /// Growth vigour, around 1.
    vigor: f64,
    /// Emergence delay in weeks.
    delay: f64,
}

/// How a leaf's surface is textured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum LeafTexture {
    /// Broad, crinkled blade with a midrib and lateral veins (beets, dicot weeds).
    Broad,
    /// Narrow grass blade with a keel and parallel veins.
    Grass,
}

/// One leaf in world mm: an (optional) petiole from `origin` along `angle`, then a blade.
///
/// In leaf coordinates (a along the axis from `origin`, b across it), the axis bends as
/// b = bend·a², the petiole spans a ∈ [start, start + petiole_len] and the blade the next
/// `blade_len`, with half-width `blade_w / 2 · profile(t)` at t ∈ [0, 1] along it, where
/// profile(t) ∝ t^p (1 − t)^q normalised to a maximum of 1.
#[derive(Clone, Debug)]
pub(crate) struct Leaf {
    pub origin: [f64; 2],
    pub angle: f64,
    pub start: f64,
    pub petiole_len: f64,
    pub petiole_w0: f64,
    pub petiole_w1: f64,
    pub blade_len: f64,
    pub blade_w: f64,
    pub bend: f64,
    pub p: f64,
    pub q: f64,
    /// Relative amplitude and number of waves of the blade margin.
    pub wave_amp: f64,
    pub wave_count: f64,
    pub wave_phase: f64,
    /// Reflectance (R, G, B, NIR) of blade and petiole, before shading and illumination.
    pub blade_color: [f32; 4],
    pub petiole_color: [f32; 4],
    pub texture: LeafTexture,
    /// Offset of this leaf in the shared texture noise, so leaves differ.
    pub tex_offset: [f64; 2],
    /// Spacing of lateral veins along the blade, mm.
    pub vein_spacing: f64,
    /// Overall brightness of the leaf (tilt to the light, age).
    pub shade: f32,
}

impl Leaf {
    /// Distance from `origin` to the tip along the axis, mm.
    pub(crate) fn length(&self) -> f64 {
        self.start + self.petiole_len + self.blade_len
    }

    /// Largest distance from the axis, mm (half-width plus the bend at the tip).
    pub(crate) fn half_span(&self) -> f64 {
        let l = self.length();
        0.5 * self.blade_w.max(self.petiole_w0) * (1.0 + self.wave_amp) + self.bend.abs() * l * l
    }
}

/// A field: its plants, sorted by id.
#[derive(Clone, Debug)]
pub(crate) struct Field {
    pub plants: Vec<FieldPlant>,
}

/// Field-level parameters drawn from the field's seed.
struct FieldLayout {
    beet_spacing_mm: f64,
    beet_phase_mm: f64,
    beet_gap_probability: f64,
    dicot_per_m2: f64,
    grass_per_m2: f64,
    y_half_mm: f64,
}

/// The field is generated in chunks of this length along the row, each from its own seed, so
/// that any stretch of it is the same whatever else is generated.
const CHUNK_MM: f64 = 1000.0;
/// Plant ids are `1000 · zigzag(chunk) + 1 + index within the chunk`.
const IDS_PER_CHUNK: u64 = 1000;

fn normal(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    let z: f64 = StandardNormal.sample(rng);
    z * sigma
}

/// Zigzag encoding of a chunk index: 0, −1, 1, −2, … → 0, 1, 2, 3, …
fn zigzag(c: i64) -> u64 {
    ((c << 1) ^ (c >> 63)) as u64
}

impl FieldLayout {
    fn new(seed: u64, y_half_mm: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(derive(seed, "layout", 0));
        let beet_spacing_mm = rng.random_range(175.0..215.0);
        FieldLayout {
            beet_spacing_mm,
            beet_phase_mm: rng.random_range(0.0..beet_spacing_mm),
            beet_gap_probability: rng.random_range(0.03..0.1),
            dicot_per_m2: rng.random_range(20.0..40.0),
            grass_per_m2: rng.random_range(6.0..14.0),
            y_half_mm,
        }
    }

    /// Sugar beets whose nominal place along the row falls in chunk `c`: one per spacing,
    /// jittered, with a few gaps.
    fn beets(&self, seed: u64, c: i64) -> Vec<[f64; 2]> {
        let sp = self.beet_spacing_mm;
        let k0 = ((c as f64 * CHUNK_MM - self.beet_phase_mm) / sp).ceil() as i64;
        let k1 = (((c + 1) as f64 * CHUNK_MM - self.beet_phase_mm) / sp).ceil() as i64;
        (k0..k1)
            .filter_map(|k| {
                let mut rng = ChaCha8Rng::seed_from_u64(derive(seed, "beet", k as u64));
                let gap = rng.random::<f64>() < self.beet_gap_probability;
                let x = self.beet_phase_mm + k as f64 * sp + normal(&mut rng, 11.0);
                let y = normal(&mut rng, 6.0);
                (!gap).then_some([x, y])
            })
            .collect()
    }

    /// Weeds of chunk `c`: Poisson counts over the chunk's strip, uniform positions, kept apart
    /// from the beets and from each other (an annotator cannot tell two SEPs a few millimetres
    /// apart). `near_beets` are the beets of this chunk and its neighbours.
    fn weeds(&self, seed: u64, c: i64, near_beets: &[[f64; 2]]) -> Vec<(Species, [f64; 2])> {
        let mut rng = ChaCha8Rng::seed_from_u64(derive(seed, "weeds", c as u64));
        let x0 = c as f64 * CHUNK_MM;
        let area_m2 = CHUNK_MM * 2.0 * self.y_half_mm * 1e-6;
        let mut placed: Vec<(Species, [f64; 2])> = Vec::new();
        for (species, density) in [
            (Species::GrassWeed, self.grass_per_m2),
            (Species::DicotWeed, self.dicot_per_m2),
        ] {
            let count = Poisson::new(density * area_m2)
                .map(|d| (d.sample(&mut rng) as usize).min(400))
                .unwrap_or(0);
            for _ in 0..count {
                for _attempt in 0..8 {
                    let p = [
                        x0 + rng.random_range(0.0..CHUNK_MM),
                        rng.random_range(-self.y_half_mm..=self.y_half_mm),
                    ];
                    let free = near_beets.iter().all(|q| far_apart(p, *q, species))
                        && placed.iter().all(|(_, q)| far_apart(p, *q, species));
                    if free {
                        placed.push((species, p));
                        break;
                    }
                }
            }
        }
        placed
    }
}

/// Whether a new plant of `species` at `p` keeps its distance from the SEP `q`.
fn far_apart(p: [f64; 2], q: [f64; 2], species: Species) -> bool {
    let gap = if species == Species::GrassWeed {
        35.0
    } else {
        25.0
    };
    (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) > gap * gap
}

impl Field {
    /// The plants of a field over (at least) `x_range_mm` along the row (the row runs along +x
    /// at y = 0), weeds within `y_half_mm` of it. Deterministic in `seed`; a plant is the same
    /// whatever range it was generated with.
    pub(crate) fn generate(seed: u64, x_range_mm: (f64, f64), y_half_mm: f64) -> Field {
        let layout = FieldLayout::new(seed, y_half_mm);
        let c0 = (x_range_mm.0 / CHUNK_MM).floor() as i64;
        let c1 = (x_range_mm.1 / CHUNK_MM).floor() as i64;
        let mut plants = Vec::new();
        for c in c0..=c1.max(c0) {
            plants.extend(chunk_plants(seed, &layout, c));
        }
        plants.sort_by_key(|p: &FieldPlant| p.id);
        Field { plants }
    }
}

/// The plants of chunk `c`, ids in order along the row.
fn chunk_plants(seed: u64, layout: &FieldLayout, c: i64) -> Vec<FieldPlant> {
    let beets = layout.beets(seed, c);
    let mut near_beets = layout.beets(seed, c - 1);
    near_beets.extend(&beets);
    near_beets.extend(layout.beets(seed, c + 1));
    // A weed too close to a weed of the previous chunk is dropped: the rule only looks back,
    // so each chunk still depends on its neighbours alone.
    let previous = layout.weeds(seed, c - 1, &{
        let mut b = layout.beets(seed, c - 2);
        b.extend(layout.beets(seed, c - 1));
        b.extend(&beets);
        b
    });
    let mut placed: Vec<(Species, [f64; 2])> =
        beets.iter().map(|&p| (Species::SugarBeet, p)).collect();
    placed.extend(
        layout
            .weeds(seed, c, &near_beets)
            .into_iter()
            .filter(|(species, p)| previous.iter().all(|(_, q)| far_apart(*p, *q, *species))),
    );
    placed.sort_by(|a, b| a.1[0].total_cmp(&b.1[0]).then(a.1[1].total_cmp(&b.1[1])));
    placed
        .into_iter()
        .enumerate()
        .map(|(index, (species, pos))| {
            let id = zigzag(c) * IDS_PER_CHUNK + index as u64 + 1;
            make_plant(seed, id, species, pos)
        })
        .collect()
}

fn make_plant(seed: u64, id: u64, species: Species, pos: [f64; 2]) -> FieldPlant {
    let mut prng = ChaCha8Rng::seed_from_u64(derive(seed, "plant", id));
    let genome_seed = prng.random::<u64>();
    let vigor = if prng.random::<f64>() < 0.1 {
        prng.random_range(0.6..0.8)
    } else {
        prng.random_range(0.85..1.2)
    };
    let delay = prng.random_range(0.0..0.6);
    let z = prng.random::<f64>();
    let (sep_mm, polygon_mm) = match species {
        Species::GrassWeed => {
            let polygon = emergence_polygon(&mut prng, pos);
            match polygon_sep_of(&polygon) {
                Ok(sep) => ([sep.centroid.x, sep.centroid.y], Some(polygon)),
                // Cannot happen for the star-shaped polygons drawn there; fall back to a
                // point plant rather than an invalid polygon.
                Err(_) => (pos, None),
            }
        }
        _ => (pos, None),
    };
    let species = if species == Species::GrassWeed && polygon_mm.is_none() {
        Species::DicotWeed
    } else {
        species
    };
    FieldPlant {
        id,
        species,
        sep_mm,
        polygon_mm,
        z,
        genome_seed,
        vigor,
        delay,
    }
}

/// A star-shaped polygon (vertices at increasing angles around `centre`, positive radii, hence
/// simple) around the emergence region of a grass weed, world mm.
fn emergence_polygon(rng: &mut ChaCha8Rng, centre: [f64; 2]) -> Vec<[f64; 2]> {
    let ra = rng.random_range(3.5..8.0);
    let rb = ra * rng.random_range(0.55..1.0);
    let rot = rng.random_range(0.0..PI);
    let n = rng.random_range(9..15usize);
    let (s, c) = rot.sin_cos();
    (0..n)
        .map(|k| {
            let a = TAU * (k as f64 + rng.random_range(-0.25..0.25)) / n as f64;
            let j = rng.random_range(0.85..1.12);
            let (ex, ey) = (ra * j * a.cos(), rb * j * a.sin());
            [centre[0] + c * ex - s * ey, centre[1] + s * ex + c * ey]
        })
        .collect()
}

/// Logistic-like growth: the fraction of its final length a leaf of `age` weeks has reached.
fn grown(age: f64, tau: f64) -> f64 {
    1.0 - (-age / tau).exp()
}

/// A colour scaled by `k` (all four bands) with a red/blue hue shift `h`.
fn tint(base: [f32; 4], k: f64, h: f64) -> [f32; 4] {
    let k = k as f32;
    let h = h as f32;
    [
        base[0] * k * (1.0 + 0.2 * h),
        base[1] * k,
        base[2] * k * (1.0 - 0.12 * h),
        base[3] * k * (1.0 + 0.04 * h),
    ]
}

/// Reflectances (R, G, B, NIR) of the plant parts.
const BEET_BLADE: [f32; 4] = [0.22, 0.38, 0.175, 0.63];
const BEET_PETIOLE: [f32; 4] = [0.28, 0.44, 0.23, 0.62];
const DICOT_GREY: [f32; 4] = [0.23, 0.35, 0.22, 0.58];
const DICOT_YELLOW: [f32; 4] = [0.23, 0.42, 0.13, 0.60];
const GRASS_BLADE: [f32; 4] = [0.22, 0.41, 0.15, 0.58];

impl FieldPlant {
    /// The leaves of this plant in week `week` after germination, oldest (lowest) first.
    pub(crate) fn leaves(&self, week: f64) -> Vec<Leaf> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.genome_seed);
        match self.species {
            Species::SugarBeet => self.beet_leaves(&mut rng, week),
            Species::DicotWeed => self.dicot_leaves(&mut rng, week),
            Species::GrassWeed => self.grass_leaves(&mut rng, week),
        }
    }

    fn beet_leaves(&self, rng: &mut ChaCha8Rng, week: f64) -> Vec<Leaf> {
        let phase = rng.random_range(0.0..TAU);
        let plant_k = rng.random_range(0.8..1.2);
        let plant_h = rng.random_range(-1.0..1.0);
        let interval = 0.42 / self.vigor.sqrt();
        let base_week = 2.3 + self.delay;
        let mut angle = phase;
        let mut leaves = Vec::new();
        for i in 0..MAX_BEET_LEAVES {
            // Every random number of a leaf is drawn whether or not the leaf exists yet, so
            // the genome does not depend on the week.
            let j_angle = normal(rng, 0.2);
            let j_len = rng.random_range(0.88..1.12);
            let j_width = rng.random_range(0.9..1.1);
            let petiole_fraction = rng.random_range(0.22..0.32);
            let bend = normal(rng, 0.0007);
            let leaf_k = rng.random_range(0.88..1.12);
            let leaf_h = rng.random_range(-0.5..0.5);
            let wave_phase = rng.random_range(0.0..TAU);
            let tex_offset = [rng.random_range(0.0..200.0), rng.random_range(0.0..200.0)];
            angle = match i {
                0 => phase,
                1 => phase + PI + j_angle * 0.5,
                _ => angle + GOLDEN_ANGLE + j_angle,
            };
            let emerge = base_week + interval * (i.saturating_sub(1)) as f64;
            let age = week - emerge;
            if age <= 0.0 {
                continue;
            }
            let lmax = self.vigor * (62.0 + 13.0 * i.min(6) as f64) * j_len;
            // Young leaves stand upright and look shorter from above.
            let upright = 0.55 + 0.45 * (age / 1.5).clamp(0.0, 1.0);
            let len = lmax * grown(age, 1.15) * upright;
            if len < 3.0 {
                continue;
            }
            let pf = petiole_fraction * (0.55 + 0.45 * (age / 2.0).clamp(0.0, 1.0));
            let start = 0.6;
            let petiole_len = (len - start) * pf;
            let blade_len = (len - start) * (1.0 - pf);
            let petiole_w0 = (0.065 * len).clamp(1.0, 6.0);
            // Old outer leaves darken and yellow a little.
            let age_h = (age - 2.5).max(0.0) * 0.25;
            let k = plant_k * leaf_k * (1.0 - 0.04 * (age - 2.5).max(0.0));
            leaves.push(Leaf {
                origin: self.sep_mm,
                angle,
                start,
                petiole_len,
                petiole_w0,
                petiole_w1: 0.7 * petiole_w0,
                blade_len,
                blade_w: blade_len * 0.68 * j_width,
                bend,
                p: 0.42,
                q: 0.75,
                wave_amp: 0.05,
                wave_count: 3.5,
                wave_phase,
                blade_color: tint(BEET_BLADE, k, plant_h * 0.6 + leaf_h * 0.3 + age_h),
                petiole_color: tint(BEET_PETIOLE, k, plant_h * 0.6 + leaf_h * 0.3),
                texture: LeafTexture::Broad,
                tex_offset,
                vein_spacing: (blade_len / 7.0).max(2.0),
                shade: 1.0,
            });
        }
        leaves
    }

    fn dicot_leaves(&self, rng: &mut ChaCha8Rng, week: f64) -> Vec<Leaf> {
        let grey = rng.random::<bool>();
        let n_max = rng.random_range(4..=8usize);
        let phase = rng.random_range(0.0..TAU);
        let size = rng.random_range(30.0..46.0) * self.vigor;
        let plant_k = rng.random_range(0.9..1.1);
        let plant_h = rng.random_range(-1.0..1.0);
        let (base, p, q, width, pf) = if grey {
            (DICOT_GREY, 0.6, 0.9, 0.72, 0.3)
        } else {
            (DICOT_YELLOW, 0.5, 0.55, 0.85, 0.22)
        };
        let mut leaves = Vec::new();
        for i in 0..n_max {
            let j_angle = normal(rng, 0.15);
            let j_len = rng.random_range(0.85..1.15);
            let bend = normal(rng, 0.002);
            let wave_phase = rng.random_range(0.0..TAU);
            let tex_offset = [rng.random_range(0.0..200.0), rng.random_range(0.0..200.0)];
            // Opposite pairs, each pair turned a quarter from the last (decussate).
            let pair = i / 2;
            let angle = phase + pair as f64 * PI / 2.0 + (i % 2) as f64 * PI + j_angle;
            let emerge = 2.0 + self.delay + 0.55 * pair as f64;
            let age = week - emerge;
            if age <= 0.0 {
                continue;
            }
            let len = size * (1.0 + 0.15 * pair as f64) * j_len * grown(age, 1.3);
            if len < 2.5 {
                continue;
            }
            let start = 0.4;
            let petiole_len = (len - start) * pf;
            let blade_len = (len - start) * (1.0 - pf);
            let petiole_w0 = (0.06 * len).clamp(0.6, 2.0);
            leaves.push(Leaf {
                origin: self.sep_mm,
                angle,
                start,
                petiole_len,
                petiole_w0,
                petiole_w1: 0.8 * petiole_w0,
                blade_len,
                blade_w: blade_len * width,
                bend,
                p,
                q,
                wave_amp: if grey { 0.1 } else { 0.02 },
                wave_count: 5.0,
                wave_phase,
                blade_color: tint(base, plant_k, plant_h),
                petiole_color: tint(base, plant_k * 1.1, plant_h),
                texture: LeafTexture::Broad,
                tex_offset,
                vein_spacing: (blade_len / 5.0).max(1.5),
                shade: 1.0,
            });
        }
        leaves
    }

    fn grass_leaves(&self, rng: &mut ChaCha8Rng, week: f64) -> Vec<Leaf> {
        let tillers = rng.random_range(1..=3usize);
        let plant_k = rng.random_range(0.9..1.1);
        let plant_h = rng.random_range(-1.0..1.0);
        // Tiller bases lie inside the emergence region: between the SEP and the polygon's
        // vertices, at most 60 % of the way out.
        let polygon = self.polygon_mm.as_deref().unwrap_or(&[]);
        let mut leaves = Vec::new();
        let spread = Normal::new(0.0, 0.5).ok();
        for t in 0..tillers {
            let toward = if polygon.is_empty() {
                self.sep_mm
            } else {
                polygon[rng.random_range(0..polygon.len())]
            };
            let f = rng.random_range(0.0..0.6);
            let base = [
                self.sep_mm[0] + f * (toward[0] - self.sep_mm[0]),
                self.sep_mm[1] + f * (toward[1] - self.sep_mm[1]),
            ];
            let dir = rng.random_range(0.0..TAU);
            let blades = rng.random_range(2..=4usize);
            for b in 0..blades {
                let da: f64 = spread.map(|d| d.sample(rng)).unwrap_or(0.0);
                let lmax = rng.random_range(60.0..130.0) * self.vigor;
                let width = rng.random_range(2.4..4.6) * self.vigor.sqrt();
                let bend = normal(rng, 0.004);
                let tex_offset = [rng.random_range(0.0..200.0), rng.random_range(0.0..200.0)];
                let emerge = 1.9 + self.delay + 0.35 * (b + t) as f64;
                let age = week - emerge;
                if age <= 0.0 {
                    continue;
                }
                let len = lmax * grown(age, 1.4);
                if len < 4.0 {
                    continue;
                }
                leaves.push(Leaf {
                    origin: base,
                    angle: dir + da + b as f64 * 0.9,
                    start: 0.0,
                    petiole_len: 0.0,
                    petiole_w0: 0.0,
                    petiole_w1: 0.0,
                    blade_len: len,
                    blade_w: width,
                    bend,
                    p: 0.18,
                    q: 1.0,
                    wave_amp: 0.0,
                    wave_count: 0.0,
                    wave_phase: 0.0,
                    blade_color: tint(GRASS_BLADE, plant_k, plant_h),
                    petiole_color: tint(GRASS_BLADE, plant_k, plant_h),
                    texture: LeafTexture::Grass,
                    tex_offset,
                    vein_spacing: 1.0,
                    shade: 1.0,
                });
            }
        }
        leaves
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn beets_grow_more_and_longer_leaves() {
        let field = Field::generate(5, (0.0, 3000.0), 250.0);
        let beets: Vec<_> = field
            .plants
            .iter()
            .filter(|p| p.species == Species::SugarBeet)
            .collect();
        assert!(beets.len() >= 10);
        for beet in beets {
            let w4 = beet.leaves(4.0);
            let w8 = beet.leaves(8.0);
            assert!((2..=MAX_BEET_LEAVES).contains(&w4.len()), "{}", w4.len());
            assert!((2..=MAX_BEET_LEAVES).contains(&w8.len()));
            assert!(w8.len() > w4.len());
            let reach = |l: &[Leaf]| l.iter().map(Leaf::length).fold(0.0, f64::max);
            assert!(reach(&w8) > reach(&w4));
        }
    }

    #[test]
    fn grass_polygons_are_valid_and_chunks_independent() {
        let field = Field::generate(9, (0.0, 4000.0), 250.0);
        let part = Field::generate(9, (1500.0, 2500.0), 250.0);
        for plant in &part.plants {
            let same = field
                .plants
                .iter()
                .find(|p| p.id == plant.id)
                .expect("same id");
            assert_eq!(same.sep_mm, plant.sep_mm);
        }
        for plant in &field.plants {
            if let Some(poly) = &plant.polygon_mm {
                let sep = polygon_sep_of(poly).expect("valid polygon");
                assert_eq!([sep.centroid.x, sep.centroid.y], plant.sep_mm);
            }
        }
        assert!(field.plants.iter().any(|p| p.species == Species::GrassWeed));
    }
}
