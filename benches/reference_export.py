#!/usr/bin/env python3
"""numpy/scipy reference for benches/export.rs: the same augmentation on the same frames.

Usage: STEMMARK_BENCH_DATASET=/tmp/exp-ds cargo bench --bench export   (writes the frames)
       python3 benches/reference_export.py /tmp/exp-ds [--threads 2]

Per frame: area-average downsampling by 2, R G B NIR stacked as float32 in [0, 1]; for each of
8 rotations x 2 mirrors x 4 random 512x512 crops (the crop rule of src/export/augment.rs):
scipy.ndimage.affine_transform (order=1, bilinear) of the four channels, the validity mask, the
ground truth exp(-d^2 / (2 sigma^2)) over the transformed certain SEPs (windowed like ours), and
the three .npy files written (uint8 input, float32 gt, uint8 mask). Frames run in a thread pool
(scipy releases the GIL in affine_transform). Prints samples per second.
"""
import json
import math
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage

ROT, MIR, CROPS, SIZE, K, SIGMA = 8, 2, 4, 512, 2, 17.0
REACH = 5.677692427555511 * SIGMA


def frames(root):
    for seq in sorted((root / "sequences").iterdir()):
        for rgb in sorted((seq / "rgb").glob("*.png")):
            yield rgb, seq / "nir" / rgb.name, seq / "annotations" / (rgb.stem + ".json")


def load(rgb_path, nir_path):
    rgb = np.asarray(Image.open(rgb_path).convert("RGB"), dtype=np.float32)
    nir = np.asarray(Image.open(nir_path), dtype=np.float32)
    if nir.ndim == 3:
        nir = nir[..., 0]
    h, w = nir.shape[0] // K, nir.shape[1] // K
    stack = np.concatenate([rgb, nir[..., None]], axis=2)[: h * K, : w * K]
    down = stack.reshape(h, K, w, K, 4).mean(axis=(1, 3)) / 255.0
    return np.ascontiguousarray(down.transpose(2, 0, 1)), w, h


def gt_map(seps):
    out = np.zeros((SIZE, SIZE), np.float32)
    idx = np.arange(SIZE) + 0.5
    for x, y in seps:
        if x < -REACH or y < -REACH or x > SIZE + REACH or y > SIZE + REACH:
            continue
        c0, c1 = max(0, int(x - REACH)), min(SIZE, int(x + REACH) + 2)
        r0, r1 = max(0, int(y - REACH)), min(SIZE, int(y + REACH) + 2)
        gx = np.exp(-((idx[c0:c1] - x) ** 2) / (2 * SIGMA**2))
        gy = np.exp(-((idx[r0:r1] - y) ** 2) / (2 * SIGMA**2))
        np.maximum(out[r0:r1, c0:c1], np.outer(gy, gx).astype(np.float32), out=out[r0:r1, c0:c1])
    return out


def export_frame(args):
    (rgb_path, nir_path, ann_path), out, index = args
    img, w, h = load(rgb_path, nir_path)
    plants = json.loads(ann_path.read_text())["plants"] if ann_path.exists() else []
    seps = np.array([p["sep"] for p in plants if not p.get("uncertain")], float).reshape(-1, 2)
    rng = np.random.default_rng(index)
    ones = np.ones((h, w), np.float32)
    half = SIZE / 2
    n = 0
    for r in range(ROT):
        th = 2 * math.pi * r / ROT
        c, s = math.cos(th), math.sin(th)
        for m in range(MIR):
            f = -1.0 if m else 1.0
            M = np.array([[f * c, f * s], [-s, c]])
            Minv = np.linalg.inv(M)
            for _ in range(CROPS):
                ox = rng.integers(0, w - SIZE + 1) if w >= SIZE else (w - SIZE) // 2
                oy = rng.integers(0, h - SIZE + 1) if h >= SIZE else (h - SIZE) // 2
                t = np.array([ox + half, oy + half])
                # output index o (row, col) -> input index; scipy works in (row, col) order
                A = Minv[::-1, ::-1]
                offset = (Minv @ (np.array([0.5, 0.5]) - half) + t - 0.5)[::-1]
                chans = [ndimage.affine_transform(img[ch], A, offset, (SIZE, SIZE), order=1, mode="constant", cval=0.0) for ch in range(4)]
                mask = ndimage.affine_transform(ones, A, offset, (SIZE, SIZE), order=0, mode="constant", cval=0.0) > 0.5
                inp = np.clip(np.rint(np.stack(chans) * 255), 0, 255).astype(np.uint8) * mask
                moved = (seps / K - t) @ M.T + half
                gt = gt_map(moved)
                stem = out / f"{index}_{r}_{m}_{n}"
                np.save(f"{stem}.input.npy", inp)
                np.save(f"{stem}.gt.npy", gt)
                np.save(f"{stem}.mask.npy", mask.astype(np.uint8))
                n += 1
    return n


def main():
    root = Path(sys.argv[1])
    threads = int(sys.argv[sys.argv.index("--threads") + 1]) if "--threads" in sys.argv else 2
    todo = list(frames(root))
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        with ThreadPoolExecutor(threads) as pool:
            total = sum(pool.map(export_frame, [(f, Path(tmp), i) for i, f in enumerate(todo)]))
        secs = time.perf_counter() - start
    print(f"{total} samples from {len(todo)} frames in {secs:.2f} s: {total / secs:.1f} samples/s ({threads} threads)")


if __name__ == "__main__":
    main()
