#!/usr/bin/env bash
# Smoke test of a built bundle: runs only the bundle's own executables (no Python, no venv).
# Usage: installers/smoke_test.sh [BUNDLE_DIR]   (default: dist/bctscan)
# Each check prints PASS or FAIL; the exit status is the number of failed checks (0: all passed).
set -uo pipefail
bundle=$(cd "${1:-dist/bctscan}" && pwd) || { echo "FAIL: no bundle folder ${1:-dist/bctscan}"; exit 1; }
cli="$bundle/bctscan"
gui="$bundle/bctscan-gui"
work=$(mktemp -d "${TMPDIR:-/tmp}/bctscan-smoke.XXXXXX")
trap 'rm -rf "$work"' EXIT
# a private home: the identity key, settings and logs go there, not into the user's
export HOME="$work/home" XDG_CONFIG_HOME="$work/home/.config" XDG_DATA_HOME="$work/home/.local/share"
mkdir -p "$HOME"
unset BCTSCAN_STORE VCAMERADIR PYTHONPATH PYTHONHOME
failed=0

pass() { echo "PASS: $1"; }
fail() { echo "FAIL: $1"; shift; [ $# -gt 0 ] && printf '      %s\n' "$@"; failed=$((failed + 1)); }
# run NAME SECONDS CMD...: output in $work/NAME.out, status in $rc
run() {
    local name=$1 secs=$2; shift 2
    timeout "$secs" "$@" > "$work/$name.out" 2>&1; rc=$?
}
tail_of() { tail -n 15 "$work/$1.out"; }
# json_num FILE KEY: the first number after "KEY": in FILE
json_num() { grep -o "\"$2\": *[0-9.]*" "$1" | head -n 1 | sed 's/.*: *//'; }

echo "bundle: $bundle ($(du -sh "$bundle" | cut -f1))"

# 1. the CLI starts and knows its version
run version 60 "$cli" --version
if [ $rc -eq 0 ] && grep -Eq '^bctscan [0-9]+\.[0-9]+\.[0-9]+' "$work/version.out"; then
    pass "bctscan --version: $(cat "$work/version.out")"
else
    fail "bctscan --version (exit $rc)" "$(tail_of version)"
fi

# 2. a new study: Alembic runs the migrations shipped in the bundle; then a capture goes
#    into the archive and verify checks every file against its checksum
export BCTSCAN_PASSWORD="smoke-Test-pass-42" BCTSCAN_USER=admin
study="$work/study"
run init 120 "$cli" store init --store "$study"
if [ $rc -eq 0 ] && [ -s "$study/study.sqlite" ]; then
    pass "store init: study created (migrations applied)"
else
    fail "store init (exit $rc)" "$(tail_of init)"
fi
run verify0 120 "$cli" store verify --store "$study" --json
if [ $rc -eq 0 ] && grep -q '"ok": true' "$work/verify0.out"; then
    pass "store verify: new study is consistent"
else
    fail "store verify of the new study (exit $rc)" "$(tail_of verify0)"
fi

# 3. a virtual capture (the ray-traced virtual rig: trimesh + embreex)
cap="$work/capture"
run sim 600 "$cli" sim -o "$cap" --scale 0.25
n_calib=$(ls "$cap"/calib/left_*.jpg 2>/dev/null | wc -l)
if [ $rc -eq 0 ] && [ -s "$cap/left.jpg" ] && [ -s "$cap/right.jpg" ] && [ "$n_calib" -ge 6 ]; then
    pass "sim --scale 0.25: stereo pair and $n_calib chessboard pairs rendered"
else
    fail "sim (exit $rc)" "$(tail_of sim)"
fi

# 4. calibration from the rendered chessboards, with the board the capture describes
cols=$(json_num "$cap/calib/board.json" cols); rows=$(json_num "$cap/calib/board.json" rows)
square=$(json_num "$cap/calib/board.json" square_mm)
run calib 300 "$cli" calibrate --left "$cap/calib/left_*.jpg" --right "$cap/calib/right_*.jpg" \
    --board "${cols:-0}x${rows:-0}" --square "${square:-0}" -o "$work/calibration.json"
rms=$( [ -s "$work/calibration.json" ] && json_num "$work/calibration.json" rms_px )
if [ $rc -eq 0 ] && [ -n "$rms" ] && awk -v r="$rms" 'BEGIN { exit !(r > 0 && r < 1.0) }'; then
    pass "calibrate: ${cols}x${rows} board, stereo RMS $rms px"
else
    fail "calibrate (exit $rc, RMS '${rms:-none}')" "$(tail_of calib)"
fi

# 5. reconstruction of the capture: a surface with many points, written as PLY
run recon 600 "$cli" reconstruct -c "$work/calibration.json" -o "$work/surface.ply" --json \
    "$cap/left.jpg" "$cap/right.jpg"
points=$(json_num "$work/recon.out" points)
ply_vertices=$(head -c 600 "$work/surface.ply" 2>/dev/null | grep -a -o 'element vertex [0-9]*' | cut -d' ' -f3)
if [ $rc -eq 0 ] && [ "${points:-0}" -ge 5000 ] && [ "${ply_vertices:-x}" = "$points" ]; then
    pass "reconstruct: $points points in surface.ply"
else
    fail "reconstruct (exit $rc, points '${points:-none}', PLY vertices '${ply_vertices:-none}')" "$(tail_of recon)"
fi

# 6. the capture into the study's archive, and every archived file checked
pid=$(timeout 120 "$cli" store add-patient --store "$study" SMOKE-001 2>"$work/ingest.err")
vid=$(timeout 120 "$cli" store add-visit --store "$study" --kind pre-op SMOKE-001 2>>"$work/ingest.err")
cid=$(timeout 300 "$cli" store ingest --store "$study" --visit "$vid" "$cap" 2>>"$work/ingest.err")
run verify1 300 "$cli" store verify --store "$study" --json
checked=$(json_num "$work/verify1.out" files_checked)
if [ -n "$pid" ] && [ -n "$cid" ] && [ $rc -eq 0 ] && grep -q '"ok": true' "$work/verify1.out" \
        && grep -q '"captures": 1' "$work/verify1.out" && [ "${checked:-0}" -gt 10 ]; then
    pass "store ingest + verify: 1 capture, $checked files checked"
else
    fail "store ingest + verify (exit $rc)" "$(cat "$work/ingest.err")" "$(tail_of verify1)"
fi

# 7-10. the app under Xvfb: window up, then (--self-check) one call in the processing helper
#       process (spawned: it starts bctscan-gui again, which must serve instead of opening a
#       window), the 3D view's libraries, and libgphoto2's virtual USB camera (VCAMERADIR)
#       found through the bundled camera and port drivers
vcam="$work/vcam"
mkdir -p "$vcam" && cp "$cap/left.jpg" "$vcam/shot.jpg" 2>/dev/null
if command -v xvfb-run > /dev/null; then
    VCAMERADIR="$vcam" run gui 240 xvfb-run -a -s "-screen 0 1600x1000x24" "$gui" --self-check
    out="$work/gui.out"
    gui_rc=$rc before=$failed
    if grep -q 'window shown and event loop running' "$out"; then
        pass "bctscan-gui --startup-check: $(grep -o 'running .*' "$out" | head -n 1)"
    else
        fail "bctscan-gui window (exit $rc)" "$(tail_of gui)"
    fi
    if grep -q 'processing helper process answered' "$out"; then
        pass "pipeline worker process: $(grep -o 'answered in .*' "$out")"
    else
        fail "pipeline worker process" "$(grep 'helper' "$out" || tail_of gui)"
    fi
    if grep -q '3D view: pyvista' "$out"; then
        pass "$(grep -o '3D view: .*' "$out")"
    else
        fail "3D view libraries" "$(grep '3D view' "$out" || tail_of gui)"
    fi
    if grep -Eq 'cameras on USB: [1-9].* at usb:' "$out"; then
        pass "gphoto2 virtual camera: $(grep -o 'cameras on USB: .*' "$out")"
    else
        fail "gphoto2 virtual camera not found" "$(grep 'camera' "$out" || tail_of gui)"
    fi
    # a failed line above makes the app exit 1; any other non-zero exit is a failure of its own
    if [ $gui_rc -ne 0 ] && [ $failed -eq $before ]; then
        fail "bctscan-gui --self-check exited with status $gui_rc" "$(tail_of gui)"
    fi
else
    fail "xvfb-run not installed: the app checks were not run"
fi

echo "----"
if [ $failed -eq 0 ]; then echo "all checks passed"; else echo "$failed check(s) failed"; fi
exit $failed
