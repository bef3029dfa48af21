#!/usr/bin/env python3
"""Write examples/foxglove_layout.json from pistontribo_ros.layouts (so the indices stay right).

    .venv/bin/python examples/make_foxglove_layout.py [OUT.json]

Foxglove: open the bag's .mcap file, then Layouts -> Import from file... -> this JSON.
Panels: pressure and film Image panels of both thrust sides (32FC1, colour-mapped), Plot
panels of the secondary motion (e_t, e_b, tilt from /piston/state), the reactions and the
minimum film per contact.  Plot paths index the Float64MultiArray records:
``/piston/state.data[i]`` with i = layouts.STATE_FIELDS.index(name).  The x axis is the
message time (= simulated time); the per-side reaction topics carry every (step, iteration)
record, /piston/state only the converged one of each step.
"""

import json
import sys
from pathlib import Path

from pistontribo_ros import layouts

OUT = Path(__file__).with_name("foxglove_layout.json")


def state_path(name):
    return f"{layouts.STATE}.data[{layouts.STATE_FIELDS.index(name)}]"


def reaction_path(side, name):
    return f"{layouts.side_topic(side, 'reaction')}.data[{layouts.REACTION_FIELDS.index(name)}]"


def series(path, label):
    return {"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label}


def plot(title, paths):
    return {"title": title, "paths": paths, "showXAxisLabels": True, "showYAxisLabels": True,
            "showLegend": True, "legendDisplay": "floating", "showPlotValuesInLegend": True,
            "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240}


def image(topic, lo, hi):
    return {"imageMode": {"imageTopic": topic, "colorMode": "colormap", "colorMap": "turbo",
                          "minValue": lo, "maxValue": hi, "rotation": 0,
                          "flipHorizontal": False, "flipVertical": True},
            "cameraState": {}, "followMode": "follow-pose", "scene": {}, "transforms": {},
            "topics": {}, "layers": {}, "publish": {"type": "point"}}


def build():
    cfg = {}
    for side in ("major", "minor"):
        # value ranges of the colour map: pressure 0..2 MPa, film 0..100 um (edit to taste)
        cfg[f"Image!{side}_pressure"] = image(layouts.side_topic(side, "pressure"), 0.0, 2.0e6)
        cfg[f"Image!{side}_film"] = image(layouts.side_topic(side, "film"), 0.0, 1.0e-4)
    cfg["Plot!motion"] = plot("Secondary motion: e_t, e_b [m] (+ major thrust side)",
                              [series(state_path("e_t_m"), "e_t_m"), series(state_path("e_b_m"), "e_b_m")])
    cfg["Plot!tilt"] = plot("Tilt beta [rad], crank angle [rad]",
                            [series(state_path("tilt_rad"), "tilt_rad"),
                             series(state_path("crank_angle_rad"), "crank_angle_rad")])
    cfg["Plot!reactions"] = plot("Reactions [N]", [
        series(state_path("side_force_N"), "side_force_N (dynamics)"),
        series(state_path("reaction_force_N"), "reaction_force_N (both sides)"),
        series(reaction_path("major", "force_z_N"), "major force_z_N"),
        series(reaction_path("minor", "force_z_N"), "minor force_z_N"),
        series(reaction_path("major", "load_N"), "major load_N"),
        series(reaction_path("minor", "load_N"), "minor load_N"),
    ])
    cfg["Plot!films"] = plot("Minimum film per contact [m]", [
        series(reaction_path(side, f"{c}_min_film_m"), f"{side} {c}_min_film_m")
        for side in ("major", "minor") for c in layouts.CONTACTS
    ])
    images = {"first": {"first": "Image!major_pressure", "second": "Image!major_film", "direction": "row"},
              "second": {"first": "Image!minor_pressure", "second": "Image!minor_film", "direction": "row"},
              "direction": "column"}
    plots = {"first": {"first": "Plot!motion", "second": "Plot!tilt", "direction": "column"},
             "second": {"first": "Plot!reactions", "second": "Plot!films", "direction": "column"},
             "direction": "row"}
    return {"configById": cfg, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0},
            "layout": {"first": images, "second": plots, "direction": "row", "splitPercentage": 45}}


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else OUT
    out.write_text(json.dumps(build(), indent=2) + "\n")
    print(f"wrote {out}")
