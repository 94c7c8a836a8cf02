#!/usr/bin/env bash
# The dense turbulent regime of issue 14, from one command: smoke that fills much of the box,
# simulated by PhiFlow (tools/bench/phiflow_smoke.py; a simulator none of us wrote), rendered by
# `tomofluid synth --truth-from` with 3x3 sub-rays per pixel at quarter-voxel steps (the
# reconstruction projects one ray per pixel at one-voxel steps, so no inverse crime) for three
# orthographic views (0/45/90 deg) and two (0/90), then, with TABLE=1, its Table 1.
#
# The simulation: 24x36x24 cells, resampled (cubic) to the 48x72x48 reconstruction grid; eight
# sources held at their concentration at heights 5-70 % of the box, switched on two steps apart;
# buoyancy, a random initial velocity (2 cells/step, features 1/6 of the box) and vorticity
# confinement; 45 steps before the 10 frames written. About 4 CPU minutes (PhiFlow 3.4.0, NumPy).
#
# Usage: tools/bench/dense_family.sh [OUT=bench-out/dense]
#   TABLE=1            also run the Table-1 rows on both rigs (OUT/views3, OUT/views2): our SART +
#                      hull over relaxation {0.25..1.9} x sweeps {10..80} (TUNE=0 skips it), ASTRA
#                      SART + hull over the same grid via astra_table.py --tune (ASTRA=0 skips it),
#                      then PRESETS via recon_protocol.sh (default below); ~25 min wall here
#   PRESETS="..."      rows for recon_protocol.sh (NAME or NAME:KEY=VALUE,...)
#   KNOBS=1            instead, the knob sweep of docs/BENCHMARKS.md: balanced with one (or a few)
#                      keys changed, on both rigs (~25 min wall here)
#   RECON_FRAMES=N     reconstruct the first N frames only
#   SEED=N             the simulation's seed (default 1; another seed: the same regime, other smoke, a case
#                      no default was tuned on)
#   RIG=perspective    render through tomofluid synth's distorted perspective rig (two or three
#                      LENSMODEL_OPENCV8 cameras) instead of the orthographic ring; no ASTRA rows
#                      (its CPU projectors are 2-D slices, which a perspective cone is not)
# Prints the occupancy of every truth frame (fraction of voxels above 5 % of that frame's peak).
# Needs: a Release build in ./build, pip install phiflow scipy (and astra-toolbox for TABLE=1).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="${1:-bench-out/dense}"
tf="${BUILD:-$root/build}/tools/tomofluid"
py="${PYTHON:-python3}"
mkdir -p "$out"

if [ ! -f "$out/phiflow/volumes.yaml" ]; then
  "$py" "$root/tools/bench/phiflow_smoke.py" "$out/phiflow" --size 48 72 48 --sim-scale 2 \
    --frames 10 --skip 45 --sources 8 --source-y 0.05 0.7 --radius 0.1 0.16 --stagger 2 \
    --noise 2.0 --noise-scale 6 --hold --vorticity 0.4 --buoyancy 0.08 --seed "${SEED:-1}" \
    2> "$out/phiflow.log" || { tail -20 "$out/phiflow.log"; exit 1; }
fi
for rig in "views3 0,45,90" "views2 0,90"; do
  set -- $rig
  if [ ! -f "$out/$1/synth/truth/volumes.yaml" ]; then
    "$tf" -q synth --truth-from "$out/phiflow" --frames 10 --skip 0 --angles "$2" \
      --rig "${RIG:-orthographic}" --out "$out/$1/synth"
  fi
done

"$py" - "$out/views3/synth/truth" <<'PY'
import sys, glob, numpy as np
fill = [(np.load(f) > 0.05 * np.load(f).max()).mean() for f in sorted(glob.glob(sys.argv[1] + '/density/*.npy'))]
print('occupancy (voxels above 5 % of the frame peak): ' + ' '.join(f'{100 * x:.0f}%' for x in fill)
      + f'; mean {100 * np.mean(fill):.1f} %')
PY

if [ "${KNOBS:-0}" = 1 ]; then
  b=balanced
  PRESETS="$b:solver.tv_weight=0.0005 $b:solver.tv_weight=0.001 $b:solver.tv_weight=0.004
    $b:solver.tv_weight=0.008 $b:solver.tv_weight=0.016 $b:solver.iterations=10 $b:solver.iterations=60
    $b:visual_hull.enabled=false $b:temporal.consistency_weight=0 $b:temporal.consistency_weight=0.003
    $b:temporal.consistency_weight=0.01 $b:novel_views.enabled=true $b:temporal.enabled=false
    $b:solver.relaxation=1.9 $b:temporal.outer_iterations=4 $b:projector.supersample=2
    $b:projector.step_voxels=0.5 $b:projector.supersample=3,projector.step_voxels=0.25
    $b:temporal.sweeps=20 $b:temporal.warp_blend=0 $b:temporal.warp_blend=0.5
    $b:temporal.outer_iterations=4,solver.iterations=60,projector.supersample=2,projector.step_voxels=0.5
    sart:solver.relaxation=1.9,solver.iterations=40,solver.min_relative_change=0,projector.supersample=2,projector.step_voxels=0.5
    sart:solver.relaxation=1.9,solver.iterations=40,solver.min_relative_change=0,visual_hull.enabled=false
    $b:solver.tv_weight=0.001,temporal.outer_iterations=4,projector.step_voxels=0.5
    $b:solver.min_relative_change=1e-5
    $b:solver.min_relative_change=1e-5,projector.step_voxels=0.5,projector.supersample=2
    $b:visual_hull.threshold_fraction=0.01
    $b:velocity.warps=3,velocity.iterations=30,temporal.outer_iterations=3,temporal.sweeps=15" \
    "$root/tools/bench/recon_protocol.sh" 10 "$out/views3"
  PRESETS="$b:solver.tv_weight=0.001 $b:solver.tv_weight=0.004 $b:solver.tv_weight=0.008
    $b:solver.tv_weight=0.016 $b:solver.tv_weight=0.032
    $b:visual_hull.enabled=false $b:temporal.enabled=false" \
    "$root/tools/bench/recon_protocol.sh" 10 "$out/views2"
  exit 0
fi
[ "${TABLE:-0}" = 1 ] || exit 0
# Oracle tuning of our SART + hull: every relaxation x sweeps pair, no early stop; the table's SART
# row is the best of these by Avg. Vol. PSNR (it sees the truth).
sart_rows=""
for n in 10 20 40 80; do
  for r in 0.25 0.5 1.0 1.5 1.9; do
    sart_rows="$sart_rows sart:solver.relaxation=$r,solver.iterations=$n,solver.min_relative_change=0"
  done
done
for rig in views3 views2; do
  echo "== $rig"
  [ "${TUNE:-1}" = 1 ] && PRESETS="$sart_rows" "$root/tools/bench/recon_protocol.sh" 10 "$out/$rig"
  astra=1
  [ "${RIG:-orthographic}" = perspective ] && astra=0
  if [ "${ASTRA:-$astra}" = 1 ]; then
    "$py" "$root/tools/bench/astra_table.py" "$out/$rig/synth" "$out/$rig/recon-astra" --tune \
      --grid-sweeps 10 20 40 80 --grid-relax 0.25 0.5 1.0 1.5 1.9 --tomofluid "$tf" \
      ${RECON_FRAMES:+--frames "$RECON_FRAMES"}
  fi
  PRESETS="${PRESETS:-fast balanced best getreuer zang mart}" "$root/tools/bench/recon_protocol.sh" 10 "$out/$rig"
done
