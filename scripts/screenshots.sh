#!/usr/bin/env bash
# The README's viewer pictures, regenerated: `demo --fast` on the bundled recording, then each
# run file opened in Rerun's own web viewer (served on loopback) and shot by headless Chromium.
# Needs chromium (scripts/setup.sh installs it as root). Usage: scripts/screenshots.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-docs}"
runs="$(mktemp -d)"
trap 'rm -rf "$runs"' EXIT
.venv/bin/lfd-daemon demo --fast --out "$runs" >/dev/null
shot() { .venv/bin/python -m lfd_daemon.logging_rerun.screenshot "$1" "$2" --width 1200 --wait "$3"; }
# into each playback (software rendering plays slowly): the process run past its grasp, the
# arm reaching for the box
shot "$runs/process/run.rrd" "$out/viewer-process.png" 40
shot "$runs/execute/run.rrd" "$out/viewer-execute.png" 6
