//! SEP extraction from a likelihood map: Otsu's threshold, 8-connected components (DESIGN §4.3).
//!
//! Otsu's threshold follows `skimage.filters.threshold_otsu` bit for bit: a 256-bin histogram
//! spanning [min, max] built like `numpy.histogram` on float32 values (float32 bin edges from
//! `numpy.linspace`, the last bin closed), bin centres halfway between edges, and the
//! between-class variance evaluated in float32 with sequential cumulative sums, as numpy does
//! for float32 input. Evaluated in f64 instead, it picks another bin on ties and near-ties
//! (across a run of empty bins the variance is constant, and float32 rounding decides): 6 of
//! 20,000 small random arrays gave a different threshold, some of them many bins away (see the
//! test `otsu_picks_the_float32_argmax_like_scikit_image`).
//!
//! The components are labelled by a hand-written one-pass union-find over two rows of labels,
//! fused with the moment sums, rather than `imageproc::region_labelling::connected_components`
//! followed by a moments pass. Measured on the bench input (a 648×483 map with 50 peaks, one
//! core), the fused pass labels and sums in about a tenth of the time (0.46 ms against 5.0 ms):
//! imageproc needs a mask image, a union-find forest over every pixel, a full label image and
//! a second pass over it (`benches/maps.rs` times both).

use ndarray::ArrayView2;
use serde::{Deserialize, Serialize};

use crate::geometry::Point;

/// Number of histogram bins of Otsu's threshold (DESIGN §4.3).
pub const OTSU_BINS: usize = 256;

/// One SEP found in a likelihood map.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Likelihood-weighted centre of mass of the component, over pixel centres
    /// (pixel (i, j) is at (j + 0.5, i + 0.5)).
    pub position: Point,
    /// Mean likelihood of the component's pixels.
    pub score: f64,
    /// Number of pixels in the component.
    pub area_px: usize,
}

impl Detection {
    /// As a predictions file's entry: position and score.
    pub fn scored_sep(&self) -> crate::dataset::ScoredSep {
        crate::dataset::ScoredSep {
            x: self.position.x,
            y: self.position.y,
            score: self.score,
        }
    }
}

/// Why SEPs cannot be extracted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DetectionError {
    #[error(
        "the likelihood map holds a value that is not a finite number ({value}) at row {row}, column {col}"
    )]
    NonFiniteValue { row: usize, col: usize, value: f32 },
    #[error("the downsampling factor must be a finite number above 0, not {0}")]
    InvalidFactor(f64),
    #[error("the threshold must be a finite number, not {0}")]
    InvalidThreshold(f64),
}

/// The 256-bin histogram of Otsu's threshold, as scikit-image builds it for float32 values.
#[derive(Clone, Debug, PartialEq)]
pub struct OtsuHistogram {
    /// Pixel counts per bin.
    pub counts: [u64; OTSU_BINS],
    /// Bin edges: `edges[0]` is the minimum, `edges[256]` the maximum. Bin k holds the values v
    /// with `edges[k] <= v < edges[k + 1]`; the last bin also holds the maximum.
    pub edges: [f32; OTSU_BINS + 1],
    /// Bin centres, `(edges[k] + edges[k + 1]) / 2` in float32.
    pub centres: [f32; OTSU_BINS],
}

impl OtsuHistogram {
    /// Builds the histogram of `values`.
    ///
    /// `None` when `values` is empty, constant, holds a non-finite value, or spans a range that
    /// overflows f32 (max − min = ∞) or is too narrow for 256 distinct float32 bin edges (where
    /// `numpy.histogram`, and so scikit-image, raises "Too many bins for data range").
    pub fn new(values: &[f32]) -> Option<Self> {
        let (min, max) = finite_min_max(values).ok()??;
        Self::with_range(values, min, max)
    }

    /// As [`OtsuHistogram::new`], with the minimum and maximum of the (finite) values known.
    fn with_range(values: &[f32], min: f32, max: f32) -> Option<Self> {
        let span = max - min;
        if !(span.is_finite() && span > 0.0) {
            return None;
        }
        // numpy.linspace(min, max, 257) in float32: i · (span / 256) + min, last edge = max.
        let step = span / OTSU_BINS as f32;
        let mut edges = [0.0f32; OTSU_BINS + 1];
        for (i, edge) in edges.iter_mut().enumerate() {
            *edge = i as f32 * step + min;
        }
        edges[OTSU_BINS] = max;
        // numpy.histogram refuses edges that do not strictly increase ("Too many bins for data
        // range"), which happens when the span is below about 256 float32 steps of the values
        // (a subnormal span, where the step underflows to 0, included).
        if step == 0.0 || edges.windows(2).any(|pair| pair[0] >= pair[1]) {
            return None;
        }
        let mut centres = [0.0f32; OTSU_BINS];
        for (k, centre) in centres.iter_mut().enumerate() {
            *centre = (edges[k] + edges[k + 1]) / 2.0;
        }
        let counts = bin_counts(values, min, span);
        Some(Self {
            counts,
            edges,
            centres,
        })
    }

    /// The bin whose centre is Otsu's threshold: the split (bins ..= k against bins k + 1 ..)
    /// of largest between-class variance w₁·w₂·(μ₁ − μ₂)², in float32 as scikit-image computes
    /// it. Ties go to the lowest bin.
    pub fn otsu_bin(&self) -> usize {
        let counts = self.counts.map(|c| c as f32);
        let mut moments = [0.0f32; OTSU_BINS];
        for (m, (&c, &x)) in moments.iter_mut().zip(counts.iter().zip(&self.centres)) {
            *m = c * x;
        }
        // Class 2 (bins k + 1 ..) from the top down: weight and mean, stored per first bin.
        let mut weight2 = [0.0f32; OTSU_BINS];
        let mut mean2 = [0.0f32; OTSU_BINS];
        let (mut w, mut s) = (0.0f32, 0.0f32);
        for k in (0..OTSU_BINS).rev() {
            w += counts[k];
            s += moments[k];
            weight2[k] = w;
            mean2[k] = s / w;
        }
        let (mut w1, mut s1) = (0.0f32, 0.0f32);
        let mut best = (0, f32::NEG_INFINITY);
        for k in 0..OTSU_BINS - 1 {
            w1 += counts[k];
            s1 += moments[k];
            let d = s1 / w1 - mean2[k + 1];
            let variance = w1 * weight2[k + 1] * (d * d);
            if variance > best.1 {
                best = (k, variance);
            }
        }
        best.0
    }

    /// Otsu's threshold: the centre of [`OtsuHistogram::otsu_bin`].
    pub fn otsu_threshold(&self) -> f64 {
        f64::from(self.centres[self.otsu_bin()])
    }
}

/// Counts per bin of `values` (all in [min, min + span], edges strictly increasing), as
/// `numpy.histogram` assigns them: the uniform-bin index ((v − min) / span) · 256 in f32,
/// clamped to the last bin, then one step of correction against the edges: down when
/// v < edges[k], else up when v ≥ edges[k + 1] and k is not the last bin.
///
/// Written for speed, as this is most of [`extract_seps`]' time: the edges are recomputed with
/// the same float32 operations that made them (k · step + min, see
/// [`OtsuHistogram::with_range`]) rather than looked up, so that the bins of a whole block are
/// found in one loop the compiler vectorises; the counting loop that follows spreads the counts
/// over four interleaved sub-histograms, so that runs of equal bins (most of a likelihood map
/// is background) do not wait on one counter.
fn bin_counts(values: &[f32], min: f32, span: f32) -> [u64; OTSU_BINS] {
    const BLOCK: usize = 256;
    const LAST: usize = OTSU_BINS - 1;
    let step = span / OTSU_BINS as f32;
    let mut counts = [[0u64; OTSU_BINS]; 4];
    let mut bins = [0u8; BLOCK];
    for block in values.chunks(BLOCK) {
        for (bin, &v) in bins.iter_mut().zip(block) {
            // In [0, 256] since min <= v <= min + span.
            let k = ((((v - min) / span) * OTSU_BINS as f32) as i32).min(LAST as i32);
            // edges[k] and edges[k + 1] (the latter unused for the last bin).
            let lower = k as f32 * step + min;
            let upper = (k + 1) as f32 * step + min;
            // At most one of the two holds: lower < upper.
            let k = k - i32::from(v < lower) + i32::from(v >= upper && k != LAST as i32);
            *bin = k as u8;
        }
        for (n, &bin) in bins.iter().take(block.len()).enumerate() {
            counts[n % 4][usize::from(bin)] += 1;
        }
    }
    let mut total = [0u64; OTSU_BINS];
    for sub in &counts {
        for (t, &c) in total.iter_mut().zip(sub) {
            *t += c;
        }
    }
    total
}

/// Otsu's threshold of `values` (DESIGN §4.3), as `skimage.filters.threshold_otsu` with 256 bins.
///
/// `None` when `values` is empty, constant, holds a non-finite value, or spans a range that
/// overflows f32 or is too narrow for 256 distinct float32 bin edges (about 256 float32 steps
/// of the values; scikit-image raises an error there). The threshold is a bin centre;
/// foreground is `value > threshold`. Like scikit-image's, the float32 moments overflow for
/// values beyond about 1e34 in magnitude (the threshold is then a valid bin centre but not the
/// optimum).
pub fn otsu_threshold(values: &[f32]) -> Option<f64> {
    OtsuHistogram::new(values).map(|h| h.otsu_threshold())
}

/// Extracts SEPs from a likelihood map (DESIGN §4.3), in the map's pixel coordinates.
///
/// Contract:
/// - threshold t by [`otsu_threshold`] over all values; foreground is value > t;
/// - 8-connected components of the foreground; each gives one [`Detection`] at its
///   likelihood-weighted centre of mass over pixel centres (as
///   `scipy.ndimage.center_of_mass` + 0.5), scored by the mean value of its pixels. A component
///   whose values sum to 0 or less (only possible on maps with negative values) is placed at
///   its unweighted centroid;
/// - order: by the row-major position of each component's first pixel (the order of
///   `scipy.ndimage.label`'s labels), deterministic;
/// - an empty or constant map gives no SEPs, and so does a map whose range is too narrow for
///   256 distinct float32 bin edges (see [`otsu_threshold`]); a non-finite value is an error
///   naming it.
pub fn extract_seps(map: ArrayView2<f32>) -> Result<Vec<Detection>, DetectionError> {
    with_contiguous(map, |values, width| {
        let Some((min, max)) = finite_min_max(values).map_err(|k| non_finite(values, width, k))?
        else {
            return Ok(Vec::new());
        };
        let Some(histogram) = OtsuHistogram::with_range(values, min, max) else {
            return Ok(Vec::new());
        };
        let threshold = histogram.centres[histogram.otsu_bin()];
        Ok(components_above(values, width, threshold))
    })
}

/// As [`extract_seps`] with a given threshold instead of Otsu's: foreground is
/// value > `threshold`.
pub fn extract_seps_above(
    map: ArrayView2<f32>,
    threshold: f64,
) -> Result<Vec<Detection>, DetectionError> {
    if !threshold.is_finite() {
        return Err(DetectionError::InvalidThreshold(threshold));
    }
    with_contiguous(map, |values, width| {
        finite_min_max(values).map_err(|k| non_finite(values, width, k))?;
        // v > t in f64 is v > t32 in f32 for t32 the largest f32 ≤ t (exact when t is an f32).
        let mut t32 = threshold as f32;
        if f64::from(t32) > threshold {
            t32 = t32.next_down();
        }
        Ok(components_above(values, width, t32))
    })
}

/// As [`extract_seps`], with positions mapped to full-resolution pixels: a map downsampled by
/// `downsample` gives p · downsample (DESIGN §2). The factor must be finite and above 0.
pub fn extract_seps_full_res(
    map: ArrayView2<f32>,
    downsample: f64,
) -> Result<Vec<Detection>, DetectionError> {
    if !(downsample.is_finite() && downsample > 0.0) {
        return Err(DetectionError::InvalidFactor(downsample));
    }
    let mut detections = extract_seps(map)?;
    for d in &mut detections {
        d.position = d.position.upsampled(downsample);
    }
    Ok(detections)
}

/// Runs `f` on the map's values in row-major order as one slice, with the map's width.
fn with_contiguous<T>(map: ArrayView2<f32>, f: impl FnOnce(&[f32], usize) -> T) -> T {
    let width = map.ncols();
    match map.as_slice() {
        Some(values) => f(values, width),
        None => {
            let values: Vec<f32> = map.iter().copied().collect();
            f(&values, width)
        }
    }
}

/// Minimum and maximum of `values`; `Ok(None)` when empty, `Err(index)` of the first non-finite
/// value.
fn finite_min_max(values: &[f32]) -> Result<Option<(f32, f32)>, usize> {
    let Some(&first) = values.first() else {
        return Ok(None);
    };
    // Branch-free over eight independent lanes of plain comparisons (the semantics of SIMD
    // min/max), which the compiler vectorises; f32::min/max, with their NaN rules, or a running
    // bool flag keep the loop scalar. v · 0 is 0 for a finite v and NaN otherwise, so the lane
    // sums flag any non-finite value; the culprit is searched for only then.
    const LANES: usize = 8;
    let (mut min, mut max, mut flags) = ([first; LANES], [first; LANES], [0.0f32; LANES]);
    let mut lanes = |chunk: &[f32]| {
        for (l, &v) in chunk.iter().enumerate() {
            min[l] = if v < min[l] { v } else { min[l] };
            max[l] = if v > max[l] { v } else { max[l] };
            flags[l] += v * 0.0;
        }
    };
    let chunks = values.chunks_exact(LANES);
    let rest = chunks.remainder();
    for chunk in chunks {
        lanes(chunk);
    }
    lanes(rest);
    let min = min
        .into_iter()
        .fold(first, |a, v| if v < a { v } else { a });
    let max = max
        .into_iter()
        .fold(first, |a, v| if v > a { v } else { a });
    if flags.iter().all(|&f| f == 0.0) {
        Ok(Some((min, max)))
    } else {
        Err(values.iter().position(|v| !v.is_finite()).unwrap_or(0))
    }
}

fn non_finite(values: &[f32], width: usize, index: usize) -> DetectionError {
    DetectionError::NonFiniteValue {
        row: index.checked_div(width).unwrap_or(0),
        col: index.checked_rem(width).unwrap_or(0),
        value: values.get(index).copied().unwrap_or(f32::NAN),
    }
}

/// Sums over the pixels given one provisional label.
#[derive(Clone, Copy, Default)]
struct Moments {
    count: usize,
    sum_v: f64,
    sum_vx: f64,
    sum_vy: f64,
    sum_x: f64,
    sum_y: f64,
}

impl Moments {
    fn add(&mut self, other: &Moments) {
        self.count += other.count;
        self.sum_v += other.sum_v;
        self.sum_vx += other.sum_vx;
        self.sum_vy += other.sum_vy;
        self.sum_x += other.sum_x;
        self.sum_y += other.sum_y;
    }

    fn detection(&self) -> Detection {
        let n = self.count as f64;
        let (x, y) = if self.sum_v > 0.0 {
            (self.sum_vx / self.sum_v, self.sum_vy / self.sum_v)
        } else {
            (self.sum_x / n, self.sum_y / n)
        };
        Detection {
            position: Point::new(x + 0.5, y + 0.5),
            score: self.sum_v / n,
            area_px: self.count,
        }
    }
}

/// Union-find over provisional labels; label 0 is the background. The root of a set is its
/// smallest label, which is the label created at the set's first pixel in row-major order.
struct Labels {
    parent: Vec<usize>,
    moments: Vec<Moments>,
}

impl Labels {
    fn new() -> Self {
        Self {
            parent: vec![0],
            moments: vec![Moments::default()],
        }
    }

    fn create(&mut self) -> usize {
        let label = self.parent.len();
        self.parent.push(label);
        self.moments.push(Moments::default());
        label
    }

    fn find(&mut self, mut label: usize) -> usize {
        // Path halving. Every parent is a label created earlier, so indices are in range.
        while self.parent[label] != label {
            let grandparent = self.parent[self.parent[label]];
            self.parent[label] = grandparent;
            label = grandparent;
        }
        label
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (low, high) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[high] = low;
        }
    }
}

/// Labels the 8-connected components of `values > threshold` (row-major, `width` columns) in one
/// pass, summing each component's moments on the way, and returns one detection per component
/// in the order of its first pixel.
fn components_above(values: &[f32], width: usize, threshold: f32) -> Vec<Detection> {
    if width == 0 {
        return Vec::new();
    }
    let mut labels = Labels::new();
    // Labels of the previous and the current row, with one background column on each side so
    // that the neighbours of the border pixels need no special case.
    let mut previous = vec![0usize; width + 2];
    let mut current = vec![0usize; width + 2];
    for (i, row) in values.chunks_exact(width).enumerate() {
        let y = i as f64;
        current[0] = 0;
        for (j, &v) in row.iter().enumerate() {
            // Column j of the image is index j + 1 of the label rows.
            let label = if v > threshold {
                let north = previous[j + 1];
                let label = if north != 0 {
                    // W, NW and NE are all neighbours of N: already in its set.
                    north
                } else {
                    let (west, north_west, north_east) = (current[j], previous[j], previous[j + 2]);
                    if north_east != 0 {
                        // W or NW and NE are not neighbours of each other: join them.
                        if west != 0 {
                            labels.union(west, north_east);
                        } else if north_west != 0 {
                            labels.union(north_west, north_east);
                        }
                        north_east
                    } else if west != 0 {
                        west
                    } else if north_west != 0 {
                        north_west
                    } else {
                        labels.create()
                    }
                };
                let x = j as f64;
                let v = f64::from(v);
                let m = &mut labels.moments[label];
                m.count += 1;
                m.sum_v += v;
                m.sum_vx += v * x;
                m.sum_vy += v * y;
                m.sum_x += x;
                m.sum_y += y;
                label
            } else {
                0
            };
            current[j + 1] = label;
        }
        std::mem::swap(&mut previous, &mut current);
    }
    // Fold every provisional label into its root; roots come out in first-pixel order.
    let mut detections = Vec::new();
    for label in 1..labels.parent.len() {
        let root = labels.find(label);
        if root == label {
            continue;
        }
        let m = labels.moments[label];
        labels.moments[root].add(&m);
    }
    for label in 1..labels.parent.len() {
        if labels.parent[label] == label {
            detections.push(labels.moments[label].detection());
        }
    }
    detections
}

#[cfg(test)]
mod tests;
