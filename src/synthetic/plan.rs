//! From a configuration to what each sequence shows: its field, its path and its light.

use std::collections::BTreeMap;
use std::sync::Arc;

use noise::Perlin;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::field::Field;
use super::hash::{derive, fnv1a};
use super::soil::{Moisture, Soil};
use super::trajectory::{Pose, PoseErrors, recorded_path, true_path};
use super::{GSD_MM_PER_PX, SynthConfig, SynthError};

/// Margin of the field beyond the frames' footprints, mm: the largest plant reaches this far.
const FIELD_MARGIN_MM: f64 = 500.0;
/// Weeds grow within this distance of the row, mm (the frames see about ±145 mm).
const WEED_STRIP_HALF_MM: f64 = 300.0;

/// A sequence id split into its letters and its weeks after germination.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct SequenceId {
    pub letters: String,
    pub week: u32,
}

/// Parses `A-W4` (or `A_W4`): letters or digits, a dash or underscore, `W` and the weeks.
pub(crate) fn parse_sequence_id(id: &str) -> Result<SequenceId, SynthError> {
    let bad = || SynthError::BadSequenceId(id.to_owned());
    let (letters, rest) = id.split_once(['-', '_']).ok_or_else(bad)?;
    let digits = rest.strip_prefix(['W', 'w']).ok_or_else(bad)?;
    if letters.is_empty()
        || !letters.chars().all(|c| c.is_ascii_alphanumeric())
        || digits.is_empty()
        || !digits.chars().all(|c| c.is_ascii_digit())
    {
        return Err(bad());
    }
    let week: u32 = digits.parse().map_err(|_| bad())?;
    if !(1..=20).contains(&week) {
        return Err(bad());
    }
    Ok(SequenceId {
        letters: letters.to_owned(),
        week,
    })
}

/// Everything about a field that all its runs share.
#[derive(Debug)]
pub(crate) struct World {
    pub field: Field,
    pub soil: Soil,
    /// Texture noise of leaf surfaces (each leaf reads it at its own offset).
    pub leaf_noise: Perlin,
}

/// Per-frame look: illumination, blur and the seed of the sensor noise.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FrameLook {
    /// Gain per band (R, G, B, NIR): exposure, passing clouds, white balance.
    pub gain: [f32; 4],
    /// Standard deviation of the lens's point spread in the visible bands, px.
    pub blur_sigma_px: f32,
    /// Motion blur along the direction of travel (image x) during the exposure, as a standard
    /// deviation, px.
    pub motion_sigma_px: f32,
    pub noise_seed: u64,
}

/// One sequence, ready to render any of its frames.
#[derive(Debug)]
pub(crate) struct SequencePlan {
    pub id: String,
    pub field_name: String,
    pub week: u32,
    /// 1-based index of this run among the runs of its field, in configuration order.
    pub run: usize,
    pub world: Arc<World>,
    pub moisture: Moisture,
    /// Sun azimuth in the world frame (rad); shadows fall the other way.
    pub sun_azimuth: f64,
    pub poses_true: Vec<Pose>,
    pub poses_recorded: Vec<Pose>,
    /// How the recorded poses' errors were drawn.
    pub pose_errors: PoseErrors,
    pub looks: Vec<FrameLook>,
    pub width: u32,
    pub height: u32,
    pub bit_depth: u8,
}

/// Distance between consecutive frames along the row, metres.
pub(crate) fn step_m(config: &SynthConfig) -> f64 {
    (1.0 - config.overlap) * f64::from(config.width) * GSD_MM_PER_PX * 1e-3
}

pub(crate) fn validate(config: &SynthConfig) -> Result<Vec<SequenceId>, SynthError> {
    if config.sequences.is_empty() {
        return Err(SynthError::Config("no sequences are listed".into()));
    }
    if config.frames == 0 || config.frames > 1_000_000 {
        return Err(SynthError::Config(format!(
            "frames per sequence must be 1 to 1000000, not {}",
            config.frames
        )));
    }
    if config.bit_depth != 8 && config.bit_depth != 16 {
        return Err(SynthError::Config(format!(
            "bit depth must be 8 or 16, not {}",
            config.bit_depth
        )));
    }
    if !(16..=8192).contains(&config.width) || !(16..=8192).contains(&config.height) {
        return Err(SynthError::Config(format!(
            "frame size must be 16 to 8192 pixels a side, not {}×{}",
            config.width, config.height
        )));
    }
    if !(0.0..=0.9).contains(&config.overlap) {
        return Err(SynthError::Config(format!(
            "overlap must be 0 to 0.9, not {}",
            config.overlap
        )));
    }
    let mut ids = Vec::new();
    for (k, id) in config.sequences.iter().enumerate() {
        if config.sequences[..k].contains(id) {
            return Err(SynthError::DuplicateSequence(id.clone()));
        }
        ids.push(parse_sequence_id(id)?);
    }
    for (field, density) in &config.weeds_per_m2 {
        if !(density.is_finite() && (0.0..=500.0).contains(density)) {
            return Err(SynthError::Config(format!(
                "the weed density of field {field} must be 0 to 500 per m², not {density}"
            )));
        }
    }
    for (seq, field) in &config.fields {
        if !config.sequences.contains(seq) {
            return Err(SynthError::Config(format!(
                "the field map names sequence {seq}, which is not listed"
            )));
        }
        if field.is_empty() || !field.chars().all(|c| c.is_ascii_alphanumeric()) {
            return Err(SynthError::Config(format!(
                "field name {field:?} of sequence {seq} must be letters or digits"
            )));
        }
    }
    Ok(ids)
}

/// The field a sequence was recorded on: the field map's entry, else its own letters.
pub(crate) fn field_name(config: &SynthConfig, id: &str, parsed: &SequenceId) -> String {
    config
        .fields
        .get(id)
        .cloned()
        .unwrap_or_else(|| parsed.letters.clone())
}

/// The stretch of the row, mm, that frames at `poses` see, plus a margin for plants reaching in.
fn footprint_mm(config: &SynthConfig, poses: &[Pose]) -> (f64, f64) {
    let half = 0.5 * f64::from(config.width).hypot(f64::from(config.height)) * GSD_MM_PER_PX;
    let (lo, hi) = poses.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(p.x_m * 1e3), hi.max(p.x_m * 1e3))
    });
    (lo - half - FIELD_MARGIN_MM, hi + half + FIELD_MARGIN_MM)
}

fn build_world(config: &SynthConfig, field_name: &str, x_range_mm: (f64, f64)) -> World {
    let seed = derive(config.seed, "field", fnv1a(field_name.as_bytes()));
    let weeds_per_m2 = config.weeds_per_m2.get(field_name).copied();
    let field = Field::generate(seed, x_range_mm, WEED_STRIP_HALF_MM, weeds_per_m2);
    World {
        field,
        soil: Soil::new(seed),
        leaf_noise: Perlin::new((derive(seed, "leaf noise", 0) >> 32) as u32),
    }
}

fn frame_looks(run_seed: u64, frames: usize) -> Vec<FrameLook> {
    let mut rng = ChaCha8Rng::seed_from_u64(derive(run_seed, "looks", 0));
    let exposure = rng.random_range(0.94..1.06_f64);
    let cloud_period = rng.random_range(8.0..30.0_f64);
    let cloud_phase = rng.random_range(0.0..std::f64::consts::TAU);
    let cloud_depth = rng.random_range(0.0..0.1_f64);
    let balance = [
        rng.random_range(0.985..1.015_f64),
        1.0,
        rng.random_range(0.97..1.03_f64),
        rng.random_range(0.985..1.015_f64),
    ];
    (0..frames)
        .map(|k| {
            let cloud = 1.0
                - cloud_depth
                    * (0.5
                        + 0.5
                            * (k as f64 * std::f64::consts::TAU / cloud_period + cloud_phase)
                                .sin());
            let z: f64 = StandardNormal.sample(&mut rng);
            let flicker = 1.0 + 0.015 * z;
            let g = exposure * cloud * flicker;
            FrameLook {
                gain: balance.map(|b| (b * g) as f32),
                blur_sigma_px: rng.random_range(1.05..1.35),
                motion_sigma_px: rng.random_range(0.0..0.35),
                noise_seed: derive(run_seed, "sensor noise", k as u64),
            }
        })
        .collect()
}

/// Plans every sequence of `config`, building each field once.
pub(crate) fn plan_all(config: &SynthConfig) -> Result<Vec<SequencePlan>, SynthError> {
    let ids = validate(config)?;
    plan_some(config, &ids, |_| true)
}

/// Plans the one sequence `sequence` of `config`.
pub(crate) fn plan_one(config: &SynthConfig, sequence: &str) -> Result<SequencePlan, SynthError> {
    let ids = validate(config)?;
    plan_some(config, &ids, |id| id == sequence)?
        .into_iter()
        .next()
        .ok_or_else(|| SynthError::UnknownSequence(sequence.to_owned()))
}

fn plan_some(
    config: &SynthConfig,
    ids: &[SequenceId],
    wanted: impl Fn(&str) -> bool,
) -> Result<Vec<SequencePlan>, SynthError> {
    // Paths first: a field is generated over what all its wanted runs see.
    let mut runs: BTreeMap<String, usize> = BTreeMap::new();
    let mut extents: BTreeMap<String, (f64, f64)> = BTreeMap::new();
    let mut todo = Vec::new();
    for (id, parsed) in config.sequences.iter().zip(ids) {
        let field = field_name(config, id, parsed);
        let run = {
            let r = runs.entry(field.clone()).or_insert(0);
            *r += 1;
            *r
        };
        if !wanted(id) {
            continue;
        }
        let run_seed = derive(config.seed, "run", fnv1a(id.as_bytes()));
        let poses_true = true_path(run_seed, config.frames, step_m(config));
        let (lo, hi) = footprint_mm(config, &poses_true);
        let e = extents.entry(field.clone()).or_insert((lo, hi));
        *e = (e.0.min(lo), e.1.max(hi));
        todo.push((id, parsed, field, run, run_seed, poses_true));
    }
    let worlds: BTreeMap<String, Arc<World>> = extents
        .iter()
        .map(|(field, &range)| (field.clone(), Arc::new(build_world(config, field, range))))
        .collect();
    let mut plans = Vec::new();
    for (id, parsed, field, run, run_seed, poses_true) in todo {
        let Some(world) = worlds.get(&field).cloned() else {
            continue;
        };
        let poses_recorded = recorded_path(run_seed, &poses_true, config.pose_errors);
        let mut rng = ChaCha8Rng::seed_from_u64(derive(run_seed, "sun", 0));
        plans.push(SequencePlan {
            id: id.clone(),
            field_name: field,
            week: parsed.week,
            run,
            world,
            moisture: Moisture::new(run_seed),
            sun_azimuth: rng.random_range(0.0..std::f64::consts::TAU),
            poses_true,
            poses_recorded,
            pose_errors: config.pose_errors,
            looks: frame_looks(run_seed, config.frames),
            width: config.width,
            height: config.height,
            bit_depth: config.bit_depth,
        });
    }
    Ok(plans)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn sequence_ids() {
        assert_eq!(
            parse_sequence_id("A-W4").ok(),
            Some(SequenceId {
                letters: "A".into(),
                week: 4
            })
        );
        assert_eq!(parse_sequence_id("BB_W12").map(|s| s.week).ok(), Some(12));
        for bad in [
            "A4", "A-4", "-W4", "A-W", "A-Wx", "A/B-W4", "A-W0", "A-W99", "",
        ] {
            assert!(parse_sequence_id(bad).is_err(), "{bad}");
        }
    }
}
