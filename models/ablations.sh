#!/usr/bin/env bash
# The paper's ablations (its Tables 8 and 9) on our simulated data:
# STDGCN, STDGCN-non-A (self-loops only) and STDGCN without the difference
# layer, on three datasets of different flights (manual, mission and mixed
# profiles), each evaluated on held-out flights (other seeds) of its own
# profile. Prints a Markdown table. PROTOCOL=onboard PADDING=valid run the
# same three under the onboard protocol; the README's onboard table used
# FLIGHTS=36 STRIDE=100 HEALTHY_STRIDE=100 FAULTS_PER_FLIGHT=8 TEST_FLIGHTS=6
# TEST_FAULTS_PER_FLIGHT=40 (here: training about 75 min with the three
# datasets in parallel, then about 18 min of evaluation).
#
#   models/ablations.sh [OUT_DIR]      (default out/ablations)
#
# Scale is set by the variables below; the defaults are what the README's
# table was measured with.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/ablations}
FLIGHTS=${FLIGHTS:-6}          # training flights per dataset
TEST_FLIGHTS=${TEST_FLIGHTS:-3} # held-out flights per dataset
# Onboard: faulted copies per held-out flight (empty: eval's default, 10).
TEST_FAULTS_PER_FLIGHT=${TEST_FAULTS_PER_FLIGHT:-}
DURATION=${DURATION:-120}
EPOCHS=${EPOCHS:-6}
PROTOCOL=${PROTOCOL:-paper}
PADDING=${PADDING:-same}
# Optional window cutting for training (empty: the protocol's defaults), e.g.
# STRIDE=100 HEALTHY_STRIDE=100 FAULTS_PER_FLIGHT=8 as the shipped model uses.
test_cut=()
[ -n "$TEST_FAULTS_PER_FLIGHT" ] && test_cut+=(--faults-per-flight "$TEST_FAULTS_PER_FLIGHT")
cut=()
[ -n "${STRIDE:-}" ] && cut+=(--stride "$STRIDE")
[ -n "${HEALTHY_STRIDE:-}" ] && cut+=(--healthy-stride "$HEALTHY_STRIDE")
[ -n "${FAULTS_PER_FLIGHT:-}" ] && cut+=(--faults-per-flight "$FAULTS_PER_FLIGHT")
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-1}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT"

variants=("stdgcn:" "non-a:--no-graph" "no-diff:--no-difference")
# DATASETS="manual:1000" runs one dataset (e.g. several in parallel).
read -r -a datasets <<< "${DATASETS:-manual:1000 mission:2000 mixed:3000}"

row() { # eval json -> accuracy in %
  python3 -c 'import json,sys; m=json.load(open(sys.argv[1]))["models"][0]["metrics"]; print("%.2f" % (100 * m["accuracy"]))' "$1"
}

for d in "${datasets[@]}"; do
  profile=${d%%:*}; seed=${d##*:}
  for v in "${variants[@]}"; do
    name=${v%%:*}; flag=${v#*:}
    model="$OUT/$PROTOCOL-$profile-$name.safetensors"
    if [ ! -f "$model" ]; then
      # shellcheck disable=SC2086
      "$BIN" train --protocol "$PROTOCOL" --padding "$PADDING" $flag --profiles "$profile" \
        --flights "$FLIGHTS" --seed "$seed" --duration "$DURATION" "${cut[@]}" \
        --epochs "$EPOCHS" --patience 0 --quiet --out "$model" > "$OUT/$PROTOCOL-$profile-$name.train.txt"
    fi
    "$BIN" eval "$model" --protocol "$PROTOCOL" --profiles "$profile" \
      --flights "$TEST_FLIGHTS" --seed $((seed + 500)) --duration "$DURATION" "${test_cut[@]}" \
      --json "$OUT/$PROTOCOL-$profile-$name.eval.json" > "$OUT/$PROTOCOL-$profile-$name.eval.txt"
  done
done

echo "$PROTOCOL protocol, $PADDING padding"
echo "| dataset (held-out flights) | STDGCN | STDGCN-non-A | no difference layer |"
echo "|---|---|---|---|"
for d in "${datasets[@]}"; do
  profile=${d%%:*}
  printf "| %s |" "$profile"
  for v in "${variants[@]}"; do
    printf " %s %% |" "$(row "$OUT/$PROTOCOL-$profile-${v%%:*}.eval.json")"
  done
  echo
done
