"""Training smoke tests: a few steps on a tiny export, loss goes down, ONNX written; exact
resume; torchrun with two CPU processes."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from stemmark_train.model import build_model
from stemmark_train.onnx_export import read_metadata
from stemmark_train.train import run

ort = pytest.importorskip("onnxruntime")

TRAINING = Path(__file__).resolve().parents[1]


def common(export, out, *extra):
    return ["--data", str(export), "--out", str(out), "--preset", "small", "--workers", "0", "--device", "cpu", "--no-progress", *extra]


def test_smoke_loss_goes_down_and_onnx_is_written(fake_export, tmp_path):
    out = tmp_path / "m.onnx"
    log = tmp_path / "log.jsonl"
    # Fixed crops (no augmentation): the loss must fall as the model fits them.
    args = ["--steps", "16", "--batch", "6", "--crop", "48", "--lr", "1e-2", "--schedule", "constant", "--no-augment"]
    assert run(common(fake_export, out, *args, "--log-json", str(log), "--warmup", "0")) == 0
    epochs = [json.loads(l) for l in log.read_text().splitlines()]
    epochs = [e for e in epochs if e["kind"] == "epoch"]
    assert len(epochs) == 16
    assert epochs[-1]["train_loss"] < 0.5 * epochs[0]["train_loss"], [e["train_loss"] for e in epochs]
    assert epochs[-1]["val_loss"] is not None
    # The ONNX file, its metadata, and onnxruntime against torch on a non-square input.
    meta = read_metadata(out)
    assert meta["stemmark.sigma_px"] == "6" and meta["stemmark.preset"] == "small"
    assert meta["stemmark.contract"] == "1" and "16 steps" in meta["stemmark.description"]
    ckpt = torch.load(tmp_path / "m.onnx.ckpt" / "last.pt", map_location="cpu", weights_only=False)
    assert ckpt["step"] == 16
    m = build_model("small")
    m.load_state_dict(ckpt["model"])
    m.eval()
    x = np.random.default_rng(0).random((1, 4, 48, 80), dtype=np.float32)
    with torch.no_grad():
        want = m(torch.from_numpy(x)).numpy()
    got = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(None, {"input": x})[0]
    assert np.abs(got - want).max() < 1e-4


def test_resume_continues_exactly(fake_export, tmp_path):
    args = ["--steps", "5", "--batch", "2", "--crop", "32", "--checkpoint-every", "2"]
    straight = tmp_path / "a.onnx"
    assert run(common(fake_export, straight, *args)) == 0
    cut = tmp_path / "b.onnx"
    # Stops mid-epoch (3 steps per epoch), resumes there.
    assert run(common(fake_export, cut, *args, "--stop-after-steps", "4")) == 0
    assert torch.load(tmp_path / "b.onnx.ckpt" / "last.pt", weights_only=False)["step"] == 4
    assert run(common(fake_export, cut, *args, "--resume")) == 0
    a = torch.load(tmp_path / "a.onnx.ckpt" / "last.pt", weights_only=False)
    b = torch.load(tmp_path / "b.onnx.ckpt" / "last.pt", weights_only=False)
    assert a["step"] == b["step"] == 5
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k


def test_resume_refuses_other_arguments(fake_export, tmp_path):
    out = tmp_path / "c.onnx"
    assert run(common(fake_export, out, "--steps", "1", "--batch", "2", "--crop", "32")) == 0
    with pytest.raises(SystemExit, match="batch"):
        run(common(fake_export, out, "--steps", "1", "--batch", "3", "--crop", "32", "--resume"))


def test_validation_is_skipped_without_the_binary(fake_export, tmp_path, capsys):
    out = tmp_path / "d.onnx"
    assert run(common(fake_export, out, "--steps", "1", "--batch", "2", "--crop", "32", "--val-dataset", str(tmp_path), "--stemmark", str(tmp_path / "no-such-binary"))) == 0
    assert "validation skipped" in capsys.readouterr().out
    assert out.is_file()


def test_torchrun_two_cpu_processes(fake_export, tmp_path):
    out = tmp_path / "ddp.onnx"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(TRAINING)}
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
        "-m", "stemmark_train", *common(fake_export, out, "--steps", "2", "--batch", "2", "--crop", "32", "--threads", "1"),
    ]
    # Its own process group, so that a hang leaves no worker behind.
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path, start_new_session=True)
    try:
        stdout, stderr = p.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        raise
    assert p.returncode == 0, stderr[-3000:]
    assert "2 process(es)" in stdout
    assert out.is_file()
    ckpt = torch.load(tmp_path / "ddp.onnx.ckpt" / "last.pt", weights_only=False)
    assert ckpt["step"] == 2 and ckpt["config"]["world"] == 2
