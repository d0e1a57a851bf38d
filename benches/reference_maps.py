"""Side-by-side reference for the `maps` figures: the same ground truth and SEP extraction with
numpy, scipy and scikit-image, timed per call on the inputs that `examples/maps_timing.rs`
writes, checked against its results, and compared with its timings.

Usage (see benches/README.md):
    cargo run --release --example maps_timing -- target/maps_timing
    python benches/reference_maps.py target/maps_timing [REPEATS]

Needs numpy, scipy and scikit-image. Not used by the application or its tests.
"""

import json
import sys
import timeit
from pathlib import Path

import numpy as np
from scipy import ndimage
from skimage.filters import threshold_otsu


def ground_truth(width, height, seps, sigma):
    """DESIGN 4.2, exact: exp(-d^2 / (2 sigma^2)) with d the distance from each pixel centre to
    the nearest SEP, returned as float32 like the maps on disk. Vectorised the way a numpy user
    would: a running minimum of the squared distance, one SEP at a time, over the separable
    dx^2 + dy^2 (the full (H, W, N) broadcast needs half a gigabyte for 50 SEPs on a 1296x966
    frame), then one exp. Float64, as float32 coordinates alone (an ulp of 6e-5 px at x = 1000)
    put values 2e-6 off. (scipy.ndimage.distance_transform_edt measures from pixel centres, so
    it is exact only for SEPs on pixel centres; it does not fit.)"""
    xs = np.arange(width) + 0.5
    ys = np.arange(height) + 0.5
    d2 = np.full((height, width), np.inf)
    for x, y in seps:
        np.minimum(d2, ((ys - y) ** 2)[:, None] + ((xs - x) ** 2)[None, :], out=d2)
    return np.exp(d2 * (-0.5 / sigma**2)).astype(np.float32)


def ground_truth_float32(width, height, seps, sigma):
    """The same in float32 throughout: faster, but about 2e-6 off (float32 coordinates), outside
    the design's 1e-6. Timed for a fair view, not used as the reference."""
    xs = np.arange(width, dtype=np.float32) + np.float32(0.5)
    ys = np.arange(height, dtype=np.float32) + np.float32(0.5)
    d2 = np.full((height, width), np.inf, dtype=np.float32)
    for x, y in seps:
        dx2 = (xs - np.float32(x)) ** 2
        dy2 = (ys - np.float32(y)) ** 2
        np.minimum(d2, dy2[:, None] + dx2[None, :], out=d2)
    return np.exp(d2 * np.float32(-0.5 / sigma**2))


def extract_seps(likelihood):
    """DESIGN 4.3: Otsu's threshold, 8-connected components, likelihood-weighted centre of mass
    (pixel-centre convention) and mean likelihood per component, in label order."""
    t = threshold_otsu(likelihood)
    labels, n = ndimage.label(likelihood > t, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return np.zeros((0, 2)), np.zeros(0)
    index = np.arange(1, n + 1)
    centres = np.array(ndimage.center_of_mass(likelihood, labels, index)) + 0.5
    scores = np.asarray(ndimage.mean(likelihood, labels, index))
    return centres[:, ::-1], scores  # (row, col) -> (x, y)


def best_ms(fn, repeats):
    fn()  # warm-up, as the Rust side
    return min(timeit.repeat(fn, number=1, repeat=repeats)) * 1e3


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    directory = Path(sys.argv[1])
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 20

    case = json.loads((directory / "gt_input.json").read_text())
    width, height, sigma = case["width"], case["height"], case["sigma"]
    seps = case["seps"]
    likelihood = np.load(directory / "map.npy")

    # Same results as the Rust side?
    ours = np.load(directory / "gt.npy")
    gt_error = float(np.abs(ground_truth(width, height, seps, sigma) - ours).max())
    xy, scores = extract_seps(likelihood)
    rust = json.loads((directory / "detections.json").read_text())["seps"]
    same_count = len(rust) == len(scores)
    detect_error = (
        max(
            [abs(r["x"] - p[0]) for r, p in zip(rust, xy)]
            + [abs(r["y"] - p[1]) for r, p in zip(rust, xy)]
            + [abs(r["score"] - s) for r, s in zip(rust, scores)],
            default=0.0,
        )
        if same_count
        else float("inf")
    )
    print(f"check ground truth: max abs difference of the Rust map to the exact one {gt_error:.2e}")
    print(
        f"check extraction: {len(scores)} SEPs here, {len(rust)} in Rust, "
        f"max abs difference {detect_error:.2e} (same label order)"
    )

    gt32_error = float(np.abs(ground_truth_float32(width, height, seps, sigma) - ours).max())
    gt_ms = best_ms(lambda: ground_truth(width, height, seps, sigma), repeats)
    gt32_ms = best_ms(lambda: ground_truth_float32(width, height, seps, sigma), repeats)
    detect_ms = best_ms(lambda: extract_seps(likelihood), repeats)
    h, w = likelihood.shape
    print(
        f"numpy ground truth {width}x{height}, {len(seps)} SEPs, sigma {sigma}: "
        f"{gt_ms:.3f} ms/call (best of {repeats})"
    )
    print(
        f"numpy ground truth in float32 (max abs difference {gt32_error:.2e}): "
        f"{gt32_ms:.3f} ms/call (best of {repeats})"
    )
    print(
        f"scipy extraction {w}x{h} ({len(scores)} SEPs found): "
        f"{detect_ms:.3f} ms/call (best of {repeats})"
    )

    timings = directory / "rust_timings.json"
    if timings.exists():
        rust_ms = json.loads(timings.read_text())
        for name, theirs, key in [
            ("ground truth", gt_ms, "ground_truth_ms"),
            ("ground truth (numpy in float32)", gt32_ms, "ground_truth_ms"),
            ("extraction", detect_ms, "extraction_ms"),
        ]:
            mine = rust_ms[key]
            print(
                f"ratio {name}: rust {mine:.3f} ms / python {theirs:.3f} ms = "
                f"{mine / theirs:.3f} ({theirs / mine:.1f}x faster)"
            )
    ok = gt_error <= 1e-6 and detect_error <= 1e-6
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
