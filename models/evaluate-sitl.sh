#!/usr/bin/env bash
# A model against the real autopilot, ArduPilot Copter SITL (issue 17's
# rows). Flights are recorded with `uavdiag record` if absent (speed-up 5):
#   - held-out healthy flights, seeds 17..32 (stage 9 trained on 1..16):
#       `diagnose`: fault reports on a healthy flight are false alarms;
#       `eval --log`: window accuracy with the paper's faults injected;
#   - one flight per SIM_ fault on IMU1 (seeds 101.., 100 s airborne, the
#     fault from 40 s to 80 s after take-off): `diagnose --recorded-faults`
#     scores the daemon's reports against it, beside ArduPilot's own
#     STATUSTEXT.
#
#   models/evaluate-sitl.sh [MODEL] [OUT_DIR]   (defaults: models/stdgcn.safetensors, out/eval-sitl)
# SITL_DIR holds the recordings (default OUT_DIR/flights), AUTOPILOT the binary.
set -uo pipefail
cd "$(dirname "$0")/.."
MODEL=${1:-models/stdgcn.safetensors}
OUT=${2:-out/eval-sitl}
SITL=${SITL_DIR:-$OUT/flights}
AUTOPILOT=${AUTOPILOT:-../shared/sitl/arducopter}
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-1}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT" "$SITL"
. models/log-figures.sh
FAULTS=(SIM_GYR1_BIAS_X=0.2 SIM_GYR1_BIAS_Y=0.2 SIM_GYR1_BIAS_Z=0.2
        SIM_ACC1_BIAS_X=1 SIM_ACC1_BIAS_Y=1 SIM_ACC1_BIAS_Z=1
        SIM_GYR1_SCALE_X=0.3 SIM_GYR1_SCALE_Y=0.3 SIM_GYR1_SCALE_Z=0.3
        SIM_GYR_FAIL_MSK=1 SIM_ACC_FAIL_MSK=1)

record() { # seed, duration, extra args
  local s=$1 d=$2; shift 2
  [ -f "$SITL/sitl-$s.json" ] || "$BIN" record --autopilot "$AUTOPILOT" --seed "$s" \
    --duration "$d" --out "$SITL/sitl-$s.tlog" "$@" > /dev/null 2>> "$OUT/record.log"
}
for s in $(seq 17 32); do record "$s" 180; done
for i in "${!FAULTS[@]}"; do record $((101 + i)) 100 --fault "${FAULTS[$i]}@40+40"; done

echo "## held-out healthy SITL flights (seeds 17..32)"
printf '%-14s %8s %8s %9s %9s %14s\n' flight armed_s reports accuracy variable healthy_alarms
for s in $(seq 17 32); do
  log_figures "$BIN" "$MODEL" "$SITL/sitl-$s.tlog" "$OUT/sitl-$s"
  printf '%-14s %8s %8s %9s %9s %14s\n' "sitl-$s" "$armed_s" "${reports:-?}" "${acc:-?}" "${var:-?}" "${alarms:-?} of ${healthy:-?}"
done | tee "$OUT/healthy-table.txt"
echo "fault reports on the 16 healthy flights: $(awk '{s += $3} END {print s + 0}' "$OUT/healthy-table.txt")"
awk '/^sitl-/ && NF == 8 {n++; a += $4; v += $5; al += $6; h += $8}
     END {if (n) printf "mean window accuracy %.4f, faulty variable %.4f, healthy windows alarmed %d of %d\n", a/n, v/n, al, h}' \
  "$OUT/healthy-table.txt"

echo
echo "## SIM_ faults on IMU1 (one flight each, 40 s after take-off, for 40 s)"
for i in "${!FAULTS[@]}"; do
  s=$((101 + i))
  "$BIN" diagnose "$SITL/sitl-$s.tlog" --model "$MODEL" --recorded-faults \
    > "$OUT/sitl-$s.diagnose.txt" 2>&1
  grep -E '^(false alarms|fault )' "$OUT/sitl-$s.diagnose.txt" | sed "s/^/sitl-$s: /"
done
right=$(cat "$OUT"/sitl-1[01][0-9].diagnose.txt | grep -c 'right class and variable after')
var=$(cat "$OUT"/sitl-1[01][0-9].diagnose.txt | grep '^fault ' | grep -c 'right variable after')
fa=$(cat "$OUT"/sitl-1[01][0-9].diagnose.txt | grep -oE '^false alarms: [0-9]+' | awk '{s+=$3} END {print s+0}')
echo "SIM_ faults: ${#FAULTS[@]}; right class and variable: $right; right variable: $var; false alarms on these flights: $fa"
