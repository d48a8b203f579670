#!/usr/bin/env bash
# The paper's comparison (its section 5: Figure 14, Tables 5–7) on our
# simulated data: STDGCN beside DNN, RNN, GRU, LSTM, CNN and LeNet, every
# model trained the same way (`train --arch`, cross-entropy, Adam, lr 1e-3,
# batch 32) and every set of models evaluated on the same windows by one
# `uavdiag eval A B C …`. Each cell is trained with SEEDS (at least 3) and
# reported as mean ± standard deviation over them.
#
# Two tables (Markdown, on stdout; everything else in OUT_DIR):
# 1. paper protocol, one dataset per profile (manual, mission, mixed: the
#    ablations' datasets), held-out flights of the profile; the paper's own
#    F1 and recall (its Tables 5–7, datasets 1–3) beside ours;
# 2. onboard protocol (one variable faulted, valid padding for the STDGCN),
#    held-out seeds, the feature baseline (boosted trees) as one more row.
#
#   models/compare.sh [OUT_DIR]      (default out/compare)
#
# Resumable: a cell (one dataset and training seed) whose .eval.json is in
# OUT_DIR is skipped. The evaluations of a run that did not finish are kept
# in models/compare-runs/ (copy them into OUT_DIR to go on from there).
#
# Scale is set by the variables below. The defaults are the documented
# scale (models/README.md says what it costs); TOY=1 is a smoke test of a
# few minutes (2 flights, 1 epoch, 2 seeds: too small to read anything
# from, and fewer seeds than the comparison needs).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/compare}
if [ "${TOY:-0}" = 1 ]; then
  : "${FLIGHTS:=2}" "${TEST_FLIGHTS:=1}" "${DURATION:=30}" "${EPOCHS:=1}" "${SEEDS:=0 1}"
  : "${ONBOARD_FLIGHTS:=2}" "${ONBOARD_TEST_FLIGHTS:=1}" "${BASELINE_FLIGHTS:=2}"
fi
FLIGHTS=${FLIGHTS:-6}             # paper protocol: training flights per dataset
TEST_FLIGHTS=${TEST_FLIGHTS:-3}   # paper protocol: held-out flights per dataset
DURATION=${DURATION:-120}
EPOCHS=${EPOCHS:-6}
SEEDS=${SEEDS:-0 1 2}
ARCHS=${ARCHS:-stdgcn dnn rnn gru lstm cnn lenet}
ONBOARD_FLIGHTS=${ONBOARD_FLIGHTS:-12}           # onboard: training flights (3 profiles)
ONBOARD_TEST_FLIGHTS=${ONBOARD_TEST_FLIGHTS:-6}  # onboard: held-out seeds
BASELINE_FLIGHTS=${BASELINE_FLIGHTS:-$ONBOARD_FLIGHTS}
# Onboard windows cut as for the shipped model's first runs.
ONBOARD_CUT=(--stride 100 --healthy-stride 100 --faults-per-flight 8)
read -r -a datasets <<< "${DATASETS:-manual:1000 mission:2000 mixed:3000}"
read -r -a archs <<< "$ARCHS"
read -r -a seeds <<< "$SEEDS"
export RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-1}
BIN=${BIN:-target/release/uavdiag}
[ -x "$BIN" ] || cargo build --release
mkdir -p "$OUT"

train() { # out, train args...
  local out=$1; shift
  if [ ! -f "$out" ]; then
    "$BIN" train "$@" --epochs "$EPOCHS" --patience 0 --quiet --out "$out" > "${out%.safetensors}.train.txt" 2>&1
  fi
}

padding() { # arch, protocol -> the STDGCN's padding flag (the others have none)
  [ "$1" = stdgcn ] || return 0
  if [ "$2" = paper ]; then echo "--padding same"; else echo "--padding valid"; fi
}

# 1. Paper protocol: per dataset and seed, the seven models on the same windows.
for d in "${datasets[@]}"; do
  profile=${d%%:*}; seed=${d##*:}
  for s in "${seeds[@]}"; do
    # A cell whose evaluation is written is done (the tables read only it):
    # a run cut off resumes at the next cell, even without its model files.
    if [ -f "$OUT/paper-$profile-s$s.eval.json" ]; then continue; fi
    files=()
    for a in "${archs[@]}"; do
      f="$OUT/paper-$profile-$a-s$s.safetensors"
      # shellcheck disable=SC2046
      train "$f" --arch "$a" $(padding "$a" paper) --protocol paper --profiles "$profile" \
        --flights "$FLIGHTS" --seed "$seed" --duration "$DURATION" --train-seed "$s"
      files+=("$f")
    done
    "$BIN" eval "${files[@]}" --protocol paper --profiles "$profile" --flights "$TEST_FLIGHTS" \
      --seed $((seed + 500)) --duration "$DURATION" --json "$OUT/paper-$profile-s$s.eval.json" \
      > "$OUT/paper-$profile-s$s.eval.txt"
    echo "paper protocol, $profile, seed $s: evaluated" >&2
  done
done

# 2. Onboard protocol: the three profiles, held-out seeds, the baseline beside.
for s in "${seeds[@]}"; do
  if [ -f "$OUT/onboard-s$s.eval.json" ]; then continue; fi
  files=()
  # The baseline trains on the networks' training flights (seeds 0..N) and is
  # deterministic: fitted once, beside the first seed's networks.
  baseline=()
  [ "$s" = "${seeds[0]}" ] && baseline=(--baseline --baseline-flights "$BASELINE_FLIGHTS" \
    --baseline-seed 0 --baseline-duration "$DURATION")
  for a in "${archs[@]}"; do
    f="$OUT/onboard-$a-s$s.safetensors"
    # shellcheck disable=SC2046
    train "$f" --arch "$a" $(padding "$a" onboard) --profiles manual,mission,mixed \
      --flights "$ONBOARD_FLIGHTS" --seed 0 --duration "$DURATION" "${ONBOARD_CUT[@]}" --train-seed "$s"
    files+=("$f")
  done
  "$BIN" eval "${files[@]}" --profiles manual,mission,mixed --flights "$ONBOARD_TEST_FLIGHTS" \
    --seed 10000 --duration "$DURATION" --fault-seed 10000 \
    "${baseline[@]}" \
    --json "$OUT/onboard-s$s.eval.json" > "$OUT/onboard-s$s.eval.txt"
  echo "onboard protocol, seed $s: evaluated" >&2
done

python3 models/compare_tables.py "$OUT" "$ARCHS" "$SEEDS" "${DATASETS:-manual:1000 mission:2000 mixed:3000}"
