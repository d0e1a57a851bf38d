#!/usr/bin/env bash
# Chooses the ground truth's sigma on validation, as the paper did (15-19 px): trains the built-in
# model's recipe (scripts/builtin_model.sh) once per sigma on the same generated fields and
# export, then prints each run's validation mean AP at 12 mm (by stemmark predict + eval, the
# training package's own validation) and its held-out test table, best sigma first.
#
#   scripts/sigma_search.sh WORK_DIR [SIGMAS, default "15 17 19"] [extra training arguments]
#
# Each sigma takes as long as one run of scripts/builtin_model.sh (README, model card). The runs
# share WORK_DIR/s<first>/{train,val,test,export}; each writes WORK_DIR/s<sigma>/model.onnx and
# WORK_DIR/s<sigma>.jsonl (the training log). Needs what builtin_model.sh needs.
set -euo pipefail
WORK=${1:?usage: scripts/sigma_search.sh WORK_DIR [SIGMAS] [training arguments]}
SIGMAS=${2:-15 17 19}
shift $(($# >= 2 ? 2 : 1))
PYTHON=${PYTHON:-python3}
HERE=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$WORK"

first=""
for s in $SIGMAS; do
    run="$WORK/s$s"
    mkdir -p "$run"
    if [ -z "$first" ]; then
        first=$run
    else
        for d in train val test export export.done; do
            [ -e "$run/$d" ] || ln -s "$(realpath "$first/$d")" "$run/$d"
        done
    fi
    [ -f "$run/test-report/report.json" ] && continue
    "$HERE/builtin_model.sh" "$run" --sigma "$s" --log-json "$WORK/s$s.jsonl" "$@"
done

"$PYTHON" - "$WORK" $SIGMAS <<'PY'
import json, sys
from pathlib import Path

work, sigmas = Path(sys.argv[1]), sys.argv[2:]
rows = []
for s in sigmas:
    vals = [json.loads(l) for l in (work / f"s{s}.jsonl").read_text().splitlines() if '"val"' in l]
    best = max(vals, key=lambda r: r["mean_ap"])
    report = json.loads((work / f"s{s}" / "test-report" / "report.json").read_text())
    test = {r["sequence"]: r["table"] for r in report["sequences"]}
    rows.append((best["mean_ap"], s, best, test))
rows.sort(key=lambda r: -r[0])
print("sigma  val mean AP  (per sequence)              test AP / MAD mm per sequence")
for mean_ap, s, best, test in rows:
    per_val = " ".join(f"{q['sequence']} {q['ap']:.3f}" for q in best["sequences"])
    per_test = " ".join(f"{k} {t['ap']:.3f}/{t['mad_mm']:.2f}" for k, t in test.items())
    print(f"{s:>5}  {mean_ap:.3f} at {best['tag']:<9} ({per_val})  {per_test}")
print(f"chosen on validation: sigma {rows[0][1]} px")
PY
