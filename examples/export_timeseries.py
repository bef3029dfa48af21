#!/usr/bin/env python3
"""Export the converged time series of a bag to CSV: state + both sides' reactions per step.

    .venv/bin/python examples/export_timeseries.py BAG out.csv

One row per converged crank step.  Columns are the record field names (their unit is in the
name: _m, _N, _Pa, _rad ...), side fields prefixed with the side, plus crank_angle_deg.
The converged reaction of a step is the one with the highest iteration.
This reader also works on a bag cut off by a crash (pistontribo_ros.tools.bagio).
"""

import csv
import math
import sys

from pistontribo_ros.tools.bagio import iter_messages

STATE = "/piston/state"
REACTIONS = {"/lubrication/major/reaction": "major", "/lubrication/minor/reaction": "minor"}


def record(msg):
    return dict(zip(msg.layout.dim[0].label.split(","), msg.data))


def main(bag, out_csv):
    states, reactions = {}, {side: {} for side in REACTIONS.values()}
    for topic, _type, _t_ns, msg in iter_messages(bag, topics=[STATE, *REACTIONS]):
        rec = record(msg)
        step = int(rec["step"])
        if topic == STATE:
            states[step] = rec
        else:
            by_step = reactions[REACTIONS[topic]]
            if step not in by_step or rec["iteration"] >= by_step[step]["iteration"]:
                by_step[step] = rec  # keep the highest iteration
    rows = []
    for step in sorted(states):
        row = {"crank_angle_deg": math.degrees(states[step]["crank_angle_rad"]), **states[step]}
        for side, by_step in reactions.items():
            for key, value in by_step.get(step, {}).items():
                if key not in ("step", "iteration", "time_s", "crank_angle_rad"):
                    row[f"{side}_{key}"] = value
        rows.append(row)
    if not rows:
        raise SystemExit(f"{bag}: no {STATE} messages")
    names = list(dict.fromkeys(k for r in rows for k in r))
    with open(out_csv, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=names, restval="nan")
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {len(rows)} steps x {len(names)} columns to {out_csv}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2])
