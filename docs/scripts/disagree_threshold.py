#!/usr/bin/env python3
"""A detection threshold for disagreeing teachers, from the agreeing controls.

Reads the runs.csv of `host-sim experiment --panel disagree` (curves 0 and 1: two teachers of
the same norm, path-cost and mixed; curves 2 and 3: different norms, the same teachers) and,
for each teacher kind, takes as threshold the 95th percentile of the agreeing pairs' final
fits distance (so about 1 agreeing pair in 20 is taken for a disagreeing one). It prints how
many disagreeing pairs end above it and the episode after which each stayed above.

Usage: python3 docs/scripts/disagree_threshold.py DIR/runs.csv. Standard library only.
"""

import csv
import statistics
import sys

AGREE, DISAGREE = {"path-cost": 0, "mixed": 1}, {"path-cost": 2, "mixed": 3}


def main(path):
    runs = {}
    for r in csv.DictReader(open(path)):
        seed = runs.setdefault(int(r["curve"]), {}).setdefault(int(r["seed"]), [])
        seed.append((int(r["episode"]), float(r["fits_apart"])))
    for kind in AGREE:
        control = sorted(max(s)[1] for s in runs[AGREE[kind]].values())
        threshold = control[min(len(control) - 1, int(0.95 * len(control)))]
        false_alarms = sum(1 for x in control if x > threshold)
        since = []
        for episodes in runs[DISAGREE[kind]].values():
            episodes.sort()
            if episodes[-1][1] > threshold:
                below = [e for e, x in episodes if x <= threshold]
                since.append(max(below, default=0) + 1)
        n = len(runs[DISAGREE[kind]])
        print(f"{kind}: threshold {threshold:.3f} (agreeing pairs' finals: median "
              f"{statistics.median(control):.3f}, {false_alarms}/{len(control)} above); "
              f"disagreeing pairs above at the end: {len(since)}/{n}"
              + (f", since episode {statistics.median(since):g} in median, {max(since)} at the "
                 f"latest" if since else ""))


if __name__ == "__main__":
    main(sys.argv[1])
