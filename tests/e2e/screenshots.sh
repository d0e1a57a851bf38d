#!/usr/bin/env bash
# Takes the README screenshots of the workbench under Xvfb: the annotation view, the NDVI view,
# the ground-truth overlay, the split dialog, review mode, its difference map and its error
# gallery, on the demo dataset, into OUT (default assets/screenshots/).
#
# Usage: tests/e2e/screenshots.sh BINARY [OUT]   (BINARY opens the demo with no arguments)
set -euo pipefail

BIN=$(realpath "${1:?usage: screenshots.sh BINARY [OUT]}")
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
OUT=$(realpath -m "${2:-$ROOT/assets/screenshots}")
mkdir -p "$OUT"
WORK=$(mktemp -d)
export HOME="$WORK/home" XDG_DATA_HOME="$WORK/home/.local/share" DISPLAY=:98 LIBGL_ALWAYS_SOFTWARE=1
export RUST_LOG=info
LOG="$WORK/app.log"
XVFB_PID="" APP_PID=""
cleanup() {
    [ -n "$APP_PID" ] && kill -9 "$APP_PID" 2>/dev/null || true
    [ -n "$XVFB_PID" ] && kill "$XVFB_PID" 2>/dev/null || true
    rm -rf "$WORK"
}
trap cleanup EXIT

Xvfb :98 -screen 0 1600x1000x24 -nolisten tcp >/dev/null 2>&1 &
XVFB_PID=$!
for _ in $(seq 50); do xdpyinfo >/dev/null 2>&1 && break; sleep 0.1; done
"$BIN" >"$LOG" 2>&1 &
APP_PID=$!
WIN=$(timeout 120 xdotool search --sync --name stemmark | head -n 1)
for _ in $(seq 3000); do grep -q "frame on screen" "$LOG" && break; sleep 0.1; done
sleep 1
xdotool windowfocus --sync "$WIN" 2>/dev/null || true
eval "$(xdotool getwindowgeometry --shell "$WIN")"

shot() {
    sleep 1.5
    import -window "$WIN" "$OUT/$1.png"
    echo "wrote $OUT/$1.png"
}
key() {
    xdotool key --window "$WIN" "$@"
    sleep 0.4
}

# The first frame of the first sequence has the generator's annotations.
key Home
key 3                     # grass weed class: the polygon tool
for xy in "-60 -20" "0 -45" "55 -10" "30 40" "-40 35"; do
    set -- $xy
    xdotool mousemove --window "$WIN" $((WIDTH / 2 + $1)) $((HEIGHT / 2 + $2)) click 1
    sleep 0.2
done
xdotool mousemove --window "$WIN" $((WIDTH / 2 + 10)) $((HEIGHT / 2 + 60))
shot annotation-view
key Escape
key F7
shot ndvi-view
key F5
key o
shot ground-truth-overlay
key o

# Review mode: the built-in model over the first sequence, then its errors and the gallery.
key Home
key shift+r
for _ in $(seq 900); do grep -q "Ran the model on" "$LOG" && break; sleep 0.2; done
sleep 2
key e
key shift+b
shot review-view
key v                     # the ground truth under the outcomes
key v                     # the difference, prediction − ground truth
shot review-difference
key v
key v                     # back to the prediction
key shift+e
sleep 8
shot review-gallery
key shift+e
key e

# The Export split… dialog, with splits kept in the demo's splits.json.
printf '{"train": ["A-W4", "C-W6", "D-W8"], "test": ["B-W5"]}\n' \
    >"$XDG_DATA_HOME/stemmark/demo/splits.json"
key ctrl+e
shot export-split
