"""Reading `stemmark eval`'s report.json, and validation inside training (with the binary)."""

import json

import pytest
import torch

from conftest import SEQUENCE, has_subcommand
from stemmark_train.train import run
from stemmark_train.validate import find_stemmark, read_report


def summary(ap, mad_mm, mad_px):
    return {
        "threshold": {"distance": "12mm", "px": 40.0, "mm": 12.0},
        "ap": ap, "mad_px": mad_px, "mad_mm": mad_mm, "tp": 5, "fp": 1, "fn": 2, "ignored": 0, "n_gt": 7, "n_detections": 6,
    }


def test_read_report(tmp_path):
    row = lambda name, ap: {"sequence": name, "n_frames": 2, "n_gt": 7, "n_uncertain": 0, "n_detections": 6,
                            "table": summary(ap, 2.5, 8.3), "curves": [], "merged_count": 0}
    report = {
        "format": "stemmark-evaluation-report", "version": 1, "dataset_name": "x", "gsd_mm_per_px": 0.3,
        "table_threshold": {"distance": "12mm", "px": 40.0, "mm": 12.0}, "curve_thresholds": [],
        "sequences": [row("A-W4", 0.9), row("B-W5", 0.7)], "overall": row("overall", 0.8), "merged": [],
    }
    (tmp_path / "report.json").write_text(json.dumps(report))
    r = read_report(tmp_path)
    assert [s.sequence for s in r.sequences] == ["A-W4", "B-W5"]
    assert r.mean_ap == pytest.approx(0.8) and r.threshold == "12 mm"
    assert r.sequences[0].mad_mm == 2.5 and r.overall.ap == 0.8
    assert "A-W4 AP 0.900 MAD 2.50 mm" in r.summary()
    # No true positive anywhere: no best F1, no cut-off.
    assert r.score_cut_off is None and r.as_dict()["score_cut_off"] is None


def test_the_cut_off_is_the_overall_best_f1(tmp_path):
    table = dict(summary(0.8, 2.5, 8.3), best_f1={"score": 0.42, "precision": 0.9, "recall": 0.8, "f1": 0.847})
    row = {"sequence": "overall", "n_frames": 2, "n_gt": 7, "n_uncertain": 0, "n_detections": 6,
           "table": table, "curves": [], "merged_count": 0}
    report = {"table_threshold": {"distance": "12mm", "px": 40.0, "mm": 12.0},
              "sequences": [dict(row, sequence="A-W4")], "overall": row}
    (tmp_path / "report.json").write_text(json.dumps(report))
    r = read_report(tmp_path)
    assert r.score_cut_off == 0.42 and r.as_dict()["score_cut_off"] == 0.42


def test_find_stemmark_honours_an_explicit_path(tmp_path, monkeypatch):
    assert find_stemmark(tmp_path / "missing") is None
    monkeypatch.setenv("STEMMARK_BIN", str(tmp_path / "missing"))
    assert find_stemmark() is None


def test_training_validates_with_stemmark(stemmark_bin, fake_export, synth_dataset, tmp_path):
    if not has_subcommand(stemmark_bin, "predict"):
        pytest.skip("this stemmark has no `predict` subcommand yet")
    out = tmp_path / "v.onnx"
    log = tmp_path / "log.jsonl"
    args = ["--data", str(fake_export), "--out", str(out), "--preset", "small", "--workers", "0", "--device", "cpu",
            "--no-progress", "--steps", "2", "--batch", "2", "--crop", "32", "--val-dataset", str(synth_dataset),
            "--val-sequences", SEQUENCE, "--stemmark", str(stemmark_bin), "--log-json", str(log)]
    assert run(args) == 0
    vals = [json.loads(l) for l in log.read_text().splitlines()]
    vals = [v for v in vals if v["kind"] == "val"]
    assert vals and vals[-1]["tag"] == "final"
    assert [s["sequence"] for s in vals[-1]["sequences"]] == [SEQUENCE]
    assert 0.0 <= vals[-1]["mean_ap"] <= 1.0
    # The eval report's best F1 travels into the log line (none where nothing was found).
    assert "score_cut_off" in vals[-1]
    ckpt_dir = tmp_path / "v.onnx.ckpt"
    assert (ckpt_dir / "best.onnx").is_file() and (ckpt_dir / "val_report_best" / "report.json").is_file()
    assert out.read_bytes() == (ckpt_dir / "best.onnx").read_bytes()
    assert torch.load(ckpt_dir / "last.pt", weights_only=False)["best_ap"] == vals[-1]["mean_ap"]
