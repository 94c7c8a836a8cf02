#!/usr/bin/env bash
# Speed against accuracy on issue 14's family, from one command: on each case the Table-1 methods
# (our SART + hull at that case's oracle-tuned setting, fast, Getreuer, Zang-style, MART) and the presets
# balanced and best, 10 frames each, timed in one run; then one panel per case, wall seconds per
# frame against Avg. Vol. PSNR with its frontier (plot_frontier.py --panels).
#
# The cases, run by family_table.sh (which makes a missing recording; the run in docs/BENCHMARKS.md
# reused those of the earlier sections):
#   OUT/dense/views3, OUT/dense/views2   dense PhiFlow smoke (dense_family.sh, seed 1), 3 and 2 views
#   OUT/p300                             the paper's plume at 300 photo-electrons, 3 views
#   OUT/two1000                          the same plume at 10^3 photo-electrons, 2 views (0/90 deg)
#   OUT/dense-p1000                      the dense smoke (seed 1) at 10^3 photo-electrons, 3 views, its
#                                        flat and dark as recordings of frames (the photon transfer)
# The SART settings are those of each case's oracle grid in docs/BENCHMARKS.md (family_table.sh's
# list).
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
# the rows of five cases of family_table.sh (its recordings made when absent)
CASES="dense3 dense2 p300 two1000 densep1000" "$bench/family_table.sh" "$out"

/usr/bin/python3 "$bench/plot_frontier.py" --wall --panels "$png" \
  "dense smoke, 3 views=$out/dense/views3/frontier.txt" \
  "dense smoke, 2 views=$out/dense/views2/frontier.txt" \
  "300 photo-electrons, 3 views=$out/p300/frontier.txt" \
  "10^3 photo-electrons, 2 views=$out/two1000/frontier.txt" \
  "dense smoke at 10^3 photo-electrons, 3 views=$out/dense-p1000/frontier.txt"
