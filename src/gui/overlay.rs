//! The ground-truth overlay: the likelihood map of the frame's certain SEPs for the σ of the
//! slider (DESIGN §4.2), as a colour map with alpha, computed on a named background thread. The
//! newest request wins, so dragging the slider never queues work; while dragging, the map is
//! computed at a coarser resolution. The thread keeps the distance of every pixel to its nearest
//! SEP ([`OverlayDistances`]) while the SEPs stay the same, so a σ change costs one exponential
//! per pixel.

use std::sync::mpsc::{self, Receiver};
use std::time::Instant;

use crate::annotate::OverlayDistances;
use crate::geometry::Point;
use crate::gui::jobs::{Repaint, ServingThread};

/// Name of the overlay thread.
pub const THREAD_NAME: &str = "stemmark-overlay";

/// Range of the σ slider, in pixels of the network's input (as `default_sigma_px`).
pub const SIGMA_RANGE_PX: std::ops::RangeInclusive<f64> = 1.0..=60.0;

/// What to render.
#[derive(Clone, Debug, PartialEq)]
pub struct OverlayRequest {
    /// Increases with every request; results carry it back.
    pub revision: u64,
    pub width: u32,
    pub height: u32,
    /// Certain SEPs in full-resolution pixels.
    pub seps: Vec<Point>,
    /// σ in pixels of the network's input (the full-resolution frame downsampled by
    /// `network_downsample`).
    pub sigma_px: f64,
    pub network_downsample: u32,
    /// Extra downsampling while the slider is dragged (1: the network's resolution).
    pub coarse: u32,
}

/// A rendered overlay: RGBA bytes (unmultiplied), alpha = likelihood.
#[derive(Clone, Debug)]
pub struct OverlayImage {
    pub revision: u64,
    pub width: usize,
    pub height: usize,
    pub rgba: Vec<u8>,
    /// Time to render and colour the map, in milliseconds.
    pub compute_ms: f64,
}

/// Colours a likelihood map: magma colour, alpha proportional to the value (0 → transparent).
pub fn colorize(values: &[f32]) -> Vec<u8> {
    // A 256-entry table: the map is quantised to bytes on screen anyway.
    let table: Vec<[u8; 3]> = (0..256)
        .map(|i| {
            colorous::MAGMA
                .eval_continuous(f64::from(i) / 255.0)
                .as_array()
        })
        .collect();
    let mut out = vec![0u8; values.len() * 4];
    for (px, &v) in out.chunks_exact_mut(4).zip(values) {
        let t = (v.clamp(0.0, 1.0) * 255.0 + 0.5) as usize;
        let [r, g, b] = table.get(t).copied().unwrap_or([0, 0, 0]);
        px.copy_from_slice(&[r, g, b, t.min(255) as u8]);
    }
    out
}

/// The distances of the last request, for the SEPs, frame size and downsampling it had.
#[derive(Default)]
pub struct DistanceCache {
    key: Option<(u32, u32, u32, Vec<Point>)>,
    distances: Option<OverlayDistances>,
}

/// Renders one request (on any thread), reusing `cache` when only σ changed.
pub fn render(request: &OverlayRequest, cache: &mut DistanceCache) -> Result<OverlayImage, String> {
    let started = Instant::now();
    let factor = request
        .network_downsample
        .max(1)
        .saturating_mul(request.coarse.max(1));
    let key = (request.width, request.height, factor, request.seps.clone());
    let distances = match (&cache.key, cache.distances.take()) {
        (Some(k), Some(d)) if *k == key => d,
        _ => OverlayDistances::from_seps(
            request.width,
            request.height,
            &request.seps,
            factor as usize,
        ),
    };
    // σ is given at the network's input; the distances are in full-resolution pixels.
    let sigma_full = request.sigma_px * f64::from(request.network_downsample.max(1));
    let map = distances
        .likelihood(sigma_full)
        .ok_or_else(|| format!("cannot render the ground truth: σ {} px", request.sigma_px))?;
    cache.key = Some(key);
    cache.distances = Some(distances);
    let (height, width) = map.dim();
    let values: Vec<f32> = map.iter().copied().collect();
    let rgba = colorize(&values);
    Ok(OverlayImage {
        revision: request.revision,
        width,
        height,
        rgba,
        compute_ms: started.elapsed().as_secs_f64() * 1e3,
    })
}

/// The overlay worker.
pub struct OverlayWorker {
    // Declared before `results`: dropping it ends and joins the thread first.
    thread: ServingThread<OverlayRequest>,
    results: Receiver<Result<OverlayImage, String>>,
}

impl OverlayWorker {
    /// Starts the thread; each request is listed in `repaint`'s registry while it is rendered,
    /// and the UI is asked to repaint when it is done.
    pub fn spawn(repaint: Repaint) -> std::io::Result<Self> {
        let (result_tx, results) = mpsc::channel();
        let thread =
            ServingThread::spawn(THREAD_NAME, move |request_rx: Receiver<OverlayRequest>| {
                let mut cache = DistanceCache::default();
                while let Ok(first) = request_rx.recv() {
                    let request = request_rx.try_iter().last().unwrap_or(first);
                    let busy = repaint.busy("Rendering the ground-truth overlay");
                    let image = super::view::on_view_pool(|| render(&request, &mut cache));
                    drop(busy);
                    if result_tx.send(image).is_err() {
                        return;
                    }
                    repaint.request();
                }
            })?;
        Ok(Self { thread, results })
    }

    pub fn request(&self, request: OverlayRequest) {
        self.thread.send(request);
    }

    /// The newest result since the last poll.
    pub fn poll(&self) -> Option<Result<OverlayImage, String>> {
        self.results.try_iter().last()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlay_peaks_at_the_sep_and_is_transparent_far_away() {
        let request = OverlayRequest {
            revision: 7,
            width: 64,
            height: 32,
            seps: vec![Point::new(21.0, 11.0)],
            sigma_px: 2.0,
            network_downsample: 2,
            coarse: 1,
        };
        let mut cache = DistanceCache::default();
        let image = render(&request, &mut cache).unwrap();
        assert_eq!((image.width, image.height, image.revision), (32, 16, 7));
        // Full-res (21, 11) is (10.5, 5.5) at half resolution: pixel (row 5, col 10).
        let alpha = |x: usize, y: usize| image.rgba[(y * image.width + x) * 4 + 3];
        assert_eq!(alpha(10, 5), 255);
        assert_eq!(alpha(31, 15), 0);
        let coarse = render(
            &OverlayRequest {
                coarse: 2,
                ..request.clone()
            },
            &mut cache,
        )
        .unwrap();
        assert_eq!((coarse.width, coarse.height), (16, 8));
        // Only σ changed: the cached distances give the map ground_truth renders.
        let wider = OverlayRequest {
            sigma_px: 3.0,
            ..request.clone()
        };
        let cached = render(&wider, &mut cache).unwrap();
        let fresh = render(&wider, &mut DistanceCache::default()).unwrap();
        assert_eq!(cached.rgba, fresh.rgba);
        let truth = crate::ground_truth::render_downsampled(64, 32, &request.seps, 3.0, 2).unwrap();
        let expected = colorize(&truth.iter().copied().collect::<Vec<f32>>());
        let close = expected
            .iter()
            .zip(&cached.rgba)
            .all(|(a, b)| a.abs_diff(*b) <= 1);
        assert!(close, "the overlay is the ground truth of DESIGN 4.2");
    }
}
