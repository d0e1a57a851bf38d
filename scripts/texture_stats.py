#!/usr/bin/env python3
"""Second-order (texture) statistics of a dataset's frames, measured as in DESIGN §5.

DESIGN §5 gives the figures of the real camera: 800 random 96×96 patches of 40 frames, the frames
taken every second pixel (``img[::2, ::2]``); per patch the mean Sobel gradient magnitude
``np.hypot(scipy.ndimage.sobel(x, axis=1), scipy.ndimage.sobel(x, axis=0))`` and the mean
``abs(scipy.ndimage.laplace(x))``, with ``x`` the patch as float64 of the 8-bit values; both
averaged over the patches. Real: red gradient 55.7, red |Laplacian| 13.6, NIR gradient 55.2,
NIR |Laplacian| 12.2.

This script does exactly that on a dataset in our layout (``<dataset>/sequences/<seq>/rgb/*.png``
and ``nir/*.png``, same file names in both):

* up to 40 frames are drawn without replacement from all frames of the chosen sequences (all of
  them when there are fewer), with ``numpy.random.default_rng(--seed)``;
* each of the 800 patches picks one of those frames uniformly and a uniform top-left corner in the
  half-resolution frame (``img[::2, ::2]``, 648×483 for 1296×966), the same place in red and NIR;
* the filters run on the 96×96 patch itself (scipy's default ``mode="reflect"`` at its border);
* red is channel 0 of the RGB PNG, NIR the single-channel NIR PNG; 16-bit frames are divided by
  257 so that every figure is on the 8-bit scale.

Usage:
    python scripts/texture_stats.py DATASET [--sequences A-W4,B-W5] [--per-sequence]
        [--patches 800] [--frames 40] [--seed 0] [--features OUT.csv] [--json]

``--per-sequence`` repeats the measurement on each sequence alone (the same sampling per
sequence). ``--features`` writes, per patch, a few simple features (mean, std, gradient and
|Laplacian| of red and NIR, and the NDVI mean) for a real-vs-generated classifier.

Needs numpy, scipy and pillow (for example ``python3 -m venv ../venv &&
../venv/bin/pip install numpy scipy pillow``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage

PATCH = 96
REAL = {
    "red_gradient": 55.7,
    "red_laplacian": 13.6,
    "nir_gradient": 55.2,
    "nir_laplacian": 12.2,
}


def frame_pairs(dataset: Path, sequences: list[str] | None) -> list[tuple[str, Path, Path]]:
    root = dataset / "sequences"
    if not root.is_dir():
        sys.exit(f"{root} is not a folder: not a dataset in our layout")
    out = []
    for seq_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        if sequences and seq_dir.name not in sequences:
            continue
        for rgb in sorted((seq_dir / "rgb").glob("*.png")):
            nir = seq_dir / "nir" / rgb.name
            if nir.is_file():
                out.append((seq_dir.name, rgb, nir))
    return out


def load_8bit(path: Path, channel: int | None) -> np.ndarray:
    img = np.asarray(Image.open(path))
    scale = 257.0 if img.dtype == np.uint16 or img.max(initial=0) > 255 else 1.0
    if img.ndim == 3:
        img = img[..., channel if channel is not None else 0]
    return img.astype(np.float64) / scale


def patch_figures(x: np.ndarray) -> tuple[float, float]:
    grad = np.hypot(ndimage.sobel(x, axis=1), ndimage.sobel(x, axis=0)).mean()
    lap = np.abs(ndimage.laplace(x)).mean()
    return float(grad), float(lap)


def measure(pairs, patches: int, frames: int, seed: int, features: list | None = None) -> dict:
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(pairs), size=min(frames, len(pairs)), replace=False)
    cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    sums = {k: 0.0 for k in REAL}
    for _ in range(patches):
        f = int(chosen[rng.integers(len(chosen))])
        if f not in cache:
            seq, rgb, nir = pairs[f]
            cache[f] = (load_8bit(rgb, 0)[::2, ::2], load_8bit(nir, None)[::2, ::2])
        red, nir = cache[f]
        h, w = red.shape
        r0 = int(rng.integers(h - PATCH + 1))
        c0 = int(rng.integers(w - PATCH + 1))
        pr = red[r0 : r0 + PATCH, c0 : c0 + PATCH]
        pn = nir[r0 : r0 + PATCH, c0 : c0 + PATCH]
        rg, rl = patch_figures(pr)
        ng, nl = patch_figures(pn)
        sums["red_gradient"] += rg
        sums["red_laplacian"] += rl
        sums["nir_gradient"] += ng
        sums["nir_laplacian"] += nl
        if features is not None:
            s = pr + pn
            ndvi = np.where(s > 0, (pn - pr) / np.where(s > 0, s, 1), 0).mean()
            features.append(
                {
                    "sequence": pairs[f][0],
                    "frame": pairs[f][1].name,
                    "row": 2 * r0,
                    "col": 2 * c0,
                    "red_mean": pr.mean(),
                    "red_std": pr.std(),
                    "nir_mean": pn.mean(),
                    "nir_std": pn.std(),
                    "ndvi_mean": ndvi,
                    "red_gradient": rg,
                    "red_laplacian": rl,
                    "nir_gradient": ng,
                    "nir_laplacian": nl,
                }
            )
    return {k: v / patches for k, v in sums.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--sequences", help="comma-separated sequence ids (default: all)")
    ap.add_argument("--per-sequence", action="store_true")
    ap.add_argument("--patches", type=int, default=800)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--features", type=Path, help="write per-patch features to this CSV")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = ap.parse_args()

    wanted = args.sequences.split(",") if args.sequences else None
    pairs = frame_pairs(args.dataset, wanted)
    if not pairs:
        sys.exit("no frames with both an RGB and a NIR image")
    results = {}
    feats: list | None = [] if args.features else None
    results["all"] = measure(pairs, args.patches, args.frames, args.seed, feats)
    if args.per_sequence:
        for seq in sorted({p[0] for p in pairs}):
            sub = [p for p in pairs if p[0] == seq]
            results[seq] = measure(sub, args.patches, args.frames, args.seed)
    if feats is not None:
        with open(args.features, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(feats[0]))
            writer.writeheader()
            writer.writerows(feats)
    if args.json:
        print(json.dumps({"real": REAL, **results}, indent=2))
        return
    print(f"{'':10} {'red grad':>9} {'red |lap|':>9} {'NIR grad':>9} {'NIR |lap|':>9}")
    for name, r in [("real", REAL), *results.items()]:
        print(
            f"{name:10} {r['red_gradient']:9.1f} {r['red_laplacian']:9.1f} "
            f"{r['nir_gradient']:9.1f} {r['nir_laplacian']:9.1f}"
        )


if __name__ == "__main__":
    main()
