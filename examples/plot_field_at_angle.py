#!/usr/bin/env python3
"""Plot the pressure (or film, or deflection) field of one side at one crank angle.

    .venv/bin/python examples/plot_field_at_angle.py BAG [--side major] [--field pressure]
                                                      [--deg 0] [--out field.png]

The fields are sensor_msgs/Image 32FC1, one pixel per mesh node: rows = axial index i (nx,
from the skirt bottom up), columns = circumferential index j (ny, centred on the thrust
axis); header.stamp = simulated time, header.frame_id = side.  The grid message
/lubrication/<side>/grid (std_msgs/String, JSON) describes them: "grid" is the solver mesh
(nx, ny, dx_m, dy_m), "image" the published image (height, width, row_spacing_m,
col_spacing_m, x0_m, y0_m; images may be decimated in space).  The crank angle of each step comes from /piston/state (its time_s gives
the stamp of that step's images).
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from pistontribo_ros.layouts import sim_time_ns  # noqa: E402  header stamp of a core time_s

SCALE = {"pressure": (1e-6, "pressure [MPa]"), "film": (1e6, "film thickness [um]"),
         "deflection": (1e6, "deflection [um]")}


def image_to_array(msg):
    """32FC1 Image -> float64 array (height, width)."""
    dtype = np.dtype("<f4" if not msg.is_bigendian else ">f4")
    rows = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, msg.step)
    return rows[:, : 4 * msg.width].copy().view(dtype).reshape(msg.height, msg.width).astype(float)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bag")
    ap.add_argument("--side", default="major", choices=("major", "minor"))
    ap.add_argument("--field", default="pressure", choices=tuple(SCALE))
    ap.add_argument("--deg", type=float, default=0.0, help="crank angle, deg from firing TDC")
    ap.add_argument("--out", default="field.png")
    a = ap.parse_args()

    image_topic = f"/lubrication/{a.side}/{a.field}"
    grid_topic = f"/lubrication/{a.side}/grid"
    with AnyReader([Path(a.bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        # 1) crank angle of every converged step, keyed by the header stamp its images carry
        #    (simulated time: layouts.SIM_TIME_ORIGIN_S + time_s)
        angle_at = {}
        grid = {}
        conns = [c for c in reader.connections if c.topic in ("/piston/state", grid_topic)]
        for conn, _t_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == grid_topic:
                grid = json.loads(msg.data)
            else:
                rec = dict(zip(msg.layout.dim[0].label.split(","), msg.data))
                angle_at[sim_time_ns(rec["time_s"])] = np.degrees(rec["crank_angle_rad"])
        # 2) the step closest to the wanted angle, then its image
        t_want = min(angle_at, key=lambda t: abs(angle_at[t] - a.deg))
        field, t_best = None, None
        conns = [c for c in reader.connections if c.topic == image_topic]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if t_best is None or abs(t - t_want) < abs(t_best - t_want):
                field, t_best = image_to_array(msg), t
    if field is None:
        raise SystemExit(f"{a.bag}: no {image_topic} images")

    nx, ny = field.shape
    img = grid.get("image", {})  # the published image: node spacing after decimation (stride)
    x_mm = (img.get("x0_m", 0.0) + img.get("row_spacing_m", 1e-3) * np.arange(nx)) * 1e3
    y_mm = (img.get("y0_m", 0.0) + img.get("col_spacing_m", 1e-3) * np.arange(ny)) * 1e3
    scale, label = SCALE[a.field]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw={"width_ratios": [3, 2]})
    m = ax1.pcolormesh(y_mm, x_mm, field * scale, shading="auto")
    fig.colorbar(m, ax=ax1, label=label)
    ax1.set_xlabel("circumferential position [mm]")
    ax1.set_ylabel("axial position from skirt bottom [mm]")
    ax2.plot(x_mm, field[:, ny // 2] * scale)  # central line: middle column (thrust axis)
    ax2.set_xlabel("axial position from skirt bottom [mm]")
    ax2.set_ylabel(label)
    ax2.grid(True, alpha=0.3)
    fig.suptitle(f"{a.field}, {a.side} side, {angle_at[t_want]:.1f} deg crank")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out} ({a.field} at {angle_at[t_want]:.1f} deg, {nx} x {ny} nodes)")


if __name__ == "__main__":
    main()
