#!/usr/bin/env bash
# End-to-end test of the workbench in a real window under Xvfb.
#
# Usage: tests/e2e/xvfb.sh BINARY [ARGS...]
#   BINARY is the stemmark binary (built beforehand; this script builds nothing). It is run as
#   `BINARY [ARGS...]` with no dataset, so it opens the built-in demo dataset, generated into a
#   fresh user data folder ($XDG_DATA_HOME under a temporary HOME).
# Needs: Xvfb, xdotool, xwininfo (x11-utils), import (imagemagick), python3, Mesa (libgl1-mesa-dri).
#
# 1. starts Xvfb :99 and the binary, waits for its window (title "stemmark");
# 2. waits until the first frame that is not done is shown, clicks a SEP with xdotool;
# 3. waits for autosave, SIGKILLs the process and checks the annotation file holds the click;
# 4. restarts, fires a burst of clicks and SIGKILLs it in the middle: every annotation file must
#    still be complete, valid JSON;
# 5. restarts, clicks once and sends SIGTERM 0.1 s later: the app exits by itself and the click is
#    on disk;
# 6. saves screenshots into target/ci-artifacts/.
set -euo pipefail

BIN=${1:?usage: xvfb.sh BINARY [ARGS...]}
shift
BIN=$(realpath "$BIN")
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
ART="$ROOT/target/ci-artifacts"
mkdir -p "$ART"
WORK=$(mktemp -d)
export HOME="$WORK/home"
export XDG_DATA_HOME="$HOME/.local/share"
mkdir -p "$XDG_DATA_HOME"
DEMO="$XDG_DATA_HOME/stemmark/demo"
export DISPLAY=:99
export LIBGL_ALWAYS_SOFTWARE=1
export RUST_LOG=${RUST_LOG:-info}
LOG="$ART/e2e-app.log"
: >"$LOG"

NAME=e2e
# shellcheck source=tests/e2e/window.sh
. "$ROOT/tests/e2e/window.sh"
start_xvfb "$ART/xvfb.log"

start_app() {
    "$BIN" "$@" >>"$LOG" 2>&1 &
    APP_PID=$!
    WIN=$(timeout 120 xdotool search --sync --name stemmark | head -n 1) || fail "no window"
    echo "e2e: window $WIN"
}

# Waits until the log says a frame is on screen (after a restart: a new line).
wait_frame() {
    local before=$1
    for _ in $(seq 3000); do
        local now
        now=$(grep -c "frame on screen" "$LOG" || true)
        [ "$now" -gt "$before" ] && return 0
        kill -0 "$APP_PID" 2>/dev/null || fail "the app exited"
        sleep 0.1
    done
    fail "no frame on screen after 300 s (demo generation included)"
}

# Window geometry; the canvas is the area between the side panels.
geometry() {
    eval "$(xdotool getwindowgeometry --shell "$WIN")"
    CX=$((X + WIDTH / 2))
    CY=$((Y + HEIGHT / 2))
}

json_plants() {
    python3 - "$1" <<'PY'
import json, sys
with open(sys.argv[1]) as f:
    ann = json.load(f)
print(len(ann.get("plants", [])))
PY
}

echo "e2e: first run (generates the demo dataset's first frames, the rest in the background)"
T0=$(date +%s.%N)
start_app "$@"
wait_frame 0
echo "e2e: first frame on screen $(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$T0" "$(date +%s.%N)") s after the start (polled every 0.1 s)"
sleep 1
geometry
xdotool mousemove --window "$WIN" $((WIDTH / 2)) $((HEIGHT / 2))
sleep 0.3
xdotool click 1
sleep 2   # autosave writes within a second
import -window "$WIN" "$ART/e2e-after-click.png" || xwd -id "$WIN" -silent | convert xwd:- "$ART/e2e-after-click.png"
kill -9 "$APP_PID"
wait "$APP_PID" 2>/dev/null || true
APP_PID=""

# The first frame not done is the third frame of the first sequence (the demo keeps the
# generator's annotations in the first two frames only).
SEQ1=$(ls "$DEMO/sequences" | sort | head -n 1)
FILE="$DEMO/sequences/$SEQ1/annotations/000002.json"
[ -f "$FILE" ] || fail "no annotation file after the click: $FILE"
N=$(json_plants "$FILE")
[ "$N" -ge 1 ] || fail "the annotation file holds no plant: $FILE"
echo "e2e: the click is on disk ($N plant(s) in $FILE)"

# Starts the app again and waits for its frame and window geometry.
restart_app() {
    local before
    before=$(grep -c "frame on screen" "$LOG" || true)
    start_app "$@"
    wait_frame "$before"
    sleep 1
    geometry
}

echo "e2e: restart finds the work, then a burst of clicks killed midway"
restart_app "$@"
N2=$(json_plants "$FILE")
[ "$N2" -eq "$N" ] || fail "the restart changed the file ($N2 plants, expected $N)"
for i in $(seq 0 40); do
    xdotool mousemove --window "$WIN" $((WIDTH / 2 - 200 + i * 9)) $((HEIGHT / 2 + 120 - (i % 7) * 30)) click 1
    sleep 0.05
done
kill -9 "$APP_PID"
wait "$APP_PID" 2>/dev/null || true
APP_PID=""
python3 - "$DEMO" <<'PY' || fail "an annotation file is truncated or invalid after SIGKILL"
import json, pathlib, sys
root = pathlib.Path(sys.argv[1])
n = 0
for path in root.glob("sequences/*/annotations/*.json"):
    with open(path) as f:
        ann = json.load(f)
    assert ann["schema_version"] == 1 and "image" in ann, path
    for plant in ann.get("plants", []):
        assert len(plant["sep"]) == 2, path
    n += 1
print(f"e2e: {n} annotation files are complete JSON after SIGKILL")
PY
N3=$(json_plants "$FILE")
[ "$N3" -gt "$N" ] || fail "the burst of clicks reached the disk before the kill ($N3 plants)"
echo "e2e: $N3 plants after the burst (at most the last second lost)"
grep "frame on screen" "$LOG" | tail -n 3 || true

echo "e2e: a click, SIGTERM 0.1 s later: the SEP is on disk and the app exits by itself"
restart_app "$@"
N4=$(json_plants "$FILE")
xdotool mousemove --window "$WIN" $((WIDTH / 2 + 150)) $((HEIGHT / 2 - 150)) click 1
sleep 0.1
kill -TERM "$APP_PID"
for _ in $(seq 200); do kill -0 "$APP_PID" 2>/dev/null || break; sleep 0.1; done
kill -0 "$APP_PID" 2>/dev/null && fail "the app did not exit within 20 s of SIGTERM"
wait "$APP_PID" 2>/dev/null || true
APP_PID=""
N5=$(json_plants "$FILE")
[ "$N5" -eq $((N4 + 1)) ] || fail "the click before SIGTERM is not on disk ($N5 plants, expected $((N4 + 1)))"
echo "e2e: the click before SIGTERM is on disk ($N5 plants)"

echo "e2e: screenshots"
BEFORE=$(grep -c "frame on screen" "$LOG" || true)
start_app "$@"
wait_frame "$BEFORE"
sleep 1
import -window "$WIN" "$ART/e2e-window.png" || xwd -id "$WIN" -silent | convert xwd:- "$ART/e2e-window.png"
kill -9 "$APP_PID"
wait "$APP_PID" 2>/dev/null || true
APP_PID=""
echo "e2e: 1 passed, 0 failed"
