#!/usr/bin/env bash
# solver.tv_weight auto (issue 14, "weights the data chooses") against the oracle of a fixed grid,
# on data nobody tuned the rule on: `balanced` with each fixed TV weight of GRID and with `auto`,
# through recon_protocol.sh (the paper's protocol, tomofluid eval at 180 angles), then the
# weight that auto chose (report.yaml: weight_choice.chosen) and its candidates' scores.
#
# Usage: tools/bench/auto_weights.sh CASE [OUT]
#   CASE  dense3   the dense PhiFlow smoke, three views (tools/bench/dense_family.sh's views3)
#         dense2   the same, two views (views2)
#         photons  the photon-limited plume, 300 photo-electrons, 5 bad pixels of each kind
#                  (SYNTH, default --size 50,75,50: an eighth of the paper's grid)
#         sparse   the sparse noise-free plume (SYNTH, default --small: 32x48x32)
#         persp    the distorted perspective rig at 10^3 photo-electrons, full 100x150x100 plume
#                  (photon_family.sh's RIG=perspective recording OUT/p1000; made when missing)
#   RECON_FRAMES   frames reconstructed and scored (default 3; photons 2)
#   GRID           the fixed weights (default 0.0005 0.001 0.002 0.004 0.008 0.016)
#   BASE           the preset the rows change (default balanced)
#   AUTO_SET       more keys for the auto row (KEY=VALUE,...), e.g. weight_choice.block_px=1
#   ONLY_AUTO=1    the auto row alone (the fixed rows are in OUT already)
# Needs a Release build in ./build; dense*: the recordings of dense_family.sh in OUT/.. (made
# here when missing, with PhiFlow).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
case_name="${1:?usage: auto_weights.sh dense3|dense2|photons|sparse|persp [OUT]}"
base="${BASE:-balanced}"
grid="${GRID:-0.0005 0.001 0.002 0.004 0.008 0.016}"
auto_row="$base:solver.tv_weight=auto${AUTO_SET:+,$AUTO_SET}"
rows=""
[ "${ONLY_AUTO:-0}" = 1 ] || for w in $grid; do rows="$rows $base:solver.tv_weight=$w"; done
rows="$rows $auto_row"
export OMP_WAIT_POLICY=PASSIVE
case "$case_name" in
  dense3|dense2)
    dense="${2:-bench-out/dense}"
    rig=views3; [ "$case_name" = dense2 ] && rig=views2
    [ -f "$dense/$rig/synth/truth/volumes.yaml" ] || "$root/tools/bench/dense_family.sh" "$dense"
    out="$dense/$rig"
    RECON_FRAMES="${RECON_FRAMES:-3}" PRESETS="$rows" "$root/tools/bench/recon_protocol.sh" 10 "$out" ;;
  photons)
    out="${2:-bench-out/auto-photons-300}"
    PHOTONS=300 BAD_PIXELS=5 SYNTH="${SYNTH:---size 50,75,50}" RECON_FRAMES="${RECON_FRAMES:-2}" \
      PRESETS="$rows" "$root/tools/bench/recon_protocol.sh" 5 "$out" ;;
  sparse)
    out="${2:-bench-out/auto-sparse}"
    SYNTH="${SYNTH:---small}" RECON_FRAMES="${RECON_FRAMES:-3}" PRESETS="$rows" \
      "$root/tools/bench/recon_protocol.sh" 5 "$out" ;;
  persp)
    out="${2:-bench-out/persp}/p1000"
    PHOTONS=1000 SYNTH="--rig perspective --lensmodel LENSMODEL_OPENCV8" \
      RECON_FRAMES="${RECON_FRAMES:-3}" PRESETS="$rows" "$root/tools/bench/recon_protocol.sh" 10 "$out" ;;
  *) echo "unknown case '$case_name'" >&2; exit 2 ;;
esac
report="$out/recon-$(tr ':=,' '_~+' <<< "$auto_row")/report.yaml"
python3 - "$report" <<'PY'
import sys, yaml
w = yaml.safe_load(open(sys.argv[1]))['weight_choice']
tried = ' '.join(f"{c['weight']:.4g}:{c['score']:.4g}" for c in w['candidates'])
print(f"auto chose {w['chosen']:.4g} (ran {w['ran']}; frames {w['frames']}, {w['held_out_pixels']} "
      f"held-back pixels, noise sigma {['%.3g' % s for s in w['noise_sigma']]}, noise floor "
      f"{w['noise_floor']:.4g}, {w['solves']} solves in {w['seconds']:.1f} s); weight:score {tried}")
PY
