"""tract (through `stemmark predict --save-maps`), onnxruntime and torch agree within 1e-4 on the
same preprocessed frames (skipped without the binary or its `predict`).

Preprocessing, as the app does it (README "Preprocessing contract"): the full-resolution PNGs ->
area-average downsample by 2 (floor of size / 2, mean of each 2 x 2 block) -> R, G, B, NIR ->
divide by 255 (8-bit) or 65535 (16-bit) -> pad bottom/right to a multiple of 16 by edge
replication -> infer -> crop back.
"""

from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import SEQUENCE, has_subcommand, run_bin
from stemmark_train.model import STRIDE, build_model
from stemmark_train.onnx_export import export_onnx, randomize_for_benchmark

ort = pytest.importorskip("onnxruntime")
Image = pytest.importorskip("PIL.Image")

#: Where `stemmark predict --save-maps` keeps a frame's likelihood map, under its --out folder.
MAP_PATH = "{sequence}/{frame}.npy"
REPO = Path(__file__).resolve().parents[2]


def read_png(path: Path) -> tuple[np.ndarray, int]:
    """(H, W, C) integer array and its maximum value (255 or 65535)."""
    img = Image.open(path)
    if img.mode in ("I;16", "I;16B", "I;16L", "I"):
        return np.asarray(img, dtype=np.uint16)[..., None], 65535
    if img.mode not in ("RGB", "L", "RGBA", "LA"):
        raise ValueError(f"{path}: PNG mode {img.mode} is not supported by the test's reader")
    a = np.asarray(img)
    return (a if a.ndim == 3 else a[..., None]), 255


def preprocess(rgb_path: Path, nir_path: Path) -> np.ndarray:
    """(4, H/2, W/2) float32, as `Network::prepare` (downsample_stack) computes it."""
    rgb, max_rgb = read_png(rgb_path)
    nir, max_nir = read_png(nir_path)
    assert max_rgb == max_nir
    planes = np.concatenate([rgb[..., :3], nir[..., :1]], axis=2).astype(np.int64)
    h, w = planes.shape[0] // 2, planes.shape[1] // 2
    p = planes[: 2 * h, : 2 * w]
    sums = p[0::2, 0::2] + p[1::2, 0::2] + p[0::2, 1::2] + p[1::2, 1::2]
    scale = 1.0 / (4.0 * max_rgb)
    return (sums.astype(np.float64) * scale).astype(np.float32).transpose(2, 0, 1).copy()


def pad(x: np.ndarray) -> np.ndarray:
    _, h, w = x.shape
    ph, pw = -h % STRIDE, -w % STRIDE
    return np.pad(x, ((0, 0), (0, ph), (0, pw)), mode="edge")


def frames_of(dataset: Path, sequence: str) -> list[tuple[str, Path, Path]]:
    for name in (sequence, sequence.replace("-", "_")):
        seq = dataset / "sequences" / name
        if seq.is_dir():
            break
    else:
        raise AssertionError(f"no sequence folder for {sequence} in {dataset}")
    out = []
    for rgb in sorted((seq / "rgb").iterdir()):
        nir = next((seq / "nir").glob(rgb.stem + ".*"))
        out.append((rgb.stem, rgb, nir))
    return out


def test_tract_onnxruntime_and_torch_agree(stemmark_bin, synth_dataset, tmp_path):
    if not has_subcommand(stemmark_bin, "predict"):
        pytest.skip("this stemmark has no `predict` subcommand yet")
    torch.manual_seed(0)
    model = randomize_for_benchmark(build_model("base"), seed=3).eval()
    onnx_path = export_onnx(model, tmp_path / "m.onnx", preset="base", sigma_px=17, description="agreement test")
    pred = tmp_path / "pred"
    run_bin(stemmark_bin, "predict", str(synth_dataset), "--model", str(onnx_path), "--sequence", SEQUENCE, "--save-maps", "--out", str(pred))
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    frames = frames_of(synth_dataset, SEQUENCE)
    assert frames
    for frame, rgb, nir in frames:
        x = preprocess(rgb, nir)
        _, h, w = x.shape
        tract = np.load(pred / MAP_PATH.format(sequence=SEQUENCE, frame=frame))
        assert tract.dtype == np.float32 and tract.shape == (h, w)
        xp = pad(x)[None]
        onnxrt = session.run(["likelihood"], {"input": xp})[0][0, 0, :h, :w]
        with torch.no_grad():
            ours = model(torch.from_numpy(xp))[0, 0, :h, :w].numpy()
        assert np.abs(onnxrt - ours).max() < 1e-4
        assert np.abs(tract - onnxrt).max() < 1e-4
        assert np.abs(tract - ours).max() < 1e-4
        assert tract.std() > 1e-3  # a map with structure, not a constant


def builtin_models() -> list[Path]:
    return sorted((REPO / "assets").rglob("*.onnx")) if (REPO / "assets").is_dir() else []


@pytest.mark.parametrize("model_path", builtin_models() or [None], ids=lambda p: p.name if p else "none")
def test_builtin_model_tract_and_onnxruntime_agree(stemmark_bin, synth_dataset, tmp_path, model_path):
    """The shipped model(s) in assets/ (assets/network/stemmark-sep.onnx): tract against
    onnxruntime (torch would need the checkpoint)."""
    if model_path is None:
        pytest.skip("no ONNX model in assets/ yet")
    if not has_subcommand(stemmark_bin, "predict"):
        pytest.skip("this stemmark has no `predict` subcommand yet")
    pred = tmp_path / "pred"
    run_bin(stemmark_bin, "predict", str(synth_dataset), "--model", str(model_path), "--sequence", SEQUENCE, "--save-maps", "--out", str(pred))
    session = ort.InferenceSession(str(model_path), providers=["CPUExecutionProvider"])
    for frame, rgb, nir in frames_of(synth_dataset, SEQUENCE):
        x = preprocess(rgb, nir)
        _, h, w = x.shape
        tract = np.load(pred / MAP_PATH.format(sequence=SEQUENCE, frame=frame))
        onnxrt = session.run(["likelihood"], {"input": pad(x)[None]})[0][0, 0, :h, :w]
        assert np.abs(tract - onnxrt).max() < 1e-4
