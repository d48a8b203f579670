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
printf '%-58s %8s %8s %9s %9s %14s\n' log armed_s reports accuracy variable healthy_alarms
for log in "$DIR"/*; do
  case "$log" in *.tlog|*.bin|*.log) ;; *) continue ;; esac
  name=$(basename "$log")
  if ! "$BIN" diagnose "$log" --model "$MODEL" --json "$OUT/$name.diagnose.json" > "$OUT/$name.diagnose.txt" 2>&1; then
    printf '%-58s refused: %s\n' "$name" "$(tail -1 "$OUT/$name.diagnose.txt" | sed 's/.*: \([a-z0-9, ]*: \)/\1/' | cut -c1-100)"
    continue
  fi
  reports=$(grep -oE '[0-9]+ fault report' "$OUT/$name.diagnose.txt" | grep -oE '^[0-9]+')
  armed=$("$BIN" inspect "$log" | grep -oE '^arming: +[0-9]+' | grep -oE '[0-9]+$')
  "$BIN" eval "$MODEL" --flights 0 --log "$log" --faults-per-flight 20 --fault-seed 30000 \
    --json "$OUT/$name.eval.json" > "$OUT/$name.eval.txt" 2>&1
  if grep -q '^accuracy [0-9.]* over 0 windows' "$OUT/$name.eval.txt"; then
    printf '%-58s %8s %8s  no window of 100 valid ticks to evaluate\n' "$name" "$(awk "BEGIN{print ${armed:-0}/10}")" "${reports:-?}"
    continue
  fi
  acc=$(grep -m1 -oE '^accuracy [0-9.]+' "$OUT/$name.eval.txt" | grep -oE '[0-9.]+$')
  var=$(grep -m1 -oE '^faulty-variable accuracy [0-9.]+' "$OUT/$name.eval.txt" | grep -oE '[0-9.]+$')
  alarms=$(grep -m1 -oE 'healthy windows alarmed above threshold: [0-9]+' "$OUT/$name.eval.txt" | grep -oE '[0-9]+$')
  healthy=$(awk '/^  *healthy +[0-9]+ +[0-9.]+ +[0-9.]+ +[0-9.]+$/ {print $2; exit}' "$OUT/$name.eval.txt")
  printf '%-58s %8s %8s %9s %9s %14s\n' "$name" "$(awk "BEGIN{print ${armed:-0}/10}")" "${reports:-?}" "${acc:-?}" "${var:-?}" "${alarms:-?} of ${healthy:-?}"
done
