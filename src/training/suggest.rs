//! What to annotate next (DESIGN §6.1): a sequence's unfinished frames ranked by how unsure the
//! model is of them, the number of its detections scored near the review's cut-off first.
//! `stemmark suggest` and the workbench's frame list rank with this one function.

/// The review cut-off the ranking centres on when none is chosen.
pub const DEFAULT_CUT_OFF: f64 = 0.5;
/// Half width of the unsure band around the cut-off.
pub const DEFAULT_BAND: f64 = 0.2;

/// One frame's unsureness.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unsureness {
    /// Index into the scores ranked.
    pub index: usize,
    /// Detections scored within the band around the cut-off.
    pub unsure: usize,
    /// Sum over those of 1 − |score − cut-off| / band: 1 for a detection at the cut-off.
    pub closeness: f64,
}

/// Ranks frames (each a list of detection scores) by unsure detections, then closeness, then
/// order.
pub fn rank(scores: &[Vec<f64>], cut_off: f64, band: f64) -> Vec<Unsureness> {
    let mut out: Vec<Unsureness> = scores
        .iter()
        .enumerate()
        .map(|(index, s)| {
            let near: Vec<f64> = s
                .iter()
                .map(|v| (v - cut_off).abs())
                .filter(|d| *d <= band)
                .collect();
            let closeness = near.iter().map(|d| 1.0 - d / band.max(f64::EPSILON)).sum();
            Unsureness {
                index,
                unsure: near.len(),
                closeness,
            }
        })
        .collect();
    out.sort_by(|a, b| {
        b.unsure
            .cmp(&a.unsure)
            .then(b.closeness.total_cmp(&a.closeness))
            .then(a.index.cmp(&b.index))
    });
    out
}

#[cfg(test)]
mod tests {
    use super::rank;

    #[test]
    fn frames_with_more_detections_near_the_cut_off_come_first() {
        let scores = vec![
            vec![0.95, 0.9],      // sure: nothing near 0.5
            vec![0.5, 0.45, 0.9], // two unsure, one at the cut-off
            vec![0.62],           // one unsure
            vec![0.5, 0.4],       // two unsure, less close than frame 1
            vec![],
        ];
        let order: Vec<usize> = rank(&scores, 0.5, 0.2)
            .into_iter()
            .map(|u| u.index)
            .collect();
        assert_eq!(order, vec![1, 3, 2, 0, 4]);
    }
}
