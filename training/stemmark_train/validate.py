"""Validation by the project's own metrics: `stemmark predict` + `stemmark eval` (Rust stays the
one source of truth for AP and MAD, DESIGN 4.4).

The model is exported to a temporary ONNX file, run over the validation sequences with
`STEMMARK predict DATASET --model TMP.onnx --sequence S1,S2 --out PRED`, scored with
`STEMMARK eval DATASET PRED --sequence S1,S2 --out REPORT`, and REPORT/report.json is read: per
sequence, `table.ap` and `table.mad_mm` / `table.mad_px` at the table threshold (12 mm, or 40 px
without a ground sampling distance).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from torch import nn

from .onnx_export import export_onnx

REPORT_JSON = "report.json"


@dataclass
class SequenceScore:
    sequence: str
    ap: float
    mad_mm: float | None
    mad_px: float | None
    tp: int
    fp: int
    fn: int
    n_gt: int


@dataclass
class ValidationResult:
    sequences: list[SequenceScore]
    overall: SequenceScore | None
    threshold: str
    report_dir: Path | None = None
    extra: dict = field(default_factory=dict)
    # The cut-off of highest F1 over all validation frames at the table threshold
    # (report.json's overall.table.best_f1.score): the model's operating point.
    score_cut_off: float | None = None

    @property
    def mean_ap(self) -> float:
        if not self.sequences:
            return float("nan")
        return sum(s.ap for s in self.sequences) / len(self.sequences)

    def summary(self) -> str:
        parts = []
        for s in self.sequences:
            mad = f"{s.mad_mm:.2f} mm" if s.mad_mm is not None else (f"{s.mad_px:.2f} px" if s.mad_px is not None else "-")
            parts.append(f"{s.sequence} AP {s.ap:.3f} MAD {mad}")
        return f"val @ {self.threshold}: mean AP {self.mean_ap:.3f} | " + " | ".join(parts)

    def as_dict(self) -> dict:
        return {
            "mean_ap": self.mean_ap,
            "threshold": self.threshold,
            "sequences": [s.__dict__ for s in self.sequences],
            "score_cut_off": self.score_cut_off,
        }


def find_stemmark(explicit: str | os.PathLike | None = None) -> Path | None:
    """The stemmark binary: `explicit` when given (and only it), else $STEMMARK_BIN when set (and
    only it), else `stemmark` on PATH, else target/release or target/debug of the repository this
    package sits in. None if not found or not executable."""
    if explicit:
        candidates = [Path(explicit)]
    elif os.environ.get("STEMMARK_BIN"):
        candidates = [Path(os.environ["STEMMARK_BIN"])]
    else:
        candidates = []
        on_path = shutil.which("stemmark")
        if on_path:
            candidates.append(Path(on_path))
        repo = Path(__file__).resolve().parents[2]
        candidates += [repo / "target" / "release" / "stemmark", repo / "target" / "debug" / "stemmark"]
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    return None


def parse_score(row: dict) -> SequenceScore:
    t = row["table"]
    return SequenceScore(
        sequence=row["sequence"],
        ap=float(t["ap"]),
        mad_mm=t.get("mad_mm"),
        mad_px=t.get("mad_px"),
        tp=int(t.get("tp", 0)),
        fp=int(t.get("fp", 0)),
        fn=int(t.get("fn", 0)),
        n_gt=int(t.get("n_gt", row.get("n_gt", 0))),
    )


def read_report(report_dir: str | os.PathLike) -> ValidationResult:
    report = json.loads((Path(report_dir) / REPORT_JSON).read_text())
    thr = report.get("table_threshold", {})
    if thr.get("mm") is not None:
        threshold = f"{thr['mm']:g} mm"
    else:
        threshold = f"{thr.get('px', float('nan')):g} px"
    overall = report.get("overall")
    best = ((overall or {}).get("table") or {}).get("best_f1") or {}
    cut_off = best.get("score")
    return ValidationResult(
        sequences=[parse_score(r) for r in report.get("sequences", [])],
        overall=parse_score(overall) if overall else None,
        threshold=threshold,
        report_dir=Path(report_dir),
        score_cut_off=float(cut_off) if cut_off is not None else None,
    )


class StemmarkError(RuntimeError):
    pass


def _run(cmd: list[str], what: str, timeout: float | None) -> None:
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if p.returncode != 0:
        tail = (p.stderr or p.stdout).strip().splitlines()[-5:]
        raise StemmarkError(f"`stemmark {what}` failed (exit {p.returncode}): " + " / ".join(tail))


def predict_and_eval(
    binary: Path,
    model_path: Path,
    dataset: str | os.PathLike,
    sequences: list[str],
    work: Path,
    *,
    threads: int | None = None,
    timeout: float | None = 3600,
) -> ValidationResult:
    pred = work / "pred"
    report = work / "report"
    seq = ["--sequence", ",".join(sequences)] if sequences else []
    cmd = [str(binary), "--quiet", "predict", str(dataset), "--model", str(model_path), *seq, "--out", str(pred)]
    if threads:
        cmd += ["--threads", str(threads)]
    _run(cmd, "predict", timeout)
    _run([str(binary), "--quiet", "eval", str(dataset), str(pred), *seq, "--out", str(report)], "eval", timeout)
    return read_report(report)


def validate_model(
    model: nn.Module,
    *,
    binary: Path,
    dataset: str | os.PathLike,
    sequences: list[str],
    preset: str,
    sigma_px: float,
    description: str,
    downsample: int = 2,
    keep_report: Path | None = None,
    threads: int | None = None,
) -> ValidationResult:
    """Exports `model` to a temporary ONNX file and scores it with `stemmark predict` and `stemmark
    eval` on `sequences` of `dataset`. `keep_report` copies REPORT there."""
    with tempfile.TemporaryDirectory(prefix="stemmark-val-") as tmp:
        work = Path(tmp)
        onnx_path = export_onnx(
            model, work / "model.onnx", preset=preset, sigma_px=sigma_px, description=description, downsample=downsample
        )
        result = predict_and_eval(binary, onnx_path, dataset, sequences, work, threads=threads)
        if keep_report is not None:
            if keep_report.exists():
                shutil.rmtree(keep_report)
            shutil.copytree(work / "report", keep_report)
            result.report_dir = keep_report
        else:
            result.report_dir = None
        return result
