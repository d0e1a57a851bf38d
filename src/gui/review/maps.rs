//! The maps review mode draws under its outcomes, rendered off the UI thread: the predicted
//! likelihood map (a predictions folder's `.npy`, or the model's own prediction), the ground
//! truth of the frame's certain SEPs (DESIGN §4.2) at the map's size, and their difference,
//! coloured by a diverging map. Nothing here draws; [`MapWorker`] serves the requests on a named
//! thread, the newest first.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver};

use crate::geometry::Point;

use super::super::jobs::{Repaint, ServingThread};
use super::super::predict::{Prediction, colorize};
use super::super::theme;

/// Name of the thread that renders the review's maps.
pub const THREAD_NAME: &str = "stemmark-review-maps";

/// Which map review mode draws under its outcomes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum MapChoice {
    /// The predicted likelihood map.
    #[default]
    Prediction,
    /// The ground truth of the frame's annotations at the dataset's σ and the map's size.
    GroundTruth,
    /// Prediction − ground truth, pixel for pixel.
    Difference,
    /// No map.
    Off,
}

impl MapChoice {
    pub const ALL: [Self; 4] = [
        Self::Prediction,
        Self::GroundTruth,
        Self::Difference,
        Self::Off,
    ];

    /// The label of the choice; `sigma_px` is the dataset's σ.
    pub fn label(self, sigma_px: f64) -> String {
        match self {
            Self::Prediction => "Prediction".to_owned(),
            Self::GroundTruth => format!("Ground truth (σ = {sigma_px} px)"),
            Self::Difference => "Difference (prediction − ground truth)".to_owned(),
            Self::Off => "No map".to_owned(),
        }
    }
}

/// Where the predicted map of a request comes from.
#[derive(Clone)]
pub enum PredictedMap {
    /// A predictions folder's `.npy` file.
    File(PathBuf),
    /// The model's prediction of this session, kept to 1/255.
    Model(Arc<Prediction>),
    /// The frame's predictions file names no map.
    Missing,
}

/// What to render.
#[derive(Clone)]
pub struct MapRequest {
    /// Increases with every request; the answer carries it back.
    pub revision: u64,
    pub choice: MapChoice,
    pub predicted: PredictedMap,
    /// Factor from the full-resolution frame to the predicted map.
    pub downsample: f64,
    /// The full-resolution frame, (width, height).
    pub frame_size: (u32, u32),
    /// The frame's certain SEPs, full-resolution pixels.
    pub seps: Vec<Point>,
    /// The dataset's σ, in pixels of the network's input (the frame downsampled by
    /// `network_downsample`).
    pub sigma_px: f64,
    pub network_downsample: u32,
}

/// A rendered map.
#[derive(Clone, Debug)]
pub struct ReviewMap {
    pub choice: MapChoice,
    pub width: usize,
    pub height: usize,
    /// Row-major: likelihoods (prediction, ground truth) or prediction − ground truth.
    pub values: Vec<f32>,
    /// Factor from the full-resolution frame to the map.
    pub downsample: f64,
    /// What it was made from: the `.npy` read, or the model in use.
    pub source: String,
    /// Unmultiplied RGBA of `values`.
    pub rgba: Vec<u8>,
}

impl ReviewMap {
    /// The value at (row, col) of the map.
    pub fn value(&self, row: usize, col: usize) -> Option<f32> {
        if col >= self.width {
            return None;
        }
        self.values
            .get(row.checked_mul(self.width)?.checked_add(col)?)
            .copied()
    }
}

/// The predicted map of a request: (width, height), row-major values and what they came from.
fn predicted(request: &MapRequest) -> Result<(usize, usize, Vec<f32>, String), String> {
    match &request.predicted {
        PredictedMap::File(path) => {
            let map = crate::map_io::read_map(path).map_err(|e| e.to_string())?;
            let (height, width) = map.dim();
            let values = map.iter().copied().collect();
            Ok((width, height, values, path.display().to_string()))
        }
        PredictedMap::Model(prediction) => {
            let values = prediction
                .map_levels
                .iter()
                .map(|&l| f32::from(l) / 255.0)
                .collect();
            let source = format!("the model in use ({})", prediction.origin);
            Ok((prediction.map_width, prediction.map_height, values, source))
        }
        PredictedMap::Missing => Err(
            "This frame's predictions name no likelihood map (stemmark predict writes them with \
             --save-maps)"
                .to_owned(),
        ),
    }
}

/// The ground truth of a request at the map's downsampling: (width, height) and values.
fn ground_truth(request: &MapRequest) -> Result<(usize, usize, Vec<f32>), String> {
    let k = request.downsample;
    if !(k >= 1.0 && k.fract() == 0.0 && k <= f64::from(u16::MAX)) {
        return Err(format!(
            "The map's downsampling is {k}: the ground truth needs a whole factor of 1 or more"
        ));
    }
    let factor = k as u32;
    // σ is given at the network's input; the map may be at another downsampling.
    let sigma_px = request.sigma_px * f64::from(request.network_downsample.max(1)) / k;
    let (w, h) = request.frame_size;
    let map = crate::ground_truth::render_downsampled(w, h, &request.seps, sigma_px, factor)
        .map_err(|e| format!("Cannot render the ground truth: {e}"))?;
    let (height, width) = map.dim();
    Ok((width, height, map.iter().copied().collect()))
}

/// Renders one request (on any thread).
///
/// A difference needs the predicted map and the ground truth of the same size (the frame at
/// the map's downsampling, [`crate::ground_truth::downsampled_size`]); maps of other sizes are
/// refused with a message rather than resampled.
pub fn render(request: &MapRequest) -> Result<ReviewMap, String> {
    let (width, height, values, source) = match request.choice {
        MapChoice::Prediction => predicted(request)?,
        MapChoice::GroundTruth => {
            let (w, h, values) = ground_truth(request)?;
            (w, h, values, "the annotations".to_owned())
        }
        MapChoice::Difference => {
            let (pw, ph, prediction, source) = predicted(request)?;
            let (gw, gh, truth) = ground_truth(request)?;
            if (pw, ph) != (gw, gh) {
                return Err(format!(
                    "The predicted map is {pw}×{ph} and the ground truth at its downsampling \
                     {gw}×{gh}: no difference of maps of different sizes"
                ));
            }
            let difference = prediction.iter().zip(&truth).map(|(p, g)| p - g).collect();
            (pw, ph, difference, source)
        }
        MapChoice::Off => return Err("No map chosen".to_owned()),
    };
    let rgba = match request.choice {
        MapChoice::Difference => colorize_difference(&values),
        _ => colorize(&values.iter().map(|&v| level(v)).collect::<Vec<u8>>()),
    };
    Ok(ReviewMap {
        choice: request.choice,
        width,
        height,
        values,
        downsample: request.downsample,
        source,
        rgba,
    })
}

/// A likelihood as one of 256 levels (NaN as 0).
fn level(v: f32) -> u8 {
    if v.is_nan() {
        return 0;
    }
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// The colour of a difference `d`, unmultiplied RGBA: from the theme's blue at −1 through white
/// at 0 to its orange at +1, linear in each channel between them, with alpha |d| (agreement
/// stays transparent). Values beyond ±1 take the end colours; NaN is transparent. Symmetric:
/// `d` and `−d` have the same alpha and the same distance from white.
pub fn difference_colour(d: f32) -> [u8; 4] {
    if d.is_nan() {
        return [0, 0, 0, 0];
    }
    let d = d.clamp(-1.0, 1.0);
    let end = if d < 0.0 {
        theme::DIFFERENCE_BELOW
    } else {
        theme::DIFFERENCE_ABOVE
    };
    let t = d.abs();
    let mix = |e: u8, z: u8| (f32::from(z) + (f32::from(e) - f32::from(z)) * t).round() as u8;
    let [r0, g0, b0] = theme::DIFFERENCE_ZERO;
    let [r1, g1, b1] = end;
    [
        mix(r1, r0),
        mix(g1, g0),
        mix(b1, b0),
        (t * 255.0).round() as u8,
    ]
}

/// The RGBA bytes of a difference map ([`difference_colour`]).
pub fn colorize_difference(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|&d| difference_colour(d)).collect()
}

/// The review's map thread.
pub struct MapWorker {
    // Declared before `results`: dropping it ends and joins the thread first.
    thread: ServingThread<MapRequest>,
    results: Receiver<(u64, Result<ReviewMap, String>)>,
}

impl MapWorker {
    /// Starts the thread; each request is listed in `repaint`'s registry while it is rendered,
    /// and the UI is asked to repaint when it is done.
    pub fn spawn(repaint: Repaint) -> std::io::Result<Self> {
        let (result_tx, results) = mpsc::channel();
        let thread = ServingThread::spawn(THREAD_NAME, move |requests: Receiver<MapRequest>| {
            while let Ok(first) = requests.recv() {
                let request = requests.try_iter().last().unwrap_or(first);
                let busy = repaint.busy("Rendering the review map");
                let answer = (request.revision, render(&request));
                drop(busy);
                if result_tx.send(answer).is_err() {
                    return;
                }
                repaint.request();
            }
        })?;
        Ok(Self { thread, results })
    }

    /// Asks for a map; `false` when the thread has ended.
    pub fn request(&self, request: MapRequest) -> bool {
        self.thread.send(request)
    }

    /// The newest answer since the last poll.
    pub fn poll(&self) -> Option<(u64, Result<ReviewMap, String>)> {
        self.results.try_iter().last()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn distance_from_white(c: [u8; 4]) -> u32 {
        let [r, g, b, _] = c;
        let [wr, wg, wb] = theme::DIFFERENCE_ZERO;
        u32::from(r.abs_diff(wr)) + u32::from(g.abs_diff(wg)) + u32::from(b.abs_diff(wb))
    }

    #[test]
    fn the_difference_colours_diverge_symmetrically_from_white() {
        let [r, g, b, a] = difference_colour(0.0);
        assert_eq!([r, g, b], theme::DIFFERENCE_ZERO);
        assert_eq!(a, 0, "agreement is transparent");
        let [r, g, b, a] = difference_colour(-1.0);
        assert_eq!(([r, g, b], a), (theme::DIFFERENCE_BELOW, 255));
        let [r, g, b, a] = difference_colour(1.0);
        assert_eq!(([r, g, b], a), (theme::DIFFERENCE_ABOVE, 255));
        // Beyond ±1 the ends; NaN transparent.
        assert_eq!(difference_colour(7.0), difference_colour(1.0));
        assert_eq!(difference_colour(-7.0), difference_colour(-1.0));
        assert_eq!(difference_colour(f32::NAN)[3], 0);
        let mut previous = (0, 0);
        for i in 1..=100 {
            let d = i as f32 / 100.0;
            let (above, below) = (difference_colour(d), difference_colour(-d));
            assert_eq!(above[3], below[3], "alpha is |d| on both sides");
            assert_eq!(above[3], (d * 255.0).round() as u8);
            // Each side moves away from white as |d| grows, at the same relative pace.
            let (da, db) = (distance_from_white(above), distance_from_white(below));
            assert!(da >= previous.0 && db >= previous.1, "monotonic at {d}");
            previous = (da, db);
            // The two sides are told apart by hue: orange has more red than blue, blue more
            // blue than red.
            if d >= 0.1 {
                assert!(above[0] > above[2] && below[2] > below[0], "hue at {d}");
            }
        }
        let ends = (
            distance_from_white(difference_colour(1.0)),
            distance_from_white(difference_colour(-1.0)),
        );
        let half = (
            distance_from_white(difference_colour(0.5)),
            distance_from_white(difference_colour(-0.5)),
        );
        assert!(half.0.abs_diff(ends.0 / 2) <= 2 && half.1.abs_diff(ends.1 / 2) <= 2);
        assert_eq!(colorize_difference(&[-1.0, 0.0, 1.0]).len(), 12);
    }

    fn request(choice: MapChoice, predicted: PredictedMap, downsample: f64) -> MapRequest {
        MapRequest {
            revision: 3,
            choice,
            predicted,
            downsample,
            frame_size: (41, 20),
            seps: vec![Point::new(11.0, 7.0)],
            sigma_px: 2.0,
            network_downsample: 2,
        }
    }

    #[test]
    fn ground_truth_and_difference_are_at_the_map_s_size() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.npy");
        // The frame (41 × 20) at downsampling 2: 20 × 10.
        let mut map = ndarray::Array2::<f32>::zeros((10, 20));
        map[[3, 5]] = 0.75;
        crate::map_io::write_map(&path, &map).unwrap();
        let file = || PredictedMap::File(path.clone());

        let shown = render(&request(MapChoice::Prediction, file(), 2.0)).unwrap();
        assert_eq!((shown.width, shown.height), (20, 10));
        assert_eq!(shown.value(3, 5), Some(0.75));
        assert_eq!(shown.value(0, 20), None);
        assert_eq!(shown.rgba.len(), 20 * 10 * 4);

        let gt = render(&request(MapChoice::GroundTruth, PredictedMap::Missing, 2.0)).unwrap();
        let expected =
            crate::ground_truth::render_downsampled(41, 20, &[Point::new(11.0, 7.0)], 2.0, 2)
                .unwrap();
        assert_eq!(gt.values, expected.iter().copied().collect::<Vec<f32>>());
        assert_eq!(
            gt.value(3, 5),
            Some(1.0),
            "(11, 7) / 2 is the centre of pixel (row 3, col 5)"
        );

        let diff = render(&request(MapChoice::Difference, file(), 2.0)).unwrap();
        assert_eq!(diff.value(3, 5), Some(0.75 - 1.0));
        assert_eq!(diff.value(3, 6), Some(-expected[[3, 6]]));

        // The model's own map (to 1/255) subtracts alike.
        let prediction = Arc::new(Prediction {
            origin: "m".into(),
            seps: Vec::new(),
            downsample: 2,
            map_width: 20,
            map_height: 10,
            map_levels: vec![255; 200],
            inference_ms: 0.0,
            input: None,
        });
        let diff = render(&request(
            MapChoice::Difference,
            PredictedMap::Model(prediction),
            2.0,
        ))
        .unwrap();
        assert_eq!(diff.value(3, 5), Some(0.0));
    }

    #[test]
    fn refusals_are_messages() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.npy");
        crate::map_io::write_map(&path, &ndarray::Array2::<f32>::zeros((9, 20))).unwrap();
        let file = PredictedMap::File(path);
        let wrong_size = render(&request(MapChoice::Difference, file.clone(), 2.0));
        assert!(wrong_size.unwrap_err().contains("20×9"));
        // The map itself is still shown.
        assert!(render(&request(MapChoice::Prediction, file.clone(), 2.0)).is_ok());
        let fractional = render(&request(MapChoice::GroundTruth, file, 1.5));
        assert!(fractional.unwrap_err().contains("1.5"));
        let missing = render(&request(MapChoice::Prediction, PredictedMap::Missing, 2.0));
        assert!(missing.unwrap_err().contains("--save-maps"));
        let unreadable = PredictedMap::File(dir.path().join("none.npy"));
        assert!(render(&request(MapChoice::Prediction, unreadable, 2.0)).is_err());
    }
}
