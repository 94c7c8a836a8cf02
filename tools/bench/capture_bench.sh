#!/usr/bin/env bash
# Sustained recording from Aravis's fake GigE Vision camera over loopback: `tomofluid capture
# record` beside `arv-camera-test-0.8` (Aravis's own streaming check, which writes nothing) on the
# same fake camera process, one configuration after the other in the same run.
#
# Per configuration (WIDTHxHEIGHT@FPS, Mono8, free run), --repeats interleaved rounds of
# arv-camera-test, the recorder to disk (and to tmpfs), each for --seconds: frames, frames per
# second of the run, the steady rate (frames per second after the first second of streaming,
# the same for both tools: the recorder's from its index timestamps, arv-camera-test's from its
# once-a-second rate lines), pixel MB/s (1e6 bytes) at that rate, wall time of the process
# (the recorder's includes setup and writing out what is left in its ring), frames lost
# (id gaps and ring overflows for the recorder, n_missing_frames for arv-camera-test), damaged
# buffers, and CPU use of the process (user+sys over wall time, in % of one core). The recorder
# writes a recording folder (--storage raw: frames.raw per camera, the default; or tiff: one
# TIFF per frame) to --out (default: a fresh folder under ${TMPDIR:-/tmp}) and, with --shm, also
# to /dev/shm, which separates the disk's part from the capture path's.
#
# --writer: writer throughput to the --out disk: bench_capture_writer (RecordingWriter alone,
#   1024x1024 Mono8 frames in groups of 32 and of 4, as the recorder's writer sends them) beside
#   `dd oflag=direct conv=fdatasync` of the same block size (the raw disk rate) and buffered
#   `dd conv=fdatasync` (what any page-cache path, e.g. uncompressed TIFF, is bounded by), each
#   --repeats times in turn; medians.
# --grouping: two free-running fakes (--address and --address2) recorded together for
#   --seconds (groups matched on host timestamps); `capture info`'s timestamp spread within
#   frame groups (median, max, groups over half a period), at 50 and 100 Hz, with host and with
#   device timestamps in the index (the fake stamps a frame when it draws it: the spread of
#   those is what the matching got right or wrong, without the host's receive jitter).
#   --stop-ms N plants the stalls that a loaded host causes by chance: 2 s into each recording
#   the first fake is stopped (SIGSTOP) for N ms, 2 s later the second one.
#
# The fake cameras bind GVCP on --address (default 127.0.0.1; the second on --address2, default
# 127.0.0.2, added to lo for the run if missing): the script holds the same lock file as the
# capture tests so it never runs beside them.
#
# Usage: tools/bench/capture_bench.sh [--cli build/tools/tomofluid] [--seconds 8]
#            [--out DIR] [--shm] [--config 512x512@100 ...] [--storage raw|tiff]
#            [--writer] [--grouping] [--no-sustained] [--repeats 3]
#            [--address 127.0.0.1] [--address2 127.0.0.2] [--stop-ms 0]
set -euo pipefail

cli=build/tools/tomofluid
seconds=8
out=""
shm=0
configs=()
storage=raw
writer=0
grouping=0
sustained=1
repeats=3
address=127.0.0.1
address2=127.0.0.2
stop_ms=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --cli) cli="$2"; shift 2 ;;
    --seconds) seconds="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --shm) shm=1; shift ;;
    --config) configs+=("$2"); shift 2 ;;
    --storage) storage="$2"; shift 2 ;;
    --writer) writer=1; shift ;;
    --grouping) grouping=1; shift ;;
    --no-sustained) sustained=0; shift ;;
    --repeats) repeats="$2"; shift 2 ;;
    --address) address="$2"; shift 2 ;;
    --address2) address2="$2"; shift 2 ;;
    --stop-ms) stop_ms="$2"; shift 2 ;;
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
fake2_pid=""
added=()
cleanup() {
  # (-CONT first: a fake stopped by --stop-ms would not act on the TERM)
  [[ -n "$fake_pid" ]] && kill -CONT "$fake_pid" 2>/dev/null && kill "$fake_pid" 2>/dev/null && wait "$fake_pid" 2>/dev/null
  [[ -n "$fake2_pid" ]] && kill -CONT "$fake2_pid" 2>/dev/null && kill "$fake2_pid" 2>/dev/null && wait "$fake2_pid" 2>/dev/null
  for a in "${added[@]}"; do ip addr del "$a/8" dev lo 2>/dev/null || true; done
  rm -rf "$work"
  [[ -d /dev/shm/tomofluid_capture_bench.$$ ]] && rm -rf "/dev/shm/tomofluid_capture_bench.$$"
  return 0
}
trap cleanup EXIT

# An address the fake can bind: on lo already, or added for this run.
need_address() {
  ip -4 addr show dev lo | grep -q "inet $1/" && return 0
  ip addr add "$1/8" dev lo || { echo "capture_bench.sh: cannot add $1 to lo (root?)" >&2; exit 1; }
  added+=("$1")
}
need_address "$address"
median() { sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }

# CPU % of one core from /usr/bin/time's "user sys wall" line.
cpu_pct() { awk '{ if ($3 > 0) printf "%.0f", 100 * ($1 + $2) / $3; else print "?" }' "$1"; }

# The delivered rate in the steady state, the same way for both tools: frames per second after
# the first second of streaming (the fake starts streaming up to 100 ms after the acquisition
# starts, and its first frame is off its grid). arv-camera-test: the mean of its once-a-second
# "N frames/s" lines after the first; the recorder: its index timestamps after the first second.
steady_index() {
  awk -F, 'NR > 1 { t[++n] = $2 } END {
    for (i = 1; i <= n && t[i] < t[1] + 1e9; ++i) {}
    if (n - i < 1) { print "?"; exit }
    printf "%.1f", (n - i) / ((t[n] - t[i]) * 1e-9) }' "$1"
}
steady_peer() { awk '/frames\/s/ { if (++k > 1) { s += $1; m++ } } END { if (m) printf "%.1f", s / m; else print "?" }' "$1"; }

rows=()
pairs="$work/pairs"; : >"$pairs"
[[ $sustained -eq 1 ]] || configs=()
for cfg in "${configs[@]}"; do
  size=${cfg%@*}; fps=${cfg#*@}; w=${size%x*}; h=${size#*x}
  "$(command -v arv-fake-gv-camera-0.8)" -i "$address" -s TFBENCH >"$work/fake.log" 2>&1 &
  fake_pid=$!
  sleep 2
  # Interleaved rounds (peer, recorder to disk, recorder to tmpfs) on the same fake process,
  # each a fixed --seconds, so a change of the machine's load hits every tool alike.
  for ((round = 1; round <= repeats; ++round)); do
  # 1. arv-camera-test: Aravis streaming, nothing written.
  /usr/bin/time -f "%U %S %e" -o "$work/act.time" \
    arv-camera-test-0.8 -n "$address" --duration="$seconds" -w "$w" -h "$h" -f "$fps" \
    >"$work/act.log" 2>&1 || true
  get() { awk -v k="$1" '$1 == k { print $3 }' "$work/act.log"; }
  done_n=$(get n_completed_buffers); fail_n=$(get n_failures); miss_n=$(get n_missing_frames)
  done_n=${done_n:-0}
  peer_steady=$(steady_peer "$work/act.log")
  rows+=("$(awk -v c="$cfg" -v n="$done_n" -v s="$seconds" -v w="$w" -v h="$h" -v r="$round" \
    -v st="$peer_steady" -v lost="${miss_n:-?}" -v bad="${fail_n:-?}" -v cpu="$(cpu_pct "$work/act.time")" \
    -v wall="$(awk '{ print $3 }' "$work/act.time")" \
    'BEGIN { printf "| %s | %d | arv-camera-test-0.8 (no writing) | %d | %.1f | %s | %.1f | %s | %s | %s | %s |", c, r, n, n / s, st, st * w * h / 1e6, wall, lost, bad, cpu }')")

  # 2. tomofluid capture record, to the disk (and to tmpfs with --shm), for the same time.
  targets=("$out/rec_${w}x${h}_${fps}")
  [[ $shm -eq 1 ]] && targets+=("/dev/shm/tomofluid_capture_bench.$$/rec_${w}x${h}_${fps}")
  for dir in "${targets[@]}"; do
    rm -rf "$dir"
    mkdir -p "$(dirname "$dir")"
    sleep 1  # let the previous client's control channel go
    /usr/bin/time -f "%U %S %e" -o "$work/rec.time" \
      "$cli" -q capture record --camera "$address" --storage "$storage" --trigger free_run --frame-rate "$fps" \
      --width "$w" --height "$h" --seconds "$seconds" --out "$dir" >"$work/rec.log" 2>&1 || true
    line=$(grep -a "^cam0 ($address):" "$work/rec.log" | tail -1 || true)
    if [[ -z "$line" ]]; then
      echo "capture_bench.sh: $cfg: the recorder failed:" >&2; tail -5 "$work/rec.log" >&2
      rows+=("| $cfg | $round | tomofluid capture record | failed | | | | | | | |")
      continue
    fi
    written=$(sed -E 's/.*: ([0-9]+) written.*/\1/' <<<"$line")
    dropped=$(sed -E 's/.* ([0-9]+) dropped.*/\1/' <<<"$line")
    incomplete=$(sed -E 's/.* ([0-9]+) incomplete.*/\1/' <<<"$line")
    wall=$(awk '{ print $3 }' "$work/rec.time")
    rec_steady=$(steady_index "$dir/cam0/index.csv")
    disk=$(du -sb "$dir" | cut -f1)
    where=$([[ "$dir" == /dev/shm/* ]] && echo "tmpfs" || echo "disk")
    echo "$cfg $where $peer_steady $rec_steady" >>"$pairs"
    rows+=("| $cfg | $round | tomofluid capture record ($where, $(awk -v b="$disk" -v n="$written" 'BEGIN { printf "%.0f", n ? b / n / 1024 : 0 }') KiB/frame on disk) | $written | $(awk -v n="$written" -v s="$seconds" 'BEGIN { printf "%.1f", n / s }') | $rec_steady | $(awk -v f="${rec_steady/\?/0}" -v w="$w" -v h="$h" 'BEGIN { printf "%.1f", f * w * h / 1e6 }') | $wall | $dropped | $incomplete | $(cpu_pct "$work/rec.time") |")
    rm -rf "$dir"
  done
  done

  kill "$fake_pid" 2>/dev/null; wait "$fake_pid" 2>/dev/null || true
  fake_pid=""
done

if [[ ${#rows[@]} -gt 0 ]]; then
  echo
  echo "Fake GigE camera (arv-fake-gv-camera-0.8, $address), Mono8 free run, ${seconds} s per run, $repeats interleaved rounds, storage $storage, $(nproc) cores"
  echo
  echo "| config | round | tool | frames | frames / s | steady fps | MB/s (pixels, steady) | wall s | frames lost | damaged buffers | CPU % of a core |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|"
  printf '%s\n' "${rows[@]}"
  echo
  echo "Steady fps, recorder / arv-camera-test of the same round: median (all rounds)"
  echo
  awk '$3 != "?" && $4 != "?" { k = $1 " " $2; r[k] = r[k] " " sprintf("%.3f", $4 / $3) }
       END { for (k in r) print k, r[k] }' "$pairs" | sort | while read -r c where list; do
    echo "- $c, $where: $(tr ' ' '\n' <<<"$list" | grep . | median) ($list)"
  done
fi

# (a) Writer throughput against the raw disk rate, same block sizes, same run.
if [[ $writer -eq 1 ]]; then
  bench="$(dirname "$cli")/bench_capture_writer"
  [[ -x "$bench" ]] || { echo "capture_bench.sh: $bench missing (build it)" >&2; exit 2; }
  echo
  echo "Writer throughput to $(df --output=source,fstype "$out" | tail -1 | tr -s ' '), 1024x1024 Mono8, medians of $repeats, MB/s = 1e6 bytes"
  echo
  echo "| block (frames x 1 MiB) | RecordingWriter raw | dd oflag=direct | raw / direct | dd buffered + fdatasync | RecordingWriter tiff (LZW) |"
  echo "|---|---|---|---|---|---|"
  for group in 32 4; do
    n=$(( group >= 32 ? 1024 : 512 ))
    raw=(); direct=(); buffered=(); tiff=()
    for ((i = 0; i < repeats; ++i)); do
      rm -rf "$out/wb"
      raw+=("$("$bench" --dir "$out/wb" --frames "$n" --group "$group" | sed -E 's/.* ([0-9.]+) MB\/s.*/\1/')")
      rm -rf "$out/wb"
      direct+=("$(dd if=/dev/zero of="$out/dd.bin" bs=$((group))M count=$(( n / group )) oflag=direct conv=fdatasync 2>&1 | awk '/copied/ { printf "%.1f", $1 / $(NF-3) / 1e6 }')")
      rm -f "$out/dd.bin"
      buffered+=("$(dd if=/dev/zero of="$out/dd.bin" bs=$((group))M count=$(( n / group )) conv=fdatasync 2>&1 | awk '/copied/ { printf "%.1f", $1 / $(NF-3) / 1e6 }')")
      rm -f "$out/dd.bin"
      tiff+=("$("$bench" --dir "$out/wb" --frames 128 --group "$group" --storage tiff | sed -E 's/.* ([0-9.]+) MB\/s.*/\1/')")
      rm -rf "$out/wb"
    done
    r=$(printf '%s\n' "${raw[@]}" | median); d=$(printf '%s\n' "${direct[@]}" | median)
    echo "| $group | $r (${raw[*]}) | $d (${direct[*]}) | $(awk -v r="$r" -v d="$d" 'BEGIN { printf "%.0f %%", 100 * r / d }') | $(printf '%s\n' "${buffered[@]}" | median) | $(printf '%s\n' "${tiff[@]}" | median) |"
  done
fi

# (b) Grouping accuracy: two free-running fakes, timestamp spread within groups.
if [[ $grouping -eq 1 ]]; then
  need_address "$address2"
  echo
  echo "Grouping: two free-running fakes ($address, $address2), 256x256 Mono8, ${seconds} s; groups matched on host timestamps, spread measured on the timestamps index.csv holds$([[ $stop_ms -gt 0 ]] && echo "; each fake stopped for $stop_ms ms in turn")"
  echo
  echo "| rate | index timestamps | groups complete | incomplete | spread median ms | spread max ms | groups over half a period | regroups | frames off schedule | period ms |"
  echo "|---|---|---|---|---|---|---|---|---|---|"
  for fps in 50 100; do
  for ts in host device; do
    "$(command -v arv-fake-gv-camera-0.8)" -i "$address" -s TFG1 >"$work/fake.log" 2>&1 &
    fake_pid=$!
    "$(command -v arv-fake-gv-camera-0.8)" -i "$address2" -s TFG2 >"$work/fake2.log" 2>&1 &
    fake2_pid=$!
    sleep 2
    cat >"$work/two.yaml" <<YAML
recording:
  trigger: free_run
  seconds: $seconds
  timestamps: $ts
cameras:
  - {id: "$address", name: a, pixel_format: Mono8, width: 256, height: 256, frame_rate_hz: $fps}
  - {id: "$address2", name: b, pixel_format: Mono8, width: 256, height: 256, frame_rate_hz: $fps}
YAML
    rm -rf "$out/two"
    "$cli" capture record --config "$work/two.yaml" --out "$out/two" >"$work/two.log" 2>&1 &
    rec_pid=$!
    if [[ $stop_ms -gt 0 ]]; then
      # Planted stalls: each fake stopped for --stop-ms in turn (it then goes on on its grid,
      # later, without a gap in its frame ids).
      for p in "$fake_pid" "$fake2_pid"; do
        sleep 2; kill -STOP "$p"; sleep "$(awk -v m="$stop_ms" 'BEGIN { print m / 1000 }')"; kill -CONT "$p"
      done
    fi
    wait "$rec_pid" || true
    regroups=$(grep -a 'regroup' "$work/two.log" | sed -nE 's/.* ([0-9]+) regroups.*/\1/p' | paste -sd+ | bc 2>/dev/null || echo "?")
    info=$("$cli" -q capture info "$out/two" 2>&1 || true)
    groups=$(sed -nE 's/.*groups: ([0-9]+) complete, ([0-9]+) incomplete.*median ([0-9.]+) ms, max ([0-9.]+) ms, ([0-9]+) over.*/\1 | \2 | \3 | \4 | \5/p' <<<"$info")
    # Frames whose time did not confirm their group (flag 8; their groups count as incomplete).
    off=$(sed -nE 's/.* ([0-9]+) off-schedule.*/\1/p' <<<"$info" | paste -sd+ | bc 2>/dev/null || true)
    echo "| $fps Hz | $ts | ${groups:-failed: $(tail -1 "$work/two.log")} | ${regroups:-0} | ${off:-?} | $(awk -v f="$fps" 'BEGIN { printf "%.1f", 1000 / f }') |"
    kill "$fake_pid" "$fake2_pid" 2>/dev/null; wait "$fake_pid" "$fake2_pid" 2>/dev/null || true
    fake_pid=""; fake2_pid=""
    rm -rf "$out/two"
  done
  done
fi
