# Shared by the scripts that drive the workbench in a window under Xvfb (sourced, not run).
# Before sourcing: WORK (a temporary folder, removed at exit), LOG (the app's log), DISPLAY and
# NAME (how failures begin). Gives: XVFB_PID, APP_PID, cleanup at exit, fail, start_xvfb.

XVFB_PID=""
APP_PID=""
cleanup() {
    [ -n "$APP_PID" ] && kill -9 "$APP_PID" 2>/dev/null || true
    [ -n "$XVFB_PID" ] && kill "$XVFB_PID" 2>/dev/null || true
    rm -rf "$WORK"
}
trap cleanup EXIT

fail() {
    echo "$NAME: FAIL: $*" >&2
    echo "--- app log (tail) ---" >&2
    tail -n 40 "$LOG" >&2 || true
    exit 1
}

# Starts Xvfb on $DISPLAY, its output into $1.
start_xvfb() {
    Xvfb "$DISPLAY" -screen 0 1600x1000x24 -nolisten tcp >"$1" 2>&1 &
    XVFB_PID=$!
    for _ in $(seq 50); do xdpyinfo >/dev/null 2>&1 && break; sleep 0.1; done
    xdpyinfo >/dev/null 2>&1 || fail "Xvfb did not start"
}
