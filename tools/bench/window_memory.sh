#!/usr/bin/env bash
# The 4-D solve in windows against the whole sequence: peak memory and time as the recording
# grows. Synthesizes the small plume (32x48x32, three orthographic views) with the largest
# frame count once, then reconstructs its first N frames for each N with the balanced preset
# (velocity on), whole (one window) and in windows of W frames (the default halo,
# outer_iterations + 1), and prints one row per run: frames, window, peak resident MiB (VmHWM,
# GNU time), the estimate of report.yaml, wall and CPU seconds per frame, windows run.
#
# Usage: tools/bench/window_memory.sh [out=bench-out/window-memory] [window=8] [frames="10 40 160"]
# Needs a Release build in ./build (BUILD=... to override) and GNU time (/usr/bin/time).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${BUILD:-$root/build}"
out="${1:-bench-out/window-memory}"
window="${2:-8}"
counts="${3:-10 40 160}"
tf="$build/tools/tomofluid"
mkdir -p "$out"
largest=0
for n in $counts; do [ "$n" -gt "$largest" ] && largest=$n; done
if [ ! -f "$out/synth/truth/volumes.yaml" ]; then
  "$tf" -q synth --small --frames "$largest" --skip 16 --out "$out/synth"
fi

echo "| frames | window | peak MiB | estimate MB | s/frame | CPU s/frame | windows |"
echo "|---:|---:|---:|---:|---:|---:|---:|"
for n in $counts; do
  for w in 0 "$window"; do
    dir="$out/n$n-w$w"
    /usr/bin/time -f "%M %e %U %S" -o "$dir.time" "$tf" -q recon --overwrite \
      --rig "$out/synth/rig.yaml" --recording "$out/synth/recording" --frames "$n" --out "$dir" \
      --set velocity.enabled=true --set output.png=false --set output.vdb=false \
      --set temporal.window_frames="$w" >"$dir.log" 2>&1
    read -r kib wall user sys <"$dir.time"
    estimate=$(awk '/^memory_estimate_mb:/ {print $2}' "$dir/report.yaml")
    windows=$(grep -c '^    - frames:' "$dir/report.yaml" || true)
    [ "$windows" -eq 0 ] && windows=1
    awk -v n="$n" -v w="$w" -v k="$kib" -v e="$estimate" -v t="$wall" -v u="$user" -v s="$sys" \
      -v c="$windows" 'BEGIN { printf "| %d | %s | %.0f | %.0f | %.2f | %.2f | %d |\n",
        n, (w == 0 ? "whole" : w), k / 1024, e, t / n, (u + s) / n, c }'
  done
done
