#!/usr/bin/env bash
# Speed against accuracy on issue 14's family, from one command: on each case the Table-1 methods
# (our SART + hull at that case's oracle-tuned setting, fast, Getreuer, Zang-style) and the presets
# balanced and best, 10 frames each, timed in one run; then one panel per case, wall seconds per
# frame against Avg. Vol. PSNR with its frontier (plot_frontier.py --panels).
#
# The cases (made when absent: the dense smoke by dense_family.sh, the photon recordings by
# recon_protocol.sh with PHOTONS; the run below reused those of the earlier sections):
#   OUT/dense/views3, OUT/dense/views2   dense PhiFlow smoke (dense_family.sh, seed 1), 3 and 2 views
#   OUT/p300                             the paper's plume at 300 photo-electrons, 3 views
#   OUT/two1000                          the same plume at 10^3 photo-electrons, 2 views (0/90 deg)
# The SART settings are those of each case's oracle grid in docs/BENCHMARKS.md (relaxation x sweeps,
# no early stop): 1.9 x 40 and 1.9 x 80 (dense), 0.5 x 10 (300), 0.5 x 40 (two views at 10^3).
#
# Usage: tools/bench/family_frontier.sh [OUT=bench-out] [PNG=docs/img/recon-family-frontier.png]
#   writes OUT/CASE/frontier.txt (recon_protocol.sh's table) and the plot; the machine should be
#   otherwise idle, since the plot's seconds are wall seconds.
# Needs a Release build in ./build, GNU time, pip install phiflow scipy (the dense smoke), and
# Debian's python3-matplotlib.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="${1:-bench-out}"
png="${2:-$root/docs/img/recon-family-frontier.png}"
bench="$root/tools/bench"
export RECON_FRAMES=10
[ -f "$out/dense/views2/synth/truth/volumes.yaml" ] || "$bench/dense_family.sh" "$out/dense"

# case directory, our SART's oracle setting, the views
row() {
  mkdir -p "$1"
  PRESETS="sart:$2,solver.min_relative_change=0 fast getreuer zang balanced best" \
    "$bench/recon_protocol.sh" 10 "$1" "$3" > "$1/frontier.txt"
  cat "$1/frontier.txt"
}
row "$out/dense/views3" solver.relaxation=1.9,solver.iterations=40 0,45,90
row "$out/dense/views2" solver.relaxation=1.9,solver.iterations=80 0,90
PHOTONS=300 row "$out/p300" solver.relaxation=0.5,solver.iterations=10 0,45,90
PHOTONS=1000 row "$out/two1000" solver.relaxation=0.5,solver.iterations=40 0,90

/usr/bin/python3 "$bench/plot_frontier.py" --wall --panels "$png" \
  "dense smoke, 3 views=$out/dense/views3/frontier.txt" \
  "dense smoke, 2 views=$out/dense/views2/frontier.txt" \
  "300 photo-electrons, 3 views=$out/p300/frontier.txt" \
  "10^3 photo-electrons, 2 views=$out/two1000/frontier.txt"
