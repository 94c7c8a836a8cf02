#!/usr/bin/env bash
# SART on the paper's protocol: the 100x150x100 plume, 3 orthographic views at 0/45/90 deg,
# N frames, evaluated at 180 angles; one Table-1 row, seconds per frame and peak memory per
# preset (fast, balanced, best), plus balanced without the visual hull and the SIRT baseline.
#
# Usage: tools/bench/sart_protocol.sh [frames=20] [out=bench-out/sart] [angles=0,45,90]
#   PRESETS="fast balanced"  runs only those presets (default: all five)
#   RECON_FRAMES=5           reconstructs and evaluates only the first 5 frames
# Needs a Release build in ./build (BUILD=... to override) and GNU time (/usr/bin/time).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${BUILD:-$root/build}"
frames="${1:-20}"
out="${2:-bench-out/sart}"
angles="${3:-0,45,90}"
tf="$build/tools/tomofluid"
mkdir -p "$out"

if [ ! -f "$out/synth/truth/volumes.yaml" ]; then
  "$tf" -q synth --frames "$frames" --skip 40 --angles "$angles" --out "$out/synth"
fi

# Variants of the presets written next to the results, so the table says exactly what ran.
sed 's/^  enabled: true/  enabled: false/' "$root/configs/recon/balanced.yaml" > "$out/balanced-nohull.yaml"
cat > "$out/sirt.yaml" <<'YAML'
preset: sirt-baseline
solver: {method: sirt, iterations: 40, relaxation: 1.5, min_relative_change: 0.0}
visual_hull: {enabled: false}
YAML

printf '%-13s %12s %12s %12s %12s %12s %12s %10s %12s %9s %9s\n' preset 05 15 25 35 avg_proj avg_vol vol_supp epe s/frame peak_MB
limit=()
[ -n "${RECON_FRAMES:-}" ] && limit=(--frames "$RECON_FRAMES")
for preset in ${PRESETS:-fast balanced best balanced-nohull sirt}; do
  case "$preset" in
    fast|balanced|best) cfg="$root/configs/recon/$preset.yaml" ;;
    *) cfg="$out/$preset.yaml" ;;
  esac
  dir="$out/recon-$preset"
  /usr/bin/time -v "$tf" -q recon --rig "$out/synth/rig.yaml" --recording "$out/synth/recording" \
    --config "$cfg" --out "$dir" "${limit[@]}" 2> "$dir.time" || { cat "$dir.time"; exit 1; }
  "$tf" -q eval --truth "$out/synth/truth" --recon "$dir" --name "$preset" > "$dir.eval"
  peak_kb=$(awk -F: '/Maximum resident set size/ {gsub(/ /, "", $2); print $2}' "$dir.time")
  spf=$(awk '/^seconds_per_frame:/ {print $2}' "$dir/report.yaml")
  row=$(awk -v p="$preset" '$1 == p' "$dir.eval")
  printf '%s %9.3f %9.0f\n' "$row" "$spf" "$((peak_kb / 1024))"
done
