# Sourced by models/evaluate-real.sh and models/evaluate-sitl.sh: the figures
# of one log, as both tables print them.
#   log_figures BIN MODEL LOG OUT_PREFIX  →  sets reports, armed_s, acc, var, alarms, healthy
# `diagnose LOG`: fault reports on the flight as it is (false alarms on a
# healthy flight); `eval --log LOG`: window accuracy with the paper's faults
# injected on 20 copies, and healthy windows alarmed.
log_figures() {
  local bin=$1 model=$2 log=$3 out=$4 armed
  "$bin" diagnose "$log" --model "$model" --json "$out.diagnose.json" > "$out.diagnose.txt" 2>&1 || return 1
  reports=$(grep -oE '[0-9]+ fault report' "$out.diagnose.txt" | grep -oE '^[0-9]+')
  armed=$("$bin" inspect "$log" | grep -oE '^arming: +[0-9]+' | grep -oE '[0-9]+$')
  armed_s=$(awk "BEGIN{print ${armed:-0}/10}")
  "$bin" eval "$model" --flights 0 --log "$log" --faults-per-flight 20 --fault-seed 30000 \
    --json "$out.eval.json" > "$out.eval.txt" 2>&1
  acc=$(grep -m1 -oE '^accuracy [0-9.]+' "$out.eval.txt" | grep -oE '[0-9.]+$')
  var=$(grep -m1 -oE '^faulty-variable accuracy [0-9.]+' "$out.eval.txt" | grep -oE '[0-9.]+$')
  alarms=$(grep -m1 -oE 'healthy windows alarmed above threshold: [0-9]+' "$out.eval.txt" | grep -oE '[0-9]+$')
  healthy=$(awk '/^  *healthy +[0-9]+ +[0-9.]+ +[0-9.]+ +[0-9.]+$/ {print $2; exit}' "$out.eval.txt")
}
