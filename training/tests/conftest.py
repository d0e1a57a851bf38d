"""Shared fixtures: a fake export written by Python, and (when the stemmark binary is there) a
tiny real dataset and export made by `stemmark synth` and `stemmark export`."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
import torch

import fakes
from stemmark_train.validate import find_stemmark

# Two cores: keep torch from oversubscribing them in the tests.
torch.set_num_threads(min(2, os.cpu_count() or 1))


@pytest.fixture(scope="session")
def fake_export(tmp_path_factory) -> Path:
    return fakes.make_export(tmp_path_factory.mktemp("fake_export"), frames=6, val_frames=2)


@pytest.fixture(scope="session")
def stemmark_bin() -> Path:
    b = find_stemmark()
    if b is None:
        pytest.skip("no stemmark binary: set STEMMARK_BIN or build target/debug/stemmark (cargo build)")
    return b


def run_bin(binary: Path, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    p = subprocess.run([str(binary), "--quiet", *args], capture_output=True, text=True, timeout=timeout)
    if p.returncode != 0:
        raise AssertionError(f"stemmark {' '.join(args)} failed ({p.returncode}):\n{p.stderr}\n{p.stdout}")
    return p


def has_subcommand(binary: Path, name: str) -> bool:
    p = subprocess.run([str(binary), name, "--help"], capture_output=True, text=True)
    return p.returncode == 0


#: The sequence and frame count of the tiny real dataset.
SEQUENCE = "A-W4"
FRAMES = 2


@pytest.fixture(scope="session")
def synth_dataset(stemmark_bin, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "ds"
    run_bin(stemmark_bin, "synth", "--out", str(out), "--sequences", SEQUENCE, "--frames", str(FRAMES))
    return out


@pytest.fixture(scope="session")
def real_export(stemmark_bin, synth_dataset, tmp_path_factory) -> Path:
    """One whole downsampled frame per sample (648 x 648, the overhang masked)."""
    out = tmp_path_factory.mktemp("export") / "exp"
    run_bin(
        stemmark_bin, "export", str(synth_dataset), "--train", SEQUENCE, "--rotations", "1", "--mirrors", "1",
        "--crops", "1", "--crop-size", "648", "--out", str(out),
    )
    return out


@pytest.fixture(scope="session")
def real_export_rotated(stemmark_bin, synth_dataset, tmp_path_factory) -> Path:
    """8 rotations x 2 mirrors of one 256 x 256 crop per frame: the Rust side's own rotations."""
    out = tmp_path_factory.mktemp("export_rot") / "exp"
    run_bin(
        stemmark_bin, "export", str(synth_dataset), "--train", SEQUENCE, "--rotations", "8", "--mirrors", "2",
        "--crops", "1", "--crop-size", "256", "--seed", "3", "--out", str(out),
    )
    return out
