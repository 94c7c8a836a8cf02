#!/usr/bin/env bash
# Frame-by-frame runs and eval over long recordings of the small plume (32x48x32, three
# orthographic views), and per-frame solves at once against one at a time.
#   1. `fast` with velocity on the first N frames, for each N: peak resident MiB (VmHWM, GNU
#      time), report.yaml's estimate, wall and CPU seconds per frame (the flat-memory check of
#      issue 15 item 4).
#   2. `tomofluid eval` of those runs for each N of eval_frames: peak MiB and CPU s/frame, with
#      the default --cache-mb and with --cache-mb 0 (no truth projection kept).
#   3. Solves at once (issue 16): on the first `concurrency_frames` frames, `fast` (velocity
#      off and on) and balanced's own per-frame solves (temporal.enabled false), with
#      sequence.concurrent_frames 1 and 0 (from the grid and the threads), each twice in turn:
#      frames/s and CPU s/frame, and whether the volumes are the same bytes.
# On a loaded machine compare CPU seconds and same-run ratios (OMP_WAIT_POLICY=PASSIVE).
#
# Usage: tools/bench/frame_by_frame.sh [out=bench-out/frame-by-frame] [frames="100 500 2000"]
#                                      [eval_frames="100 1000"] [concurrency_frames=100]
# An empty frames or eval_frames ("") skips that part.
# Needs a Release build in ./build (BUILD=... to override) and GNU time (/usr/bin/time).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${BUILD:-$root/build}"
out="${1:-bench-out/frame-by-frame}"
counts="${2-100 500 2000}"
eval_counts="${3-100 1000}"
at_once_frames="${4:-100}"
tf="$build/tools/tomofluid"
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
mkdir -p "$out"
largest=$at_once_frames
for n in $counts $eval_counts; do [ "$n" -gt "$largest" ] && largest=$n; done
synth="$out/synth-$largest"  # one simulation for every run
if [ ! -f "$synth/truth/volumes.yaml" ]; then
  "$tf" -q synth --small --frames "$largest" --skip 16 --out "$synth"
fi
common=(--rig "$synth/rig.yaml" --recording "$synth/recording" --set output.png=false
        --set output.vdb=false)
fast=(--config "$root/configs/recon/fast.yaml")

# recon DIR ARGS...: runs recon into DIR, leaves "kib wall user sys" in DIR.time.
recon() {
  local dir=$1
  shift
  /usr/bin/time -f "%M %e %U %S" -o "$dir.time" "$tf" -q recon --overwrite "${common[@]}" \
    --out "$dir" "$@" >"$dir.log" 2>&1
}

echo "fast, velocity on: peak memory against the length"
echo "| frames | peak MiB | estimate MB | s/frame | CPU s/frame |"
echo "|---:|---:|---:|---:|---:|"
for n in $(printf '%s\n' $counts $eval_counts | sort -nu); do  # eval's inputs too
  dir="$out/fast-n$n"
  recon "$dir" "${fast[@]}" --frames "$n" --set velocity.enabled=true
  read -r kib wall user sys <"$dir.time"
  estimate=$(awk '/^memory_estimate_mb:/ {print $2}' "$dir/report.yaml")
  case " $counts " in *" $n "*)
    awk -v n="$n" -v k="$kib" -v e="$estimate" -v w="$wall" -v u="$user" -v s="$sys" \
      'BEGIN { printf "| %d | %.1f | %.1f | %.3f | %.3f |\n", n, k / 1024, e, w / n, (u + s) / n }' ;;
  esac
done

echo
echo "eval (180 angles): peak memory against the length"
echo "| frames | --cache-mb | peak MiB | CPU s/frame |"
echo "|---:|---:|---:|---:|"
for n in $eval_counts; do
  for cache in 256 0; do
    dir="$out/eval-n$n-c$cache"
    /usr/bin/time -f "%M %e %U %S" -o "$dir.time" "$tf" -q eval --truth "$synth/truth" \
      --recon "$out/fast-n$n" --out "$dir" --cache-mb "$cache" >"$dir.log" 2>&1
    read -r kib wall user sys <"$dir.time"
    awk -v n="$n" -v c="$cache" -v k="$kib" -v u="$user" -v s="$sys" \
      'BEGIN { printf "| %d | %d | %.1f | %.3f |\n", n, c, k / 1024, (u + s) / n }'
  done
  cmp -s "$out/eval-n$n-c256/eval.yaml" "$out/eval-n$n-c0/eval.yaml" ||
    echo "eval.yaml differs between --cache-mb 256 and 0 at $n frames"
done

echo
echo "per-frame solves at once ($at_once_frames frames, OMP_NUM_THREADS=${OMP_NUM_THREADS:-all})"
echo "| run | at once | threads each | frames/s | CPU s/frame | same bytes |"
echo "|---|---:|---:|---:|---:|---|"
n=$at_once_frames
for run in fast fast-velocity balanced-own; do
  case $run in
    fast) args=("${fast[@]}") ;;
    fast-velocity) args=("${fast[@]}" --set velocity.enabled=true) ;;
    balanced-own) args=(--set temporal.enabled=false) ;;
  esac
  for turn in 1 2; do
    for k in 1 0; do
      dir="$out/$run-k$k-t$turn"
      recon "$dir" "${args[@]}" --frames "$n" --set sequence.concurrent_frames=$k
      read -r kib wall user sys <"$dir.time"
      at_once=$(awk '/^concurrent_frames:/ {print $2}' "$dir/report.yaml")
      threads=$(awk '/^threads_per_frame:/ {print $2}' "$dir/report.yaml")
      same=yes
      for f in "$out/$run-k1-t1"/density/*.npy "$out/$run-k1-t1"/velocity/*.npy; do
        [ -f "$f" ] || continue
        cmp -s "$f" "$dir/${f#"$out/$run-k1-t1/"}" || same=no
      done
      awk -v r="$run" -v a="$at_once" -v t="$threads" -v n="$n" -v w="$wall" -v u="$user" \
        -v s="$sys" -v same="$same" \
        'BEGIN { printf "| %s | %d | %d | %.2f | %.4f | %s |\n", r, a, t, n / w, (u + s) / n, same }'
    done
  done
done
