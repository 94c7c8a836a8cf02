#!/usr/bin/env bash
# Sustained recording from Aravis's fake GigE Vision camera over loopback: `tomofluid capture
# record` beside `arv-camera-test-0.8` (Aravis's own streaming check, which writes nothing) on the
# same fake camera process, one configuration after the other in the same run.
#
# Per configuration (WIDTHxHEIGHT@FPS, Mono8, free run): frames, frames per second (the
# recorder's from its index timestamps: the rate the camera delivered and the recording holds;
# arv-camera-test's over its --duration), pixel MB/s (1e6 bytes) at that rate, wall time of the
# process (the recorder's includes setup and writing out what is left in its ring), frames lost
# (id gaps and ring overflows for the recorder, n_missing_frames for arv-camera-test), damaged
# buffers, and CPU use of the process (user+sys over wall time, in % of one core). The recorder writes a recording folder (one fsync'd TIFF per frame + index) to
# --out (default: a fresh folder under ${TMPDIR:-/tmp}) and, with --shm, also to /dev/shm, which
# separates the disk's part from the capture path's.
#
# The fake camera binds GVCP on 127.0.0.1: the script holds the same lock file as the capture
# tests so it never runs beside them.
#
# Usage: tools/bench/capture_bench.sh [--cli build/tools/tomofluid] [--seconds 8]
#            [--out DIR] [--shm] [--config 512x512@100 ...]
set -euo pipefail

cli=build/tools/tomofluid
seconds=8
out=""
shm=0
configs=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --cli) cli="$2"; shift 2 ;;
    --seconds) seconds="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --shm) shm=1; shift ;;
    --config) configs+=("$2"); shift 2 ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "capture_bench.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ ${#configs[@]} -gt 0 ]] || configs=(512x512@100 512x512@250 1024x1024@100)
for prog in arv-fake-gv-camera-0.8 arv-camera-test-0.8 flock; do
  command -v "$prog" >/dev/null || { echo "capture_bench.sh: $prog not found (aravis-tools, util-linux)" >&2; exit 2; }
done
[[ -x "$cli" ]] || { echo "capture_bench.sh: $cli is not an executable (build first or pass --cli)" >&2; exit 2; }
if [[ -z "$out" ]]; then
  out=$(mktemp -d "${TMPDIR:-/tmp}/tomofluid_capture_bench.XXXXXX")
fi
mkdir -p "$out"
work=$(mktemp -d "${TMPDIR:-/tmp}/tomofluid_capture_bench_logs.XXXXXX")

exec 9>/tmp/tomofluid_test_arv_fake.lock
flock -w 600 9 || { echo "capture_bench.sh: the fake-camera lock stayed busy" >&2; exit 1; }

fake_pid=""
cleanup() {
  [[ -n "$fake_pid" ]] && kill "$fake_pid" 2>/dev/null && wait "$fake_pid" 2>/dev/null
  rm -rf "$work"
  [[ -d /dev/shm/tomofluid_capture_bench.$$ ]] && rm -rf "/dev/shm/tomofluid_capture_bench.$$"
  return 0
}
trap cleanup EXIT

# CPU % of one core from /usr/bin/time's "user sys wall" line.
cpu_pct() { awk '{ if ($3 > 0) printf "%.0f", 100 * ($1 + $2) / $3; else print "?" }' "$1"; }

rows=()
for cfg in "${configs[@]}"; do
  size=${cfg%@*}; fps=${cfg#*@}; w=${size%x*}; h=${size#*x}
  frames=$(( fps * seconds ))
  "$(command -v arv-fake-gv-camera-0.8)" -i 127.0.0.1 -s TFBENCH >"$work/fake.log" 2>&1 &
  fake_pid=$!
  sleep 2

  # 1. arv-camera-test: Aravis streaming, nothing written.
  /usr/bin/time -f "%U %S %e" -o "$work/act.time" \
    arv-camera-test-0.8 -n 127.0.0.1 --duration="$seconds" -w "$w" -h "$h" -f "$fps" \
    >"$work/act.log" 2>&1 || true
  get() { awk -v k="$1" '$1 == k { print $3 }' "$work/act.log"; }
  done_n=$(get n_completed_buffers); fail_n=$(get n_failures); miss_n=$(get n_missing_frames)
  done_n=${done_n:-0}
  rows+=("$(awk -v c="$cfg" -v n="$done_n" -v s="$seconds" -v w="$w" -v h="$h" \
    -v lost="${miss_n:-?}" -v bad="${fail_n:-?}" -v cpu="$(cpu_pct "$work/act.time")" \
    -v wall="$(awk '{ print $3 }' "$work/act.time")" \
    'BEGIN { printf "| %s | arv-camera-test-0.8 (no writing) | %d | %.1f | %.1f | %s | %s | %s | %s |", c, n, n / s, n * w * h / s / 1e6, wall, lost, bad, cpu }')")

  # 2. tomofluid capture record, to the disk (and to tmpfs with --shm).
  targets=("$out/rec_${w}x${h}_${fps}")
  [[ $shm -eq 1 ]] && targets+=("/dev/shm/tomofluid_capture_bench.$$/rec_${w}x${h}_${fps}")
  for dir in "${targets[@]}"; do
    rm -rf "$dir"
    mkdir -p "$(dirname "$dir")"
    sleep 1  # let the previous client's control channel go
    /usr/bin/time -f "%U %S %e" -o "$work/rec.time" \
      "$cli" -q capture record --camera 127.0.0.1 --trigger free_run --frame-rate "$fps" \
      --width "$w" --height "$h" --frames "$frames" --out "$dir" >"$work/rec.log" 2>&1 || true
    line=$(grep -a '^cam0 (127.0.0.1):' "$work/rec.log" | tail -1 || true)
    if [[ -z "$line" ]]; then
      echo "capture_bench.sh: $cfg: the recorder failed:" >&2; tail -5 "$work/rec.log" >&2
      rows+=("| $cfg | tomofluid capture record | failed | | | | | | |")
      continue
    fi
    written=$(sed -E 's/.*: ([0-9]+) written.*/\1/' <<<"$line")
    dropped=$(sed -E 's/.* ([0-9]+) dropped.*/\1/' <<<"$line")
    incomplete=$(sed -E 's/.* ([0-9]+) incomplete.*/\1/' <<<"$line")
    wall=$(awk '{ print $3 }' "$work/rec.time")
    # The camera-side rate from the index timestamps (host time at buffer completion); the
    # recorder's own fps (written / wall) also counts setup and the final drain of the ring.
    ts_fps=$("$cli" -q capture info "$dir" | sed -nE 's/.* ([0-9.]+) fps from timestamps.*/\1/p')
    disk=$(du -sb "$dir" | cut -f1)
    where=$([[ "$dir" == /dev/shm/* ]] && echo "tmpfs" || echo "disk")
    rows+=("| $cfg | tomofluid capture record ($where, $(awk -v b="$disk" -v n="$written" 'BEGIN { printf "%.0f", n ? b / n / 1024 : 0 }') KiB/frame on disk) | $written | ${ts_fps:-?} | $(awk -v f="${ts_fps:-0}" -v w="$w" -v h="$h" 'BEGIN { printf "%.1f", f * w * h / 1e6 }') | $wall | $dropped | $incomplete | $(cpu_pct "$work/rec.time") |")
    rm -rf "$dir"
  done

  kill "$fake_pid" 2>/dev/null; wait "$fake_pid" 2>/dev/null || true
  fake_pid=""
done

echo
echo "Fake GigE camera (arv-fake-gv-camera-0.8, 127.0.0.1), Mono8 free run, ${seconds} s per run, $(nproc) cores"
echo
echo "| config | tool | frames | fps | MB/s (pixels) | wall s | frames lost | damaged buffers | CPU % of a core |"
echo "|---|---|---|---|---|---|---|---|---|"
printf '%s\n' "${rows[@]}"
