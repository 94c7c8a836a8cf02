#!/usr/bin/env bash
# The 4-D solve in windows against the whole sequence: peak memory and time as the recording
# grows. Synthesizes the small plume (32x48x32, three orthographic views) with the largest
# frame count once, then reconstructs its first N frames for each N with the balanced preset
# (velocity on), whole (one window) and in windows of W frames (the default halo,
# outer_iterations + 1), and prints one row per run: frames, window, peak resident MiB (VmHWM,
# GNU time), the estimate of report.yaml, wall and CPU seconds per frame, windows run.
#
# Usage: tools/bench/window_memory.sh [out=bench-out/window-memory] [window=8] [frames="10 40 160"]
#                                     [runs="0 8"]
# runs: the window_frames of the runs at each frame count (0: whole); default whole and the
# window. The flat-memory check of issue 15: `... 8 "100 500 1000 2000" 8`.
# EXTRA="--set KEY=VALUE ..." adds recon options to every run (e.g. fewer iterations: the arrays
# held, and so the memory, do not depend on them).
# SAMPLE_S=60 also samples each run every 60 s into DIR.samples: elapsed s, windows recorded,
# peak and current resident KiB (/proc VmHWM, VmRSS), so a long run shows its memory against
# the frames done before it ends.
# Needs a Release build in ./build (BUILD=... to override) and GNU time (/usr/bin/time).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${BUILD:-$root/build}"
out="${1:-bench-out/window-memory}"
window="${2:-8}"
counts="${3:-10 40 160}"
runs="${4:-0 $window}"
tf="$build/tools/tomofluid"
mkdir -p "$out"
largest=0
for n in $counts; do [ "$n" -gt "$largest" ] && largest=$n; done
synth="$out/synth-$largest"  # one simulation per longest recording
if [ ! -f "$synth/truth/volumes.yaml" ]; then
  "$tf" -q synth --small --frames "$largest" --skip 16 --out "$synth"
fi

echo "| frames | window | peak MiB | estimate MB | s/frame | CPU s/frame | windows |"
echo "|---:|---:|---:|---:|---:|---:|---:|"
for n in $counts; do
  for w in $runs; do
    dir="$out/n$n-w$w"
    /usr/bin/time -f "%M %e %U %S" -o "$dir.time" "$tf" -q recon --overwrite \
      --rig "$synth/rig.yaml" --recording "$synth/recording" --frames "$n" --out "$dir" \
      --set velocity.enabled=true --set output.png=false --set output.vdb=false \
      --set temporal.window_frames="$w" ${EXTRA:-} >"$dir.log" 2>&1 &
    timer=$!
    if [ -n "${SAMPLE_S:-}" ]; then
      : >"$dir.samples"
      start=$(date +%s)
      while kill -0 "$timer" 2>/dev/null; do
        sleep "$SAMPLE_S"
        pid=$(ps -o pid= --ppid "$timer" | head -n 1 | tr -d ' ' || true)  # none: it ended
        [ -n "$pid" ] && [ -r "/proc/$pid/status" ] || continue
        units=$(ls "$dir/progress" 2>/dev/null | grep -c '^unit_.*yaml$' || true)
        awk -v t=$(($(date +%s) - start)) -v u="$units" '/^VmHWM:/ {h = $2} /^VmRSS:/ {r = $2}
          END { if (h) print t, u, h, r }' "/proc/$pid/status" >>"$dir.samples" 2>/dev/null ||
          true  # it ended between the test and the read
      done
    fi
    wait "$timer"
    read -r kib wall user sys <"$dir.time"
    estimate=$(awk '/^memory_estimate_mb:/ {print $2}' "$dir/report.yaml")
    windows=$(grep -c '^    - frames:' "$dir/report.yaml" || true)
    [ "$windows" -eq 0 ] && windows=1
    awk -v n="$n" -v w="$w" -v k="$kib" -v e="$estimate" -v t="$wall" -v u="$user" -v s="$sys" \
      -v c="$windows" 'BEGIN { printf "| %d | %s | %.0f | %.0f | %.2f | %.2f | %d |\n",
        n, (w == 0 ? "whole" : w), k / 1024, e, t / n, (u + s) / n, c }'
  done
done
