#!/usr/bin/env bash
# Throughput of the windowed 4-D solve on 1, 2, 3 ... MPI ranks of this machine. Synthesizes the
# small plume (32x48x32, three orthographic views) once, then reconstructs its N frames with
# the balanced preset (velocity on) in windows of W frames (default halo, outer_iterations + 1)
# under `mpirun -np R` for each R, one OpenMP thread per rank (so R ranks use R cores), plus one
# process with all cores' threads as the single-machine reference. OpenMP threads wait
# passively (OMP_WAIT_POLICY=PASSIVE): spinning threads of several processes on few cores starve
# each other. Prints one row per run:
# ranks, threads per rank, wall s, frames/s, CPU s per frame (user + system of all ranks, GNU
# time over mpirun), and whether the volumes equal the 1-rank run's (cmp of every .npy).
#
# Usage: tools/bench/mpi_ranks.sh [out=bench-out/mpi-ranks] [frames=48] [window=8] [ranks="1 2 3"]
# Needs a Release build with MPI in ./build (BUILD=... to override), mpirun and GNU time.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${BUILD:-$root/build}"
out="${1:-bench-out/mpi-ranks}"
frames="${2:-48}"
window="${3:-8}"
ranks="${4:-1 2 3}"
tf="$build/tools/tomofluid"
mkdir -p "$out"
if [ ! -f "$out/synth/truth/volumes.yaml" ]; then
  "$tf" -q synth --small --frames "$frames" --skip 16 --out "$out/synth"
fi
settings=(--set velocity.enabled=true --set output.png=false --set output.vdb=false
          --set temporal.window_frames="$window")

row() {  # row NAME RANKS THREADS COMMAND...
  local name="$1" r="$2" t="$3"; shift 3
  local dir="$out/$name"
  /usr/bin/time -f "%e %U %S" -o "$dir.time" env OMP_NUM_THREADS="$t" OMP_WAIT_POLICY=PASSIVE "$@" -q recon --overwrite \
    --rig "$out/synth/rig.yaml" --recording "$out/synth/recording" --out "$dir" \
    "${settings[@]}" >"$dir.log" 2>&1
  read -r wall user sys <"$dir.time"
  local same=yes
  for f in "$out/r1/density/"*.npy "$out/r1/velocity/"*.npy; do
    [ -f "$f" ] || continue
    cmp -s "$f" "$dir/${f#"$out/r1/"}" || same=no
  done
  awk -v r="$r" -v t="$t" -v w="$wall" -v u="$user" -v s="$sys" -v n="$frames" -v same="$same" \
    'BEGIN { printf "| %d | %d | %.1f | %.3f | %.2f | %s |\n", r, t, w, n / w, (u + s) / n, same }'
}

echo "| ranks | threads/rank | wall s | frames/s | CPU s/frame | volumes = 1 rank |"
echo "|---:|---:|---:|---:|---:|---|"
mpirun=(mpirun --oversubscribe --allow-run-as-root --bind-to none)
for r in $ranks; do
  row "r$r" "$r" 1 "${mpirun[@]}" -np "$r" "$tf"
done
row "alone" 1 "$(nproc)" "$tf"
