//! Stable hashing, seed derivation and cellular noise for world-anchored textures.
//!
//! Written by hand rather than taken from a crate for two reasons: seeds must be derived the same
//! way on every platform and release (the standard library's hasher makes no such promise), and
//! the cellular noise of the `noise` crate returns only the nearest-point distance (the soil's
//! crust cracks need the second-nearest too), searches 3×3 cells where the soil's restricted
//! jitter needs 2×2 (it runs twice per pixel), and is not `Send`, so it cannot be shared by the
//! frames rendered in parallel.

/// The splitmix64 finalizer: a bijective mix of all 64 bits.
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// FNV-1a over bytes: a stable hash of names (sequence ids, field names, tags).
pub(crate) fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// A seed for one purpose (`tag`) and one index, derived from a parent seed.
pub(crate) fn derive(seed: u64, tag: &str, index: u64) -> u64 {
    mix64(seed ^ mix64(fnv1a(tag.as_bytes()) ^ mix64(index.wrapping_add(0x9e37_79b9_7f4a_7c15))))
}

/// Hash of an integer lattice cell under a seed.
#[inline]
pub(crate) fn hash2(i: i64, j: i64, seed: u64) -> u64 {
    // Two's-complement reinterpretation of the cell index is intended: any bijection will do.
    let a = (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    let b = (j as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
    mix64(a ^ b.rotate_left(29) ^ seed)
}

/// The top 24 bits of a hash as a number in [0, 1).
#[inline]
pub(crate) fn unit(h: u64) -> f64 {
    ((h >> 40) as i64) as f64 * (1.0 / (1u64 << 24) as f64)
}

/// A second independent number in [0, 1) from the low bits of the same hash.
#[inline]
pub(crate) fn unit_lo(h: u64) -> f64 {
    ((h & 0xff_ffff) as i64) as f64 * (1.0 / (1u64 << 24) as f64)
}

/// `x.floor()` as an integer, without a library call (the x86-64 baseline has no rounding
/// instruction, and this runs several times per pixel). Exact for |x| < 2^53.
#[inline]
pub(crate) fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) > x { i - 1 } else { i }
}

/// The nearest feature point of a lumpy cellular pattern whose points are jittered within
/// [0.15, 0.85] of their cell: `(distance in cell units, hash of its cell)`. Searches the 2×2
/// cells nearest to `(x, y)`, which is exact for every distance below 0.65 (a point in any
/// other cell is at least that far), so lumps of radius ≤ 0.65 around the points are drawn
/// exactly.
#[inline]
pub(crate) fn nearest_lump(x: f64, y: f64, seed: u64) -> (f64, u64) {
    let (f1, _, h) = nearest_two_lumps(x, y, seed);
    (f1, h)
}

/// Like [`nearest_lump`], with the distance to the second-nearest point of the same 2×2 cells
/// (exact where that is below 0.65; elsewhere an upper bound, which only thins a crack).
#[inline]
pub(crate) fn nearest_two_lumps(x: f64, y: f64, seed: u64) -> (f64, f64, u64) {
    let i0 = floor_i64(x);
    let j0 = floor_i64(y);
    let fx = x - i0 as f64;
    let fy = y - j0 as f64;
    let di0 = if fx < 0.5 { -1 } else { 0 };
    let dj0 = if fy < 0.5 { -1 } else { 0 };
    let mut best = f64::INFINITY;
    let mut second = f64::INFINITY;
    let mut best_hash = 0;
    // Branch-free updates: which point is nearest is unpredictable from pixel to pixel.
    for (di, dj) in [
        (di0, dj0),
        (di0 + 1, dj0),
        (di0, dj0 + 1),
        (di0 + 1, dj0 + 1),
    ] {
        let h = hash2(i0 + di, j0 + dj, seed);
        let dx = di as f64 + 0.15 + 0.7 * unit(h) - fx;
        let dy = dj as f64 + 0.15 + 0.7 * unit_lo(h) - fy;
        let d = dx * dx + dy * dy;
        let nearer = d < best;
        second = if nearer { best } else { second.min(d) };
        best_hash = if nearer { h } else { best_hash };
        best = best.min(d);
    }
    (best.sqrt(), second.sqrt(), best_hash)
}

/// Value noise in [−1, 1] at `(x, y)` in lattice units: random values at the integer points,
/// blended with smoothstep weights. Used for the pixel-scale soil grain, where it costs a quarter
/// of the `noise` crate's Perlin noise and looks the same once blurred.
#[inline]
pub(crate) fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let i = floor_i64(x);
    let j = floor_i64(y);
    let fx = x - i as f64;
    let fy = y - j as f64;
    let sx = fx * fx * (3.0 - 2.0 * fx);
    let sy = fy * fy * (3.0 - 2.0 * fy);
    let v = |di: i64, dj: i64| unit(hash2(i + di, j + dj, seed));
    let top = v(0, 0) + (v(1, 0) - v(0, 0)) * sx;
    let bottom = v(0, 1) + (v(1, 1) - v(0, 1)) * sx;
    2.0 * (top + (bottom - top) * sy) - 1.0
}

/// Hermite smoothstep of `x` between `e0` and `e1`, clamped to [0, 1].
#[inline]
pub(crate) fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn derivation_is_stable_and_separates_inputs() {
        assert_eq!(derive(7, "field", 1), derive(7, "field", 1));
        assert_ne!(derive(7, "field", 1), derive(7, "field", 2));
        assert_ne!(derive(7, "field", 1), derive(8, "field", 1));
        assert_ne!(derive(7, "field", 1), derive(7, "plant", 1));
        // Pinned: a change here changes every generated dataset.
        assert_eq!(fnv1a(b"A-W4"), 0x3651_958c_012b_7948);
    }

    #[test]
    fn lumps_agree_with_a_full_search_near_their_points() {
        for k in 0..5000 {
            let x = k as f64 * 0.0137 - 30.0;
            let y = k as f64 * 0.0291 + 1.0;
            let (d, h) = nearest_lump(x, y, 9);
            // Brute force over 5×5 cells.
            let mut best = (f64::INFINITY, 0);
            for j in floor_i64(y) - 2..=floor_i64(y) + 2 {
                for i in floor_i64(x) - 2..=floor_i64(x) + 2 {
                    let hh = hash2(i, j, 9);
                    let px = i as f64 + 0.15 + 0.7 * unit(hh);
                    let py = j as f64 + 0.15 + 0.7 * unit_lo(hh);
                    let dd = (px - x).hypot(py - y);
                    if dd < best.0 {
                        best = (dd, hh);
                    }
                }
            }
            if best.0 < 0.65 {
                assert_eq!(h, best.1);
                assert!((d - best.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn value_noise_is_continuous_and_bounded() {
        let mut last = value_noise(-3.0, 0.25, 5);
        for k in 1..4000 {
            let v = value_noise(-3.0 + k as f64 * 0.002, 0.25, 5);
            assert!((-1.0..=1.0).contains(&v));
            assert!((v - last).abs() < 0.02, "jump at {k}");
            last = v;
        }
    }

    #[test]
    fn fast_floor() {
        for x in [-2.5, -2.0, -0.1, 0.0, 0.1, 1.0, 1.9, 1e9 + 0.5, -1e9 - 0.5] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
    }

    #[test]
    fn units_are_in_range() {
        for k in 0..1000u64 {
            let h = mix64(k);
            assert!((0.0..1.0).contains(&unit(h)));
            assert!((0.0..1.0).contains(&unit_lo(h)));
        }
    }
}
