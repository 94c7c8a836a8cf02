#!/usr/bin/env bash
# Reconstruction on the paper's protocol: the 100x150x100 plume, orthographic views (default
# 0/45/90 deg), N frames, evaluated at 180 angles; one Table-1 row, seconds per frame and peak
# memory per config. A config name is a preset (configs/recon/NAME.yaml), a benchmark config
# (tools/bench/configs/NAME.yaml: the Table-1 baselines sart, sart-r1, getreuer and zang), or a
# variant of balanced written here: balanced-nohull and the ablations balanced-notemporal,
# balanced-notv, balanced-noconsistency, balanced-noblend; and sirt.
#
# Usage: tools/bench/recon_protocol.sh [frames=20] [out=bench-out/sart] [angles=0,45,90]
#   PRESETS="sart getreuer zang balanced"  the Table-1 rows (default: fast balanced best
#                                          balanced-nohull sirt)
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

# Variants of the balanced preset written next to the results, so the table says exactly what
# ran: without the visual hull, and the ablations (each prior of the full solve removed in turn).
balanced="$root/configs/recon/balanced.yaml"
section() {  # section KEY VALUE: set KEY inside the first section that has it
  sed "0,/^  $1:.*/s//  $1: $2/" "$balanced"
}
sed '/^visual_hull:/,/^[a-z]/ s/^  enabled: true/  enabled: false/' "$balanced" > "$out/balanced-nohull.yaml"
sed '/^temporal:/,/^[a-z]/ s/^  enabled: true/  enabled: false/' "$balanced" > "$out/balanced-notemporal.yaml"
section tv_weight 0.0 > "$out/balanced-notv.yaml"
section consistency_weight 0.0 > "$out/balanced-noconsistency.yaml"
section warp_blend 0.0 > "$out/balanced-noblend.yaml"
cat > "$out/sirt.yaml" <<'YAML'
preset: sirt-baseline
solver: {method: sirt, iterations: 40, relaxation: 1.5, min_relative_change: 0.0}
visual_hull: {enabled: false}
temporal: {enabled: false}
YAML

printf '%-13s %12s %12s %12s %12s %12s %12s %10s %12s %9s %9s\n' preset 05 15 25 35 avg_proj avg_vol vol_supp epe s/frame peak_MB
limit=()
[ -n "${RECON_FRAMES:-}" ] && limit=(--frames "$RECON_FRAMES")
for preset in ${PRESETS:-fast balanced best balanced-nohull sirt}; do
  case "$preset" in
    fast|balanced|best) cfg="$root/configs/recon/$preset.yaml" ;;
    balanced-*|sirt) cfg="$out/$preset.yaml" ;;
    *) cfg="$root/tools/bench/configs/$preset.yaml" ;;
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
