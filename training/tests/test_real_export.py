"""The loader against real exports written by `stemmark export` (skipped without the binary)."""

import json
import math

import numpy as np
import pytest

from stemmark_train.data import Export, Geometry, SepDataset, Augment, load_input, load_mask, render_gt, warp


def test_manifest_and_parameters(real_export):
    e = Export(real_export)
    assert e.records and all(r.split == "train" for r in e.records)
    assert e.sigma_px == 17.0 and e.downsample == 2
    r = e.records[0]
    assert r.size == (648, 648)
    x = np.load(r.input_path)
    assert x.shape == (4, 648, 648) and x.dtype == np.uint8
    assert 0.7 < r.valid_fraction < 0.8  # 648 x 483 of 648 x 648


def test_unturned_full_crop_reproduces_the_export(real_export):
    e = Export(real_export)
    for r in e.records:
        src, mask = load_input(r), load_mask(r)
        w, h = r.size
        crop, cmask = warp(src, mask, Geometry(0.0, False, 1.0, (w / 2, h / 2), (w, h)))
        assert np.array_equal(cmask, mask)
        assert np.array_equal(crop, src * mask[None])
        gt = np.load(r.gt_path)
        ours = render_gt(h, w, Geometry(0.0, False, 1.0, (w / 2, h / 2), (w, h)).apply(r.certain), e.sigma_px)
        valid = mask == 1
        assert np.abs(ours - gt)[valid].max() < 1e-5
        assert np.abs(ours - gt).max() < 1e-5
        assert len(r.certain) > 0 and gt.max() > 0.5


def geometry_between(t0, t1, size):
    """The Geometry taking sample-0 pixels to sample-1 pixels, both given as transforms from
    full-resolution px: A = T1 T0^-1 = F R (up to translation)."""
    a = np.asarray(t1) @ np.linalg.inv(np.asarray(t0))
    m = a[:2, :2]
    mirrored = np.linalg.det(m) < 0
    r = m.copy()
    if mirrored:
        r[0] = -r[0]
    angle = math.atan2(r[0, 1], r[0, 0])
    centre = np.linalg.inv(a) @ np.array([size[0] / 2, size[1] / 2, 1.0])
    return Geometry(angle, bool(mirrored), 1.0, (centre[0], centre[1]), size)


def test_rotations_agree_with_the_rust_export(real_export, real_export_rotated):
    """Our warp of the 0-degree whole-frame sample against the Rust export's own rotated and
    mirrored crops of the same frame: same pixels (to the 8-bit rounding of both), same mask,
    same ground truth."""
    full = {r.frame: r for r in Export(real_export).records}
    rot = Export(real_export_rotated)
    checked = 0
    for r in rot.records:
        src = full[r.frame]
        geom = geometry_between(src.raw["transform"], r.raw["transform"], r.size)
        assert abs(math.degrees(geom.angle_rad) % 360 - r.raw["rotation_deg"] % 360) < 1e-6 or abs(
            (math.degrees(geom.angle_rad) - r.raw["rotation_deg"]) % 360
        ) < 1e-6
        assert geom.mirrored == r.raw["mirrored"]
        crop, cmask = warp(*_loaded(src), geom)
        want, wmask = load_input(r), load_mask(r)
        assert (cmask == wmask).mean() > 0.995
        both = (cmask == 1) & (wmask == 1)
        # Away from the valid region's border (where rounding decides validity).
        inner = both.copy()
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                inner &= np.roll(np.roll(both, dy, 0), dx, 1)
        assert inner.mean() > 0.5
        assert np.abs(crop[:, inner] - want[:, inner]).max() <= 1.01 / 255
        gt = render_gt(r.size[1], r.size[0], geom.apply(src.certain), rot.sigma_px)
        assert np.abs(gt - np.load(r.gt_path)).max() < 1e-5
        checked += 1
    assert checked >= 16


def _loaded(r):
    return load_input(r), load_mask(r)


def test_dataset_on_a_real_export(real_export):
    e = Export(real_export)
    ds = SepDataset(e.records, sigma_px=17.0, augment=Augment(crop=256), seed=0)
    for i in range(len(ds)):
        x, g, m = ds[(0, i)]
        assert x.shape == (4, 256, 256) and g.shape == (1, 256, 256)
        assert float(m.mean()) > 0.5
