"""The on-the-fly augmentation, checked against independent computations (brute-force ground
truth, explicit rotation formulas, a float64 bilinear written here, numpy's rot90 and flips)."""

import math

import numpy as np
import pytest
import torch

from stemmark_train.data import (
    Augment,
    EpochSampler,
    Export,
    Geometry,
    Photometric,
    SepDataset,
    gaussian_blur,
    load_input,
    load_mask,
    photometric,
    render_gt,
    warp,
)

SIGMA = 6.0


def brute_gt(h, w, seps, sigma):
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    if len(seps) == 0:
        return np.zeros((h, w))
    d2 = np.min([(xx - x) ** 2 + (yy - y) ** 2 for x, y in seps], axis=0)
    return np.exp(-d2 / (2 * sigma**2))


def forward(points, angle, mirrored, centre, size):
    """Sample px -> crop px, written out: s' = F R (p - t) + c/2, R = [[cos, sin], [-sin, cos]]."""
    c, s = math.cos(angle), math.sin(angle)
    out = []
    for x, y in points:
        dx, dy = x - centre[0], y - centre[1]
        u, v = c * dx + s * dy, -s * dx + c * dy
        if mirrored:
            u = -u
        out.append((u + size[0] / 2, v + size[1] / 2))
    return np.array(out).reshape(-1, 2)


def backward_grid(angle, mirrored, centre, size):
    """Crop pixel centres -> sample px, inverting `forward` by hand: (h, w) arrays x, y."""
    w, h = size
    jj, ii = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    qx, qy = jj - w / 2, ii - h / 2
    if mirrored:
        qx = -qx
    c, s = math.cos(angle), math.sin(angle)
    return centre[0] + c * qx - s * qy, centre[1] + s * qx + c * qy


def reference_bilinear(img, x, y):
    """Plain bilinear interpolation in float64 at continuous positions (pixel centres at +0.5),
    written here independently of the loader (edge pixels repeated beyond the border)."""
    c, h, w = img.shape
    u, v = x - 0.5, y - 0.5
    x0, y0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fx, fy = u - x0, v - y0
    at = lambda yy, xx: img[:, np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)].astype(np.float64)
    top = at(y0, x0) * (1 - fx) + at(y0, x0 + 1) * fx
    bottom = at(y0 + 1, x0) * (1 - fx) + at(y0 + 1, x0 + 1) * fx
    return top * (1 - fy) + bottom * fy


def test_render_gt_matches_the_formula():
    rng = np.random.default_rng(0)
    seps = np.concatenate([rng.uniform(-20, 90, (7, 2)), [[10.5, 10.5], [-30.0, 5.0]]])
    for sigma in (3.0, 6.0, 17.0):
        got = render_gt(50, 70, seps, sigma)
        assert got.dtype == np.float32 and got.shape == (50, 70)
        assert np.abs(got - brute_gt(50, 70, seps, sigma)).max() < 1e-6
    assert not render_gt(8, 9, np.zeros((0, 2)), 5.0).any()
    with pytest.raises(ValueError):
        render_gt(8, 8, np.zeros((0, 2)), 0.0)


def test_export_reader(fake_export):
    e = Export(fake_export)
    assert len(e.split("train")) == 6 and len(e.split("val")) == 2
    assert e.sigma_px == SIGMA and e.downsample == 2
    r = e.records[0]
    # Uncertain SEPs are not in the ground truth's list.
    assert len(r.uncertain) == 1 and len(r.certain) == 3
    gt = np.load(r.gt_path)
    assert np.abs(render_gt(gt.shape[0], gt.shape[1], r.certain, SIGMA) - gt).max() < 1e-6


@pytest.mark.parametrize("index", [0, 1, 2, 3])
def test_item_ground_truth_is_the_formula_over_the_transformed_seps(fake_export, index):
    e = Export(fake_export)
    ds = SepDataset(e.split("train"), sigma_px=SIGMA, augment=Augment(crop=96), seed=5)
    rec = e.split("train")[index]
    for epoch in range(3):
        it = ds.item(epoch, index)
        g = it.geometry
        seps = forward(rec.certain, g.angle_rad, g.mirrored, g.centre, g.size) if g.scale == 1 else None
        assert seps is not None
        assert np.abs(seps - it.seps).max() < 1e-9
        assert np.abs(it.gt - brute_gt(96, 96, seps, SIGMA)).max() < 1e-6
        # Uncertain SEPs are transformed too, but leave no trace in the map.
        unc = forward(rec.uncertain, g.angle_rad, g.mirrored, g.centre, g.size)
        assert np.abs(unc - it.uncertain).max() < 1e-9


@pytest.mark.parametrize("angle_deg,mirrored", [(37.0, False), (123.4, True), (-71.0, False)])
def test_rotated_crop_matches_an_independent_resampling(fake_export, angle_deg, mirrored):
    e = Export(fake_export)
    rec = e.split("train")[0]
    src, mask = load_input(rec), load_mask(rec)
    # A crop centred near an SEP, so that the SEP is inside.
    sx, sy = rec.certain[0]
    centre, size = (float(sx) + 7.3, float(sy) - 4.1), (80, 64)
    geom = Geometry(math.radians(angle_deg), mirrored, 1.0, centre, size)
    crop, cmask = warp(src, mask, geom, scale=1.0)
    x, y = backward_grid(geom.angle_rad, mirrored, centre, size)
    want = reference_bilinear(src, x, y)
    rows = np.nonzero(mask.any(1))[0]
    y_lo, y_hi = rows[0] + 0.5, rows[-1] + 0.5
    inner = (x >= 0.5) & (x <= mask.shape[1] - 0.5) & (y >= y_lo) & (y <= y_hi)
    assert inner.mean() > 0.5
    # float32 positions in the loader: within 2e-5 of the float64 reference.
    assert np.abs(crop[:, inner] - want[:, inner]).max() < 2e-5
    # The mask: 1 inside the frame's footprint, 0 outside.
    outside = (x < 0) | (x > mask.shape[1]) | (y < rows[0]) | (y > rows[-1] + 1)
    assert (cmask[inner] == 1).all() and (cmask[outside] == 0).all()
    assert (crop[:, cmask == 0] == 0).all()
    # The SEP's pixel: the same source pixel, and it is on the plant (bright NIR).
    (px, py), = forward(rec.certain[:1], geom.angle_rad, mirrored, centre, size)
    i, j = int(py), int(px)
    assert 0 <= i < size[1] and 0 <= j < size[0]
    assert np.abs(crop[:, i, j] - want[:, i, j]).max() < 2e-5
    si, sj = int(sy), int(sx)
    assert crop[3, i, j] > 0.6 and abs(crop[3, i, j] - src[3, si, sj]) < 0.1


def test_quarter_turns_and_mirrors_are_exact_copies(fake_export):
    rec = Export(fake_export).records[0]
    src, mask = load_input(rec), load_mask(rec)
    h, w = mask.shape
    centre = (w / 2, h / 2)
    for k in range(4):
        for mirrored in (False, True):
            crop, cmask = warp(src, mask, Geometry(k * math.pi / 2, mirrored, 1.0, centre, (w, h)))
            want = np.rot90(src, k, axes=(1, 2))
            want_mask = np.rot90(mask, k)
            if mirrored:
                want, want_mask = want[:, :, ::-1], want_mask[:, ::-1]
            assert np.array_equal(cmask, want_mask)
            assert np.array_equal(crop, want * want_mask[None])


def test_crop_overhanging_the_source_is_masked(fake_export):
    rec = Export(fake_export).records[0]
    src, mask = load_input(rec), load_mask(rec)
    h, w = mask.shape
    geom = Geometry(math.radians(20), False, 1.0, (5.0, 30.0), (96, 96))
    crop, cmask = warp(src, mask, geom)
    x, y = backward_grid(geom.angle_rad, False, geom.centre, geom.size)
    rows = np.nonzero(mask.any(1))[0]
    out = (x < 0) | (x > w) | (y < rows[0]) | (y > rows[-1] + 1)
    assert out.any() and (~out).any()
    assert (cmask[out] == 0).all()
    assert (cmask[(~out) & (x > 0.01) & (y > rows[0] + 0.01) & (y < rows[-1] + 0.99)] == 1).all()
    assert (crop[:, cmask == 0] == 0).all()


def test_nir_misregistration_shifts_nir_only(fake_export):
    rec = Export(fake_export).records[0]
    src, mask = load_input(rec), load_mask(rec)
    geom = Geometry(0.0, False, 1.0, (80.0, 80.0), (64, 64))
    a, _ = warp(src, mask, geom)
    b, _ = warp(src, mask, geom, nir_shift=(2.0, -1.0))
    assert np.array_equal(a[:3], b[:3])
    # The crop's pixel (i, j) is the sample's (i + 48, j + 48); NIR now from (i + 47, j + 50).
    assert np.array_equal(b[3, 10:50, 10:50], src[3, 57:97, 60:100])


def test_items_are_deterministic_and_vary(fake_export):
    e = Export(fake_export)
    a = SepDataset(e.split("train"), sigma_px=SIGMA, augment=Augment(crop=64), seed=1)
    b = SepDataset(e.split("train"), sigma_px=SIGMA, augment=Augment(crop=64), seed=1)
    for key in [(0, 0), (3, 2)]:
        for t, u in zip(a[key], b[key]):
            assert torch.equal(t, u)
    x, g, m = a[(0, 0)]
    assert x.shape == (4, 64, 64) and g.shape == (1, 64, 64) and m.shape == (1, 64, 64)
    assert x.dtype == torch.float32 and 0 <= float(x.min()) and float(x.max()) <= 1
    assert not torch.equal(a[(0, 0)][0], a[(1, 0)][0])
    c = SepDataset(e.split("train"), sigma_px=SIGMA, augment=Augment(crop=64), seed=2)
    assert not torch.equal(a[(0, 0)][0], c[(0, 0)][0])


def test_crops_are_mostly_valid(fake_export):
    e = Export(fake_export)
    ds = SepDataset(e.split("train"), sigma_px=SIGMA, augment=Augment(crop=64, min_valid=0.75), seed=0)
    fractions = [ds.item(ep, i).mask.mean() for ep in range(3) for i in range(len(ds))]
    assert np.median(fractions) >= 0.75


def test_photometric_stays_in_range_and_changes_the_image():
    rng = np.random.default_rng(0)
    img = rng.random((4, 32, 32), dtype=np.float32)
    always = Photometric(p_gain=1, p_gamma=1, p_blur=1, p_gray=1, p_noise=1, p_quantise=1)
    out = photometric(img, rng, always)
    assert out.shape == img.shape and out.dtype == np.float32
    assert out.min() >= 0 and out.max() <= 1 and not np.allclose(out, img)
    never = Photometric(p_gain=0, p_gamma=0, p_blur=0, p_gray=0, p_noise=0, p_quantise=0)
    assert np.array_equal(photometric(img, rng, never), img)


def test_gaussian_blur_keeps_constants_and_mass():
    x = np.full((2, 20, 30), 0.4, dtype=np.float32)
    assert np.allclose(gaussian_blur(x, 1.2), 0.4, atol=1e-6)
    d = np.zeros((1, 21, 21), dtype=np.float32)
    d[0, 10, 10] = 1
    b = gaussian_blur(d, 1.0)
    assert abs(b.sum() - 1) < 1e-5 and b[0, 10, 10] < 0.2


def test_epoch_sampler_shards_and_skips():
    full = EpochSampler(10, epoch=3, seed=0).keys()
    assert sorted(i for _, i in full) == list(range(10)) and {e for e, _ in full} == {3}
    r0 = EpochSampler(10, epoch=3, seed=0, rank=0, world=2).keys()
    r1 = EpochSampler(10, epoch=3, seed=0, rank=1, world=2).keys()
    assert len(r0) == len(r1) == 5 and not set(r0) & set(r1)
    assert EpochSampler(10, epoch=3, seed=0, start=4).keys() == full[4:]
    assert EpochSampler(10, epoch=4, seed=0).keys() != full
    rep = EpochSampler(4, epoch=1, seed=0, repeats=2).keys()
    assert sorted(rep) == [(e, i) for e in (2, 3) for i in range(4)]
