#!/usr/bin/env bash
# Issue 14's family, Table 1 on every case from one command: on each case our SART + hull at that
# case's oracle-tuned setting, fast, Getreuer, Zang-style, MART and the presets balanced and best,
# 10 frames each (recon_protocol.sh), one OUT/CASE/frontier.txt per case; then family_table.py's
# summary (every case's averages, the margins over the tuned SART, and the done-when's checks).
#
# The cases (name: folder, recording, our SART's oracle setting from the case's grid in
# docs/BENCHMARKS.md, relaxation x sweeps without an early stop). A missing recording is made:
#   dense3, dense2        OUT/dense/views3|views2        PhiFlow smoke, seed 1 (dense_family.sh)   1.9 x 40, 1.9 x 80
#   dense3s2, dense2s2    OUT/dense-s2/views3|views2     seed 2                                     1.9 x 20, 1.9 x 80
#   dense3s3, dense2s3    OUT/dense-s3/views3|views2     seed 3                                     1.9 x 40, 1.9 x 80
#   dense3p, dense2p      OUT/dense-persp/views3|views2  seed 1, the distorted perspective rig      1.9 x 10, 1.9 x 40
#   densep1000            OUT/dense-p1000                seed 1 at 10^3 photo-electrons, its flat
#                                                        and dark as recordings (photon transfer)  1.9 x 20
#   c10                   OUT/c10                        the paper's plume, noise-free, 3 views     1.5 x 40
#   p10000, p1000, p300   OUT/p10000|p1000|p300          the plume at 10^4, 10^3, 300 e-, 3 views   1.5 x 40, 1.5 x 10, 0.5 x 10
#   two1000               OUT/two1000                    10^3 photo-electrons, 2 views (0/90)       0.5 x 40
#   persp1000, persp300   OUT/persp/p1000|p300           10^3 and 300, the distorted perspective rig 1.0 x 5, 0.5 x 5
#
# Usage: tools/bench/family_table.sh [OUT=bench-out]
#   CASES="dense3 p300"   only these cases (default: all of the list above)
#   REUSE=1               keep a case whose frontier.txt exists (its rows as they were)
#   PRESETS="..."         the rows after our SART (default: fast getreuer zang mart balanced best)
# Needs a Release build in ./build (BUILD=...), GNU time, and for the dense recordings
# pip install phiflow scipy. About 50 min wall for every case on a 2-core machine, idle.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="${1:-bench-out}"
bench="$root/tools/bench"
tf="${BUILD:-$root/build}/tools/tomofluid"
export RECON_FRAMES=10
rows="${PRESETS:-fast getreuer zang mart balanced best}"
cases="${CASES:-dense3 dense2 dense3s2 dense2s2 dense3s3 dense2s3 dense3p dense2p densep1000 c10 p10000 p1000 p300 two1000 persp1000 persp300}"

dense() {  # dense FOLDER [SEED] [RIG]: the dense recordings of one simulation
  [ -f "$out/$1/views2/synth/truth/volumes.yaml" ] && return
  # the perspective rig renders seed 1's simulation
  [ -n "${3:-}" ] && [ ! -e "$out/$1/phiflow" ] && mkdir -p "$out/$1" && ln -s ../dense/phiflow "$out/$1/phiflow"
  SEED="${2:-1}" RIG="${3:-orthographic}" "$bench/dense_family.sh" "$out/$1"
}

# case FOLDER SART_SETTING ANGLES: one case's rows into FOLDER/frontier.txt (recon_protocol.sh
# makes a missing plume recording, with PHOTONS and SYNTH from the caller)
case_rows() {
  if [ -n "${REUSE:-}" ] && [ -s "$1/frontier.txt" ]; then cat "$1/frontier.txt"; return; fi
  mkdir -p "$1"
  PRESETS="sart:$2,solver.min_relative_change=0 $rows" "$bench/recon_protocol.sh" 10 "$1" "$3" \
    > "$1/frontier.txt"
  cat "$1/frontier.txt"
}

for c in $cases; do
  echo "== $c"
  case "$c" in
    dense3) dense dense; case_rows "$out/dense/views3" solver.relaxation=1.9,solver.iterations=40 0,45,90 ;;
    dense2) dense dense; case_rows "$out/dense/views2" solver.relaxation=1.9,solver.iterations=80 0,90 ;;
    dense3s2) dense dense-s2 2; case_rows "$out/dense-s2/views3" solver.relaxation=1.9,solver.iterations=20 0,45,90 ;;
    dense2s2) dense dense-s2 2; case_rows "$out/dense-s2/views2" solver.relaxation=1.9,solver.iterations=80 0,90 ;;
    dense3s3) dense dense-s3 3; case_rows "$out/dense-s3/views3" solver.relaxation=1.9,solver.iterations=40 0,45,90 ;;
    dense2s3) dense dense-s3 3; case_rows "$out/dense-s3/views2" solver.relaxation=1.9,solver.iterations=80 0,90 ;;
    dense3p) dense dense; dense dense-persp 1 perspective
      case_rows "$out/dense-persp/views3" solver.relaxation=1.9,solver.iterations=10 0,45,90 ;;
    dense2p) dense dense; dense dense-persp 1 perspective
      case_rows "$out/dense-persp/views2" solver.relaxation=1.9,solver.iterations=40 0,90 ;;
    densep1000) dense dense
      if [ ! -f "$out/dense-p1000/synth/truth/volumes.yaml" ]; then
        "$tf" -q synth --truth-from "$out/dense/phiflow" --frames 10 --skip 0 --angles 0,45,90 \
          --sensor-photons 1000 --bad-pixels 5 --calibration-recordings --out "$out/dense-p1000/synth"
      fi
      PHOTONS=1000 CALIBRATION=frames case_rows "$out/dense-p1000" solver.relaxation=1.9,solver.iterations=20 0,45,90 ;;
    c10) case_rows "$out/c10" solver.relaxation=1.5,solver.iterations=40 0,45,90 ;;
    p10000) PHOTONS=10000 case_rows "$out/p10000" solver.relaxation=1.5,solver.iterations=40 0,45,90 ;;
    p1000) PHOTONS=1000 case_rows "$out/p1000" solver.relaxation=1.5,solver.iterations=10 0,45,90 ;;
    p300) PHOTONS=300 case_rows "$out/p300" solver.relaxation=0.5,solver.iterations=10 0,45,90 ;;
    two1000) PHOTONS=1000 case_rows "$out/two1000" solver.relaxation=0.5,solver.iterations=40 0,90 ;;
    persp1000) PHOTONS=1000 SYNTH="--rig perspective --lensmodel LENSMODEL_OPENCV8" case_rows "$out/persp/p1000" \
      solver.relaxation=1.0,solver.iterations=5 0,45,90 ;;
    persp300) PHOTONS=300 SYNTH="--rig perspective --lensmodel LENSMODEL_OPENCV8" case_rows "$out/persp/p300" \
      solver.relaxation=0.5,solver.iterations=5 0,45,90 ;;
    *) echo "family_table.sh: unknown case '$c' (see the list at the top of this script)" >&2; exit 2 ;;
  esac
done

"${PYTHON:-/usr/bin/python3}" "$bench/family_table.py" "$out"
