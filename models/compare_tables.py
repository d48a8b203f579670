#!/usr/bin/env python3
"""The tables of models/compare.sh from the evaluations in OUT_DIR.

  python3 models/compare_tables.py OUT_DIR "ARCHS" "SEEDS" "DATASETS"

A cell (dataset, training seed) not evaluated yet is left out and the
number of seeds behind every column is printed, so a run that did not
finish still gives honest, labelled tables.
"""
import os
import json, statistics, sys
out, archs, seeds, datasets = sys.argv[1], sys.argv[2].split(), sys.argv[3].split(), sys.argv[4].split()
profiles = [d.split(":")[0] for d in datasets]
# The paper's Tables 5-7 (F1, recall) for its datasets 1-3, in our order
# manual, mission, mixed (the ablations' mapping). Figure 14's accuracies
# exist only as a chart; its text quotes STDGCN 92.97 % on dataset 3 and
# the best of GRU 83.52 %, LSTM 80.22 %, CNN 70.77 %, LeNet 72.75 %, which
# do not square with the tables' F1 of 0.97-0.99 for the same models.
paper = {
    "stdgcn": [(0.9921, 0.9946), (0.9933, 0.9929), (0.9961, 0.9952)],
    "dnn": [(0.9534, 0.9513), (0.9536, 0.9509), (0.9940, 0.9531)],
    "rnn": [(0.9249, 0.9179), (0.9246, 0.9170), (0.9251, 0.9187)],
    "gru": [(0.9889, 0.9818), (0.9913, 0.9901), (0.9891, 0.9918)],
    "lstm": [(0.9867, 0.9839), (0.9871, 0.9842), (0.9869, 0.9831)],
    "cnn": [(0.9871, 0.9825), (0.9656, 0.9705), (0.9789, 0.9766)],
    "lenet": [(0.9788, 0.9831), (0.9781, 0.9652), (0.9815, 0.9855)],
}

def ms(xs, pct=True):
    k = 100 if pct else 1
    if len(xs) == 1:
        return f"{k * xs[0]:.1f}" if pct else f"{xs[0]:.3f}"
    m, s = statistics.mean(xs), statistics.stdev(xs)
    return f"{k * m:.1f} ± {k * s:.1f}" if pct else f"{m:.3f} ± {s:.3f}"

def models(path):
    r = json.load(open(path))
    return {m["arch"]: m for m in r["models"]}, r.get("baseline")

def done(name):
    """The training seeds whose evaluation `name` (with {s}) is written."""
    return [s for s in seeds if os.path.exists(f"{out}/{name.format(s=s)}.eval.json")]

paper_seeds = {p: done(f"paper-{p}-s{{s}}") for p in profiles}
profiles = [p for p in profiles if paper_seeds[p]]
print("### Paper protocol (mean ± s.d. over training seeds)\n")
if not profiles:
    print("No cell evaluated yet.")
print("| model | " + " | ".join(f"{p} ({len(paper_seeds[p])} seed{'s' if len(paper_seeds[p]) != 1 else ''}): accuracy / macro F1 / macro recall (paper F1 / recall)" for p in profiles) + " | params | M MACs |")
print("|---|" + "---|" * len(profiles) + "---|---|")
for a in archs if profiles else []:
    cells, cost = [], None
    for p in profiles:
        i = ["manual", "mission", "mixed"].index(p) if p in ("manual", "mission", "mixed") else 3
        runs = [models(f"{out}/paper-{p}-s{s}.eval.json")[0][a] for s in paper_seeds[p]]
        cost = runs[0]
        acc = [r["metrics"]["accuracy"] for r in runs]
        f1 = [r["metrics"]["macro_f1"] for r in runs]
        rec = [r["metrics"]["macro_recall"] for r in runs]
        pf = paper[a][i] if i < 3 else None
        ref = f" ({pf[0]:.3f} / {pf[1]:.3f})" if pf else ""
        cells.append(f"{ms(acc)} % / {ms(f1, False)} / {ms(rec, False)}{ref}")
    print(f"| {a} | " + " | ".join(cells) + f" | {cost['parameters']:,} | {cost['multiply_adds'] / 1e6:.1f} |")

onboard_seeds = done("onboard-s{s}")
print(f"\n### Onboard protocol ({len(onboard_seeds)} training seeds per cell: mean ± s.d.)\n")
if not onboard_seeds:
    print("No cell evaluated yet.")
    sys.exit(0)
print("| model | accuracy | macro F1 | faulty variable | healthy alarms | CPU ms/window | train s |")
print("|---|---|---|---|---|---|---|")
runs = [models(f"{out}/onboard-s{s}.eval.json") for s in onboard_seeds]
for a in archs:
    rs = [r[0][a] for r in runs]
    var = "-" if not rs[0]["variable_head"] else ms([r["metrics"]["faulty_variable_accuracy"] for r in rs]) + " %"
    alarms = ms([float(r["metrics"]["healthy_alarms"]) for r in rs], False)
    cpu = ms([r["cpu_ms_per_window"] for r in rs], False)
    tr = [r["train_seconds"] for r in rs if r["train_seconds"] is not None]
    print(f"| {a} | {ms([r['metrics']['accuracy'] for r in rs])} % | {ms([r['metrics']['macro_f1'] for r in rs], False)} | {var} | {alarms} | {cpu} | {ms(tr, False) if tr else '-'} |")
bs = [r[1] for r in runs if r[1]]
if bs:
    var = ms([b["metrics"]["faulty_variable_accuracy"] for b in bs]) + " %"
    print(f"| feature baseline (GBT, deterministic: fitted once) | {ms([b['metrics']['accuracy'] for b in bs])} % | {ms([b['metrics']['macro_f1'] for b in bs], False)} | {var} | {ms([float(b['metrics']['healthy_alarms']) for b in bs], False)} | {ms([b['cpu_ms_per_window'] for b in bs], False)} | {ms([b['fit_seconds'] for b in bs], False)} (fit) |")