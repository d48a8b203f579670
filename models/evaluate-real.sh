#!/usr/bin/env bash
# The shipped model on every real log in ../shared/data/real (issue 14's real
# rows). Per log:
#   - `diagnose LOG`: the daemon's decisions on the healthy flight as it is
#     (fault reports there are false alarms; disarmed stretches are idle);
#   - `eval --log LOG`: window accuracy with the paper's faults injected on
#     20 copies of the flight, and healthy windows alarmed.
# A log that cannot be imported is listed with its reason. Adding a log is
# dropping it in the folder: no line here changes.
#
#   models/evaluate-real.sh [MODEL] [OUT_DIR]   (defaults: models/stdgcn.safetensors, out/eval-real)
set -uo pipefail
cd "$(dirname "$0")/.."
MODEL=${1:-models/stdgcn.safetensors}
OUT=${2:-out/eval-real}
DIR=${REAL_DIR:-../shared/data/real}
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-1}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT"
. models/log-figures.sh
printf '%-58s %8s %8s %9s %9s %14s\n' log armed_s reports accuracy variable healthy_alarms
for log in "$DIR"/*; do
  case "$log" in *.tlog|*.bin|*.log) ;; *) continue ;; esac
  name=$(basename "$log")
  if ! log_figures "$BIN" "$MODEL" "$log" "$OUT/$name"; then
    printf '%-58s refused: %s\n' "$name" "$(tail -1 "$OUT/$name.diagnose.txt" | sed 's/.*: \([a-z0-9, ]*: \)/\1/' | cut -c1-100)"
    continue
  fi
  if grep -q '^accuracy [0-9.]* over 0 windows' "$OUT/$name.eval.txt"; then
    printf '%-58s %8s %8s  no window of 100 valid ticks to evaluate\n' "$name" "$armed_s" "${reports:-?}"
    continue
  fi
  printf '%-58s %8s %8s %9s %9s %14s\n' "$name" "$armed_s" "${reports:-?}" "${acc:-?}" "${var:-?}" "${alarms:-?} of ${healthy:-?}"
done
