#!/usr/bin/env bash
# Kill trials of the workbench in a real window under Xvfb: how many clicked SEPs reach the disk
# when the process is killed right after a burst of clicks.
#
# Usage: tests/e2e/kill_trials.sh BINARY [TRIALS] [CLICKS]
#   BINARY is the stemmark binary (built beforehand). For each of SIGKILL and SIGTERM it runs
#   TRIALS trials (default 30): start the workbench on a small generated dataset, wait for the
#   frame, click CLICKS (default 10) SEPs 0.05 s apart with xdotool, send the signal 0.1 s after
#   the last click, and count the SEPs in the frame's annotation file afterwards (the file is
#   emptied before each trial). Every annotation file must stay valid JSON, and a SIGTERM must
#   lose nothing: it fails on any SEP missing after one, or on a process that does not exit
#   within 10 s (a SIGKILL may lose the last click of a burst: counted, not failed). Prints one
#   line per trial and a summary per signal. Needs Xvfb, xdotool, python3 and Mesa, as
#   tests/e2e/xvfb.sh. CI runs 3 trials of each.
set -euo pipefail

BIN=$(realpath "${1:?usage: kill_trials.sh BINARY [TRIALS] [CLICKS]}")

TRIALS=${2:-30}
CLICKS=${3:-10}
WORK=$(mktemp -d)
export HOME="$WORK/home" XDG_DATA_HOME="$WORK/home/.local/share" XDG_CONFIG_HOME="$WORK/home/.config"
mkdir -p "$XDG_DATA_HOME"
export DISPLAY=${KILL_TRIALS_DISPLAY:-:98}
export LIBGL_ALWAYS_SOFTWARE=1 RUST_LOG=info
LOG="$WORK/app.log"
: >"$LOG"
NAME="kill trials"
# shellcheck source=tests/e2e/window.sh
. "$(dirname "$0")/window.sh"
start_xvfb "$WORK/xvfb.log"

DATA="$WORK/data"
"$BIN" synth --out "$DATA" --sequences A-W4 --frames 2 >/dev/null
# The second frame has no annotation file: it is the first frame not done, where the app lands.
FILE="$DATA/sequences/A-W4/annotations/000001.json"
rm -f "$FILE"

plants() {
    python3 - "$1" <<'PY'
import json, pathlib, sys
path = pathlib.Path(sys.argv[1])
print(len(json.loads(path.read_text())["plants"]) if path.exists() else 0)
PY
}

valid() {
    python3 - "$DATA" <<'PY'
import json, pathlib, sys
for path in pathlib.Path(sys.argv[1]).glob("sequences/*/annotations/*.json"):
    ann = json.loads(path.read_text())
    assert ann["schema_version"] == 1 and "image" in ann, path
PY
}

trial() {
    local signal=$1 before
    rm -f "$FILE"
    before=$(grep -c "frame on screen" "$LOG" || true)
    "$BIN" gui "$DATA" >>"$LOG" 2>&1 &
    APP_PID=$!
    local win
    win=$(timeout 60 xdotool search --sync --name stemmark | head -n 1) || fail "no window"
    for _ in $(seq 600); do
        [ "$(grep -c "frame on screen" "$LOG" || true)" -gt "$before" ] && break
        sleep 0.1
    done
    sleep 0.5
    eval "$(xdotool getwindowgeometry --shell "$win")"
    for i in $(seq 0 $((CLICKS - 1))); do
        xdotool mousemove --window "$win" $((WIDTH / 2 - 200 + (i % 5) * 80)) $((HEIGHT / 2 - 80 + (i / 5) * 80)) click 1
        sleep 0.05
    done
    sleep 0.1
    kill -"$signal" "$APP_PID"
    local exited=yes
    for _ in $(seq 100); do kill -0 "$APP_PID" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$APP_PID" 2>/dev/null; then
        exited=no
        kill -9 "$APP_PID"
    fi
    wait "$APP_PID" 2>/dev/null || true
    APP_PID=""
    valid || fail "an annotation file is not valid JSON after $signal"
    TRIAL_SEPS=$(plants "$FILE")
    TRIAL_EXITED=$exited
}

for signal in KILL TERM; do
    total=0
    complete=0
    stuck=0
    for t in $(seq "$TRIALS"); do
        trial "$signal"
        n=$TRIAL_SEPS
        total=$((total + n))
        [ "$n" -eq "$CLICKS" ] && complete=$((complete + 1))
        [ "$TRIAL_EXITED" = no ] && stuck=$((stuck + 1))
        echo "SIG$signal trial $t: $n of $CLICKS SEPs on disk"
        if [ "$signal" = TERM ]; then
            [ "$n" -eq "$CLICKS" ] || fail "SIGTERM trial $t lost $((CLICKS - n)) of $CLICKS SEPs"
            [ "$TRIAL_EXITED" = yes ] || fail "SIGTERM trial $t: the workbench did not exit within 10 s"
        fi
    done
    echo "SIG$signal: $TRIALS trials, $total of $((TRIALS * CLICKS)) SEPs on disk, $complete trials with every SEP; $stuck did not exit within 10 s; every file valid JSON"
done
