#!/usr/bin/env python3
"""Share of ticks on which each variable equals its value at the tick
before exactly ("stuck"), over the flight CSVs that `uavdiag dataset -o DIR`
writes (real logs with `--flights 0 --log FILE`, simulated flights with
`--flights N --seed S --duration D --sim-domain fitted`).

A tick pair counts when both ticks are valid and some motor output is at
or above 1100 µs (armed, off the disarmed minimum). A stream slower than the
tick rate makes stuck ticks (the ticks between two observations lie on one
straight line, so the derived angular accelerations repeat), and so do a
repeated message, a value's resolution (DataFlash attitudes in 0.01°) and
motors at idle. `tests/sim_domain.rs` measures the same share in Rust
(`training::flight_stats::stuck_shares`, on valid pairs only).

Prints, per glob: the glob, the tick pairs counted, then per variable
`name:stuck%/zero%` (zero%: the share of those ticks where it is exactly 0).

usage: scripts/stuckfrac.py 'GLOB_OF_CSVS' [...]
"""

import csv
import glob
import sys


def load(path):
    with open(path) as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))
    return rows[0], [list(map(float, r)) for r in rows[1:]]


def main():
    for pattern in sys.argv[1:]:
        totals = None
        n = 0
        for path in sorted(glob.glob(pattern)):
            header, data = load(path)
            names = header[2:]
            if totals is None:
                totals = {k: [0, 0] for k in names}
            for a, b in zip(data, data[1:]):
                if a[1] != 1 or b[1] != 1:
                    continue
                if max(b[2:6]) < 1100:
                    continue
                n += 1
                for i, k in enumerate(names):
                    if b[2 + i] == a[2 + i]:
                        totals[k][0] += 1
                    if b[2 + i] == 0.0:
                        totals[k][1] += 1
        if totals is None:
            print(pattern, "no CSV")
            continue
        shares = " ".join(
            f"{k}:{s / max(n, 1) * 100:.1f}/{z / max(n, 1) * 100:.1f}" for k, (s, z) in totals.items()
        )
        print(pattern, n, shares)


if __name__ == "__main__":
    main()
