"""Loads a stemmark export with numpy only and checks shapes, dtypes and SEPs.

Skipped without numpy. Uses the `stemmark` binary from $STEMMARK_BIN (default:
target/debug/stemmark, built by `cargo build`) to generate a small synthetic dataset and export it.
Run: python3 -m pytest tests/python/test_export.py   (or python3 tests/python/test_export.py)
"""
import json
import os
import subprocess
import tempfile
import unittest
from pathlib import Path

try:
    import numpy as np
except ImportError:  # pragma: no cover
    np = None

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("STEMMARK_BIN", ROOT / "target" / "debug" / "stemmark"))


@unittest.skipIf(np is None, "numpy is not installed")
@unittest.skipUnless(BIN.is_file(), f"no stemmark binary at {BIN}")
class ExportLoadsWithNumpy(unittest.TestCase):
    def test_shapes_and_seps(self):
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            run = lambda *a: subprocess.run([str(BIN), "-q", *a], check=True)
            run("synth", "--out", str(tmp / "ds"), "--sequences", "A-W4,B-W5", "--frames", "1")
            run("export", str(tmp / "ds"), "--train", "A-W4", "--test", "B-W5", "--out", str(tmp / "out"),
                "--rotations", "4", "--crops", "1", "--crop-size", "128", "--include-unfinished")
            out = tmp / "out"
            meta = json.loads((out / "export.json").read_text())
            lines = [json.loads(l) for l in (out / "manifest.jsonl").read_text().splitlines()]
            self.assertEqual(len(lines), meta["samples"])
            self.assertEqual(len(lines), 2 * 4 * 2)
            sigma = meta["augment"]["sigma_px"]
            seen_plants = 0
            for m in lines:
                x = np.load(out / m["files"]["input"])
                gt = np.load(out / m["files"]["gt"])
                mask = np.load(out / m["files"]["mask"])
                self.assertEqual((x.shape, x.dtype), ((4, 128, 128), np.uint8))
                self.assertEqual((gt.shape, gt.dtype), ((128, 128), np.float32))
                self.assertEqual((mask.shape, mask.dtype), ((128, 128), np.uint8))
                self.assertTrue(np.all(x[:, mask == 0] == 0))
                seps = m["seps"] + m["context_seps"] + m["outer_context_seps"]
                yy, xx = np.mgrid[0:128, 0:128] + 0.5
                exact = np.zeros((128, 128))
                for s in seps:
                    exact = np.maximum(exact, np.exp(-((xx - s["x"]) ** 2 + (yy - s["y"]) ** 2) / (2 * sigma**2)))
                self.assertLess(np.abs(gt - exact).max(), 1e-6)
                T = np.array(m["transform"])
                # The linear part from the manifest's rotation and mirror alone: F R(theta) / k
                # (R turns the content counter-clockwise on screen, y down; F flips x).
                k = meta["augment"]["downsample"]
                t = np.deg2rad(m["rotation_deg"])
                f = -1.0 if m["mirrored"] else 1.0
                M = np.array([[f * np.cos(t), f * np.sin(t)], [-np.sin(t), np.cos(t)]]) / k
                np.testing.assert_allclose(T[:2, :2], M, atol=1e-12)
                np.testing.assert_array_equal(T[2], [0.0, 0.0, 1.0])
                # Every listed SEP maps back to its plant in the source annotation, and every
                # certain plant that lands inside the sample is listed.
                plants = source_plants(tmp / "ds", m["sequence"], m["frame"])
                listed = {s["plant_id"] for s in m["seps"]}
                for s in seps + m["uncertain_seps"]:
                    src = np.linalg.solve(T, [s["x"], s["y"], 1.0])
                    plant = plants[s["plant_id"]]
                    self.assertLess(np.hypot(*(src[:2] - plant["sep"])), 1e-6, (m["id"], s))
                    self.assertEqual(s["class"], plant["class"])
                for s in m["seps"]:
                    self.assertTrue(0 <= s["x"] <= 128 and 0 <= s["y"] <= 128)
                for s in m["uncertain_seps"]:
                    self.assertTrue(plants[s["plant_id"]].get("uncertain", False))
                for pid, plant in plants.items():
                    x, y, _ = T @ [*plant["sep"], 1.0]
                    inside = 0 <= x <= 128 and 0 <= y <= 128
                    if inside and not plant.get("uncertain", False):
                        self.assertIn(pid, listed, (m["id"], plant))
                seen_plants += len(m["seps"])
            self.assertEqual({m["split"] for m in lines if m["sequence"] == "A-W4"}, {"train"})
            self.assertGreater(seen_plants, 0, "no sample lists a plant: the checks above saw nothing")


def source_plants(dataset, sequence, frame):
    """The plants of a frame's annotation file, by id."""
    path = Path(dataset) / "sequences" / sequence / "annotations" / f"{frame}.json"
    return {p["id"]: p for p in json.loads(path.read_text())["plants"]}


if __name__ == "__main__":
    unittest.main()
