#!/usr/bin/env python3
"""The real-frames check of the network issue: CWFID as a user would bring it to stemmark.

    scripts/cwfid_frames.py CWFID_CHECKOUT OUT

CWFID (Haug & Ostermann, "A Crop/Weed Field Image Dataset for the Evaluation of Computer Vision
Based Precision Agriculture Tasks", CVPPP 2014; its licence allows non-commercial research use
only, so its files never enter this repository) holds 60 false-colour frames of 1296 x 966 px
(channels red, NIR, red) and one polygon per plant. This writes, under OUT, the frames of the
dataset's own split as camera folders (`images/TRAIN-W1`, `images/TEST-W1`; image 28, listed in
both halves, goes to training) and one LabelMe file per frame with each plant as a polygon of
class `plant` (`labelme/<sequence>`), so that stemmark takes each polygon's centroid as its SEP:

    stemmark new DS --classes plant:polygon
    stemmark add-sequence DS --id TRAIN-W1 --rgbn OUT/images/TRAIN-W1 --channels r,nir,_
    stemmark convert OUT/labelme/TRAIN-W1 --from labelme --into DS --sequence TRAIN-W1
    (the same for TEST-W1)
    stemmark train DS --train TRAIN-W1 --out MODEL          # a fifth held out for validation
    stemmark predict DS --sequence TEST-W1 --model MODEL/model.onnx --out PRED
    stemmark eval DS PRED --thresholds 40px --table-threshold 40px --out REPORT

Needs PyYAML.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import yaml


def main(src: Path, out: Path) -> None:
    split = yaml.safe_load((src / "train_test_split.yaml").read_text())
    halves = {
        "TRAIN-W1": split["train"],
        "TEST-W1": [i for i in split["test"] if i not in split["train"]],
    }
    for seq, ids in halves.items():
        images, labelme = out / "images" / seq, out / "labelme" / seq
        images.mkdir(parents=True, exist_ok=True)
        labelme.mkdir(parents=True, exist_ok=True)
        for i in ids:
            name = f"{i:03d}_image.png"
            shutil.copy(src / "images" / name, images / name)
            ann = yaml.safe_load((src / "annotations" / f"{i:03d}_annotation.yaml").read_text())
            shapes = []
            for plant in ann.get("annotation") or []:
                xs, ys = plant["points"]["x"], plant["points"]["y"]
                if not isinstance(xs, list) or len(xs) < 3:
                    continue  # a plant of fewer than 3 vertices has no outline
                shapes.append({
                    "label": "plant",
                    "points": [[float(x), float(y)] for x, y in zip(xs, ys)],
                    "group_id": None,
                    "shape_type": "polygon",
                    "flags": {},
                })
            doc = {
                "version": "5.4.1", "flags": {}, "shapes": shapes,
                "imagePath": f"../../images/{seq}/{name}", "imageData": None,
                "imageHeight": 966, "imageWidth": 1296,
            }
            (labelme / f"{i:03d}_image.json").write_text(json.dumps(doc, indent=2))
        print(f"{seq}: {len(ids)} frames")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(Path(sys.argv[1]), Path(sys.argv[2]))
