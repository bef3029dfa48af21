"""``pistontribo inspect`` on synthetic bags written in the recorder's exact layouts.

The bag is built here with rosbags' Writer (MCAP, rosbag2 version 9, Jazzy typestore, so every
channel carries its ros2msg schema).  Expected values are computed in this file straight from
the messages (read back with rosbags' AnyReader, not with inspect's reader).
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from pistontribo_ros import layouts
from pistontribo_ros.core.config import default_config_path, load_config
from pistontribo_ros.tools import inspect as ins
from _rostest import ros_env  # noqa: F401  (fixture: isolated ROS domain, localhost only)

rosbags = pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
SIDES = ("major", "minor")
NX, NY = 240, 40  # 38 kB per image: the bag spans several 1 MiB chunks (truncation test)
ANGLES_DEG = np.arange(-6.0, 18.0, 2.0)  # 12 steps, TDC at index 3
OMEGA = 18000 * 2 * math.pi / 60


def _stamp(time_s):
    ns = int(round((ins.SIM_TIME_ORIGIN_S + time_s) * 1e9))
    return ns, T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _record(fields, values):
    mad = T["std_msgs/msg/MultiArrayDimension"](label=layouts.label(fields), size=len(fields), stride=len(fields))
    return T["std_msgs/msg/Float64MultiArray"](
        layout=T["std_msgs/msg/MultiArrayLayout"](dim=[mad], data_offset=0),
        data=np.array([float(values[k]) for k in fields], dtype=np.float64))


def _image(arr, stamp, side):
    a = np.ascontiguousarray(arr, dtype="<f4")
    hdr = T["std_msgs/msg/Header"](stamp=stamp, frame_id=side)
    return T["sensor_msgs/msg/Image"](header=hdr, height=a.shape[0], width=a.shape[1], encoding="32FC1",
                                      is_bigendian=0, step=4 * a.shape[1],
                                      data=np.frombuffer(a.tobytes(), dtype=np.uint8))


def _string(obj):
    return T["std_msgs/msg/String"](data=obj if isinstance(obj, str) else json.dumps(obj))


def _state(step, it, th):
    t = th / OMEGA
    r = 0.02214
    x_dot = -r * OMEGA * (math.sin(th) + 0.5 * r / 0.105 * math.sin(2 * th))
    vals = {k: 0.0 for k in layouts.STATE_FIELDS}
    vals.update(step=step, iteration=it, time_s=t, crank_angle_rad=th, x_dot_m_s=x_dot,
                e_t_m=(5 + 3 * math.sin(th + 0.1 * it)) * 1e-6, e_b_m=(-4 + 2 * math.cos(th)) * 1e-6,
                gas_pressure_Pa=1e5 + 12e6 * math.exp(-((math.degrees(th) - 10.0) / 8.0) ** 2),
                side_force_N=800 * math.sin(th + 0.3), reaction_force_N=-700 * math.sin(th + 0.3),
                reaction_moment_Nm=0.5 * math.cos(th), friction_N=-20 * math.cos(th),
                converged=1.0 if it else 0.0)
    vals["tilt_rad"] = (vals["e_t_m"] - vals["e_b_m"]) / 0.033
    return vals


def _reaction(side, step, it, th, x_dot):
    sgn = 1.0 if side == "major" else -1.0
    k = 1.0 + 0.1 * it + (0.3 if side == "minor" else 0.0)
    d = math.degrees(th)
    vals = {f: 0.0 for f in layouts.REACTION_FIELDS}
    vals.update(step=step, iteration=it, time_s=th / OMEGA, crank_angle_rad=th, side_sign=sgn,
                force_z_N=-sgn * 500 * k * (1 + 0.1 * d), moment_Nm=0.3 * k * math.sin(th),
                friction_N=15 * k * math.cos(th), converged=1.0, iterations=3 + it)
    vals["skirt_min_film_m"] = (20 + 0.3 * (d - 4) ** 2 / k) * 1e-6
    vals["oil_ring_min_film_m"] = (1.5 + 0.02 * (d + 1) ** 2 * k) * 1e-6
    vals["compression_ring_min_film_m"] = (1.0 + 0.01 * (d - 9) ** 2 + 0.2 * it) * 1e-6
    vals["min_film_m"] = min(vals[f"{c}_min_film_m"] for c in layouts.CONTACTS)
    vals["skirt_peak_pressure_Pa"] = 1.2e6 * k * (1 + 0.05 * abs(d - 1))
    vals["oil_ring_peak_pressure_Pa"] = 1.0e6 * k
    vals["compression_ring_peak_pressure_Pa"] = 2e5 + 10e6 * math.exp(-((d - 10) / 8) ** 2) * k
    vals["skirt_share_load_N"] = abs(vals["force_z_N"])
    vals["skirt_load_N"] = abs(vals["force_z_N"])
    vals["oil_ring_load_N"] = 240.0 * k
    vals["compression_ring_load_N"] = 30 + 1500 * math.exp(-((d - 10) / 8) ** 2) * k
    vals["load_N"] = sum(vals[f"{c}_load_N"] for c in ("skirt_share", "oil_ring", "compression_ring"))
    vals["friction_power_W"] = abs(vals["friction_N"] * x_dot)
    return vals


def _fields(side, step, th):
    i = np.arange(NX)[:, None]
    j = np.arange(NY)[None, :]
    p = 1e6 * (1 + step) * np.exp(-((i - NX / 2) / 30.0) ** 2) * np.cos((j - NY / 2) / NY * 2.5) ** 2
    h = 20e-6 + 1e-7 * (i - NX / 3) ** 2 / 100 + 1e-6 * step + (0 if side == "major" else 3e-6)
    h = h + 0 * j
    return p, h, 1e-9 * p / 1e6


def _f64_field(arr, step, time_s):
    nx, ny = arr.shape
    D = T["std_msgs/msg/MultiArrayDimension"]
    dims = [D(label="x", size=nx, stride=nx * ny), D(label="y", size=ny, stride=ny),
            D(label=f"step={step};time_s={time_s!r}", size=1, stride=1)]
    return T["std_msgs/msg/Float64MultiArray"](layout=T["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0),
                                               data=np.ascontiguousarray(arr, dtype=np.float64).ravel())


def make_bag(path: Path, angles_deg=ANGLES_DEG, with_run_info=True, with_f64=False, last_step_failed=False,
             unconverged=()):
    """Synthetic rosbag2/MCAP bag in the recorder's layouts; returns the bag directory."""
    cfg_text = Path(default_config_path()).read_text()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}

        def conn(topic, typ):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=TS)
            return conns[topic]

        def put(topic, typ, msg, ns):
            w.write(conn(topic, typ), ns, TS.serialize_cdr(msg, typ))

        S, F64, IMG = "std_msgs/msg/String", "std_msgs/msg/Float64MultiArray", "sensor_msgs/msg/Image"
        t0 = math.radians(angles_deg[0]) / OMEGA
        ns0, _ = _stamp(t0)
        if with_run_info:
            put(layouts.RUN_INFO, S, _string({"params_file_text": cfg_text, "version": "0.1.0-test",
                                              "solver": {"mesh_nx": NX, "mesh_ny": NY}}), ns0)
        put(layouts.WARMUP, S, _string({"cycles": 3, "converged": True}), ns0)
        for side in SIDES:
            # the lubrication node's format: solver grid + published image description
            g = {"nx": NX, "ny": NY, "dx_m": 0.033 / (NX - 1), "dy_m": 0.149 / (NY - 1), "x0_m": 0.0,
                 "y0_m": -0.0745, "rows": "axial x", "cols": "circumferential y",
                 "fields": {"pressure": "Pa", "film": "m", "deflection": "m"},
                 "contacts_axial_range_m": {"skirt": [0.0, 0.022], "oil_ring": [0.0247, 0.0263],
                                            "compression_ring": [0.029, 0.030]}}
            grid = {"side": side, "frame_id": side, "grid": g,
                    "image": {"encoding": "32FC1", "height": NX, "width": NY, "row_spacing_m": g["dx_m"],
                              "col_spacing_m": g["dy_m"], "x0_m": 0.0, "y0_m": g["y0_m"]},
                    "decimation": {"every_n_steps": 1, "stride": 1}}
            put(layouts.side_topic(side, "grid"), S, _string(grid), ns0)
        for step, deg in enumerate(angles_deg):
            th = math.radians(deg)
            ns, stamp = _stamp(th / OMEGA)
            put(layouts.CLOCK, "rosgraph_msgs/msg/Clock", T["rosgraph_msgs/msg/Clock"](clock=stamp), ns)
            for it in range(3):
                st = _state(step, it, th)
                put(layouts.TRIAL_STATE, F64, _record(layouts.STATE_FIELDS, st), ns + it)
                for side in SIDES:
                    rec = _reaction(side, step, it, th, st["x_dot_m_s"])
                    if (side, step, it) in unconverged:  # a solve that stopped at the iteration cap
                        rec["converged"] = 0.0
                    put(layouts.side_topic(side, "reaction"), F64, _record(layouts.REACTION_FIELDS, rec), ns + it)
            final = _state(step, 2, th)
            if last_step_failed and step == len(angles_deg) - 1:
                final["converged"] = 0.0  # the dynamics node's last state of a step that failed (eq. 22)
            put(layouts.STATE, F64, _record(layouts.STATE_FIELDS, final), ns + 3)
            for side in SIDES:
                for leaf, arr in zip(layouts.FIELD_LEAVES, _fields(side, step, th)):
                    put(layouts.side_topic(side, leaf), IMG, _image(arr, stamp, side), ns + 4)
                    if with_f64:
                        put(layouts.side_topic(side, leaf + "_f64"), F64, _f64_field(arr, step, th / OMEGA), ns + 4)
    return path


# ----------------------------------------------------------------------------- expected values
def read_direct(bag):
    """Converged states and reactions straight from the messages (rosbags AnyReader)."""
    states, reacts, info = {}, {s: {} for s in SIDES}, {}
    with AnyReader([Path(bag)], default_typestore=TS) as r:
        for c, _ts, raw in r.messages():
            msg = r.deserialize(raw, c.msgtype)
            if c.topic == layouts.STATE:
                d = dict(zip(msg.layout.dim[0].label.split(","), msg.data))
                states[int(d["step"])] = d
            elif c.topic.endswith("/reaction"):
                d = dict(zip(msg.layout.dim[0].label.split(","), msg.data))
                side = c.topic.split("/")[2]
                prev = reacts[side].get(int(d["step"]))
                if prev is None or d["iteration"] > prev["iteration"]:
                    reacts[side][int(d["step"])] = d
            elif c.topic == layouts.RUN_INFO:
                info = json.loads(msg.data)
    return states, reacts, info


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return make_bag(tmp_path_factory.mktemp("bags") / "run1")


@pytest.fixture(scope="module")
def inspected(bag, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    return ins.inspect_bag(bag, out, log=lambda *_: None)


def _row(rows, side, contact):
    (r,) = [x for x in rows if x["side"] == side and x["contact"] == contact]
    return r


def test_table_values_equal_direct_computation(bag, inspected):
    assert len(inspected["run"].states) == len(ANGLES_DEG)
    check_rows_against_messages(bag, inspected["rows"], load_config(default_config_path()))


def test_a_failed_last_step_is_named_and_left_out(tmp_path):
    # A run that stops because a step did not converge (eq. 22) publishes that step's last state
    # with converged = 0.  inspect counted it as a converged step, and its last exchange (a trial
    # of the dynamics: at 120x12 from 0 deg, every solve at the iteration cap) entered the tables.
    p = make_bag(tmp_path / "failed", last_step_failed=True)
    run = ins.read_run(p)
    n = len(ANGLES_DEG)
    assert [int(r["step"]) for r in run.states] == list(range(n - 1))
    assert [int(r["step"]) for r in run.failed_states] == [n - 1]
    for side in SIDES:
        assert [int(r["step"]) for r in run.reactions[side]] == list(range(n - 1))
    head = "\n".join(ins.header_lines(run))
    assert f"converged steps: {n - 1} (" in head
    assert f"not converged: step {n - 1} ({ANGLES_DEG[-1]:.1f} deg) after 2 iterations" in head
    cols = ins.timeseries_columns(run)
    assert len(cols["step"]) == n - 1 and cols["crank_angle_deg"][-1] == pytest.approx(ANGLES_DEG[-2])


def test_side_solves_that_did_not_converge_are_named(tmp_path, bag):
    p = make_bag(tmp_path / "capped", unconverged=(("minor", 1, 0), ("minor", 2, 1)))
    run = ins.read_run(p)
    assert run.unconverged_solves == {"major": [], "minor": [(1, 0), (2, 1)]}
    head = "\n".join(ins.header_lines(run))
    assert ("minor side: 2 solve(s) did not converge (step 1 exchange 0, step 2 exchange 1); the dynamics "
            "iterated on with their reactions") in head
    assert "major side:" not in head
    assert "did not converge" not in "\n".join(ins.header_lines(ins.read_run(bag)))


def test_converged_reaction_is_the_highest_iteration(bag, inspected):
    for side in SIDES:
        recs = inspected["run"].reactions[side]
        assert [r["step"] for r in recs] == list(range(len(ANGLES_DEG)))
        assert all(r["iteration"] == 2 for r in recs)  # 3 iterations were recorded per step


def check_rows_against_messages(bag, rows, cfg):
    """Every table value recomputed here from the messages (AnyReader) and the config."""
    states, reacts, _info = read_direct(bag)
    v_d = math.pi / 4 * cfg.engine.cylinder_bore_m ** 2 * 2 * cfg.engine.crank_radius_m
    total_w = 0.0
    for side in SIDES:
        recs = [reacts[side][s] for s in sorted(reacts[side])]
        for c in layouts.CONTACTS:
            row = _row(rows, side, c)
            film = np.array([r[f"{c}_min_film_m"] for r in recs])
            i = int(np.argmin(film))
            assert row["min_film_m"] == pytest.approx(film[i], rel=1e-12)
            assert row["crank_angle_at_min_film_rad"] == pytest.approx(recs[i]["crank_angle_rad"])
            assert row["peak_pressure_Pa"] == pytest.approx(max(r[f"{c}_peak_pressure_Pa"] for r in recs))
            lkey = "skirt_share_load_N" if c == "skirt" else f"{c}_load_N"
            loads = np.array([r[lkey] for r in recs])
            assert row["peak_load_N"] == pytest.approx(loads.max())
            # regime groups at the peak-load step, written out independently
            k = int(np.argmax(loads))
            assert row["crank_angle_at_peak_load_rad"] == pytest.approx(recs[k]["crank_angle_rad"])
            u = abs(states[int(recs[k]["step"])]["x_dot_m_s"]) / 2
            if c == "skirt":
                R = cfg.skirt.barrel_radius_m
            else:
                ring = cfg.rings.oil_control if c == "oil_ring" else cfg.rings.compression
                R = (ring.width_m / 2) ** 2 / (2 * ring.crown_height_m)
            L = math.pi * cfg.engine.cylinder_bore_m / 2  # 180 deg arc per side
            w = loads[k] / L
            eta, E = cfg.lubricant.viscosity_Pa_s, cfg.elastic.reduced_modulus_Pa
            alpha = cfg.lubricant.roelands_z * (math.log(eta) + 9.67) * 5.1e-9
            if u < 0.01 or loads[k] <= 0:  # reversal or unloaded: not classified
                assert row["regime_at_peak_load"] == ""
                continue
            g_v = alpha * w ** 1.5 / (R * math.sqrt(eta * u))
            g_e = w / math.sqrt(E * eta * u * R)
            assert row["g_V_at_peak_load"] == pytest.approx(g_v, rel=1e-9)
            assert row["g_E_at_peak_load"] == pytest.approx(g_e, rel=1e-9)
            expect = ("V" if g_v > 5.07 else "I") + ("E" if g_e > 2.38 else "R")
            assert row["regime_at_peak_load"] == expect
        t = np.array([r["time_s"] for r in recs])
        p = np.abs([r["friction_power_W"] for r in recs])
        work = float(np.trapezoid(p, t))
        total_w += work
        row = _row(rows, side, "all")
        assert row["friction_work_J"] == pytest.approx(work, rel=1e-12)
        assert row["mean_friction_power_W"] == pytest.approx(work / (t[-1] - t[0]), rel=1e-12)
        assert row["fmep_Pa"] == pytest.approx(work / v_d, rel=1e-12)
    assert _row(rows, "both", "all")["fmep_Pa"] == pytest.approx(total_w / v_d, rel=1e-12)
    return states, reacts


def test_main_prints_table_and_exit_zero(bag, tmp_path, capsys):
    assert ins.main([str(bag), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    states, reacts, _ = read_direct(bag)
    recs = [reacts["major"][s] for s in sorted(reacts["major"])]
    film = min(r["skirt_min_film_m"] for r in recs)
    line = [x for x in out.splitlines() if x.startswith("major") and " skirt " in x][0]
    assert f"{film * 1e6:.3f}" in line
    assert f"{max(r['skirt_peak_pressure_Pa'] for r in recs) * 1e-6:.3f}" in line
    for words in ("oil-control ring", "compression ring", "FMEP [kPa]", "min film [um]", "regime"):
        assert words in out
    assert "truncated" not in out


EXPECTED_FILES = [
    "timeseries.csv", "summary.csv", "secondary_motion.png", "reactions.png", "min_film.png",
    "pressure_map_major_tdc.png", "pressure_map_minor_tdc.png", "pressure_map_major_max_combustion.png",
    "pressure_map_minor_max_combustion.png", "pressure_surface_major_tdc.png",
    "pressure_surface_major_max_combustion.png", "central_pressure_tdc.png", "central_film_tdc.png",
    "central_pressure_max_combustion.png", "central_film_max_combustion.png", "central_pressure_tdc.csv",
    "central_film_tdc.csv", "central_pressure_max_combustion.csv", "central_film_max_combustion.csv",
    "field_checks.csv",
]


def test_every_expected_file_written_and_non_empty(inspected):
    out = inspected["out"]
    for name in EXPECTED_FILES:
        f = out / name
        assert f.is_file(), name
        assert f.stat().st_size > 0, name
        if name.endswith(".png"):
            assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert {Path(f).name for f in inspected["files"]} == set(EXPECTED_FILES)


def test_timeseries_csv_has_units_and_message_values(bag, inspected):
    states, reacts, _ = read_direct(bag)
    with open(inspected["out"] / "timeseries.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    header = list(rows[0])
    for col in ("crank_angle_deg", "e_t_m", "e_b_m", "tilt_rad", "major_force_z_N", "minor_moment_Nm",
                "major_friction_N", "major_skirt_min_film_m", "minor_oil_ring_min_film_m",
                "major_compression_ring_min_film_m", "reaction_force_N", "reaction_moment_Nm"):
        assert col in header
    unitless = [h for h in header if h != "step" and not h.endswith(("_deg", "_m", "_rad", "_N", "_Nm", "_Pa", "_W", "_s", "_m_s"))]
    assert not unitless, unitless
    assert len(rows) == len(states)
    for row in rows:
        s = int(row["step"])
        assert float(row["crank_angle_deg"]) == pytest.approx(math.degrees(states[s]["crank_angle_rad"]))
        assert float(row["e_t_m"]) == states[s]["e_t_m"]
        assert float(row["tilt_rad"]) == states[s]["tilt_rad"]
        assert float(row["minor_compression_ring_min_film_m"]) == reacts["minor"][s]["compression_ring_min_film_m"]


def test_field_steps_and_central_lines(bag, inspected):
    run = inspected["run"]
    picks = ins.pick_field_steps(run)
    assert math.degrees(picks["tdc"]["crank_angle_rad"]) == pytest.approx(0.0)
    assert math.degrees(picks["max_combustion"]["crank_angle_rad"]) == pytest.approx(10.0)  # gas peak
    with open(inspected["out"] / "central_pressure_tdc.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == NX
    step = int(picks["tdc"]["step"])
    p, h, _ = _fields("major", step, 0.0)
    got = np.array([float(r["major_pressure_Pa"]) for r in rows])
    np.testing.assert_allclose(got, p[:, NY // 2].astype(np.float32), rtol=1e-6)
    assert float(rows[-1]["axial_position_m"]) == pytest.approx(0.033)


def test_field_checks_equal_direct_computation(inspected):
    cfg = load_config(default_config_path())
    checks = inspected["field_checks"]
    assert len(checks) == 2 * 2 * 3  # sides x (TDC, max combustion) x contacts
    x = np.linspace(0.0, 0.033, NX)
    ranges = {"skirt": (0.0, 0.022), "oil_ring": (0.0247, 0.0263), "compression_ring": (0.029, 0.030)}
    for r in checks:
        step = int(np.argmin(np.abs(ANGLES_DEG - r["crank_angle_deg"])))
        p, h, d = (a.astype(np.float32).astype(float) for a in _fields(r["side"], step, 0.0))
        lo, hi = ranges[r["contact"]]
        rows = (x >= lo - 1e-12) & (x <= hi + 1e-12)
        assert r["h_min_m"] == pytest.approx(h[rows].min(), rel=1e-12)
        assert r["deflection_max_m"] == pytest.approx(np.abs(d[rows]).max(), rel=1e-12)
        assert r["deflection_over_film"] == pytest.approx(np.abs(d[rows]).max() / h[rows].min(), rel=1e-12)
        pm = p[rows].max()
        eta = cfg.lubricant.viscosity_Pa_s
        ratio = math.exp((math.log(eta) + 9.67) * (-1 + (1 + 5.1e-9 * pm) ** cfg.lubricant.roelands_z))
        assert r["p_max_Pa"] == pytest.approx(pm, rel=1e-12)
        assert r["viscosity_ratio"] == pytest.approx(ratio, rel=1e-12)


def _truncate(src: Path, dst: Path, frac: float, keep_metadata: bool) -> Path:
    shutil.copytree(src, dst)
    (mc,) = dst.glob("*.mcap")
    data = mc.read_bytes()
    mc.write_bytes(data[: int(len(data) * frac)])
    if not keep_metadata:
        (dst / "metadata.yaml").unlink()
    return dst


@pytest.mark.parametrize("keep_metadata", [True, False])
def test_truncated_bag_is_read_as_far_as_it_goes(bag, tmp_path, keep_metadata, capsys):
    cut = _truncate(bag, tmp_path / "cut", 0.6, keep_metadata)
    with pytest.raises(Exception):  # a plain rosbags reader cannot open it ...
        with AnyReader([cut], default_typestore=TS) as r:
            list(r.messages())
    run = ins.read_run(cut)  # ... inspect can
    assert run.stats.get("truncated")
    states, reacts, _ = read_direct(bag)
    n = len(run.states)
    assert 0 < n < len(states)
    for s in run.states:
        assert s == pytest.approx(states[int(s["step"])])
    assert ins.main([str(cut), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "truncated" in out
    assert (tmp_path / "o" / "timeseries.csv").stat().st_size > 0


def test_bare_mcap_file_is_accepted(bag, tmp_path):
    (mc,) = Path(bag).glob("*.mcap")
    run = ins.read_run(mc)
    assert len(run.states) == len(ANGLES_DEG)


@pytest.mark.parametrize("kind", ["missing", "empty_dir", "text_file", "yaml_only"])
def test_not_a_bag_errors_clearly(tmp_path, kind, capsys):
    p = tmp_path / "thing"
    if kind == "empty_dir":
        p.mkdir()
    elif kind == "text_file":
        p.write_text("crank_angle_deg,pressure_Pa\n0,1e5\n")
    elif kind == "yaml_only":
        p.mkdir()
        (p / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    assert ins.main([str(p)]) == 2
    err = capsys.readouterr().err
    assert str(p) in err
    assert "error" in err
    reason = {"missing": "no such file", "empty_dir": "no .mcap", "text_file": "not an MCAP file",
              "yaml_only": "no .mcap"}[kind]
    assert reason in err


def test_bag_without_state_errors_clearly(tmp_path, capsys):
    p = tmp_path / "empty_run"
    with Writer(p, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(layouts.RUN_INFO, "std_msgs/msg/String", typestore=TS)
        w.write(c, 1, TS.serialize_cdr(_string({"version": "x"}), "std_msgs/msg/String"))
    assert ins.main([str(p)]) == 2
    assert "no converged state" in capsys.readouterr().err


def test_mcap_library_finds_ros2msg_schema_on_every_channel(bag):
    from mcap.reader import make_reader

    (mc,) = Path(bag).glob("*.mcap")
    with open(mc, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.channels
    topics = set()
    for ch in summary.channels.values():
        sc = summary.schemas[ch.schema_id]
        assert sc.encoding == "ros2msg", ch.topic
        assert sc.data, ch.topic
        assert ch.message_encoding == "cdr"
        topics.add(ch.topic)
    assert layouts.STATE in topics and layouts.side_topic("minor", "film") in topics
    with open(mc, "rb") as fh:
        n = sum(1 for _ in make_reader(fh).iter_messages())
    assert n > 0


def test_regime_classification_corners():
    assert ins.classify_regime(1.0, 1.0) == "IR"
    assert ins.classify_regime(10.0, 1.0) == "VR"
    assert ins.classify_regime(1.0, 10.0) == "IE"
    assert ins.classify_regime(100.0, 100.0) == "VE"
    assert ins.classify_regime(float("nan"), 1.0) == ""
    # the boundaries are where the limiting films meet (Hamrock's rectangular-conjunction forms)
    assert 1.66 * ins.G_V_PIEZO ** (2 / 3) == pytest.approx(4.9)
    assert 2.45 * ins.G_E_ELASTIC ** 0.8 == pytest.approx(4.9)
    assert ins.regime_groups(0.0, 1.0, 1.0, 1.0, 0.01, 1e-8, 1e11) != ins.regime_groups(1.0, 1.0, 1.0, 1.0, 0.01, 1e-8, 1e11)
    assert all(math.isnan(g) for g in ins.regime_groups(100.0, 0.0, 1.0, 1.0, 0.01, 1e-8, 1e11))


def test_displacement_volume_matches_paper():
    cfg = load_config(default_config_path())
    # pi/4 * (95.065 mm)^2 * 2 * 22.14 mm = 314.3 cm^3 per cylinder; the paper's 2.997 L / 10
    # cylinders is 299.7 cm^3 (5 % less: its bore and crank radius do not give its displacement)
    assert ins.displacement_volume_m3(cfg) == pytest.approx(3.14296e-4, rel=1e-5)
    assert ins.displacement_volume_m3(cfg) * 10 == pytest.approx(2.997e-3, rel=0.06)


def test_module_runs_with_python_m(bag, tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "pistontribo_ros.tools.inspect", str(bag), "--out", str(tmp_path / "m")],
                       capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1], timeout=300)
    assert r.returncode == 0, r.stderr
    assert "compression ring" in r.stdout


# ----------------------------------------------------------------------------- examples/
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run_example(args, cwd):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_examples_run_on_a_bag(bag, tmp_path):
    root = EXAMPLES.parent
    out = _run_example([EXAMPLES / "read_topic_numpy.py", bag], root)
    assert "/piston/state: 12 records" in out
    out = _run_example([EXAMPLES / "read_topic_numpy.py", bag, layouts.side_topic("major", "reaction")], root)
    assert "12 records" in out  # converged only: one per step
    png = tmp_path / "f.png"
    _run_example([EXAMPLES / "plot_field_at_angle.py", bag, "--deg", "10", "--field", "film", "--out", png], root)
    assert png.read_bytes()[:4] == b"\x89PNG"
    csv_path = tmp_path / "ts.csv"
    _run_example([EXAMPLES / "export_timeseries.py", bag, csv_path], root)
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    states, reacts, _ = read_direct(bag)
    assert len(rows) == len(states)
    assert float(rows[5]["minor_skirt_min_film_m"]) == reacts["minor"][5]["skirt_min_film_m"]


def test_foxglove_layout_is_current_and_indices_match_layouts(tmp_path):
    fresh = tmp_path / "layout.json"
    _run_example([EXAMPLES / "make_foxglove_layout.py", fresh], EXAMPLES.parent)
    shipped = json.loads((EXAMPLES / "foxglove_layout.json").read_text())
    assert json.loads(fresh.read_text()) == shipped, "regenerate examples/foxglove_layout.json"
    cfg = shipped["configById"]
    images = {c["imageMode"]["imageTopic"] for k, c in cfg.items() if k.startswith("Image!")}
    assert images == {layouts.side_topic(s, f) for s in SIDES for f in ("pressure", "film")}
    import re

    n = 0
    for key, c in cfg.items():
        if not key.startswith("Plot!"):
            continue
        for p in c["paths"]:
            topic, idx = re.fullmatch(r"(.+)\.data\[(\d+)\]", p["value"]).groups()
            fields = layouts.STATE_FIELDS if topic == layouts.STATE else layouts.REACTION_FIELDS
            assert topic == layouts.STATE or topic.endswith("/reaction")
            assert fields[int(idx)] in p["label"], (p["value"], p["label"])
            n += 1
    labels = " ".join(p["label"] for k, c in cfg.items() if k.startswith("Plot!") for p in c["paths"])
    for name in ("e_t_m", "e_b_m", "tilt_rad", "force_z_N", "skirt_min_film_m", "compression_ring_min_film_m"):
        assert name in labels
    # the layout tree references every panel exactly once
    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(shipped["layout"])) == sorted(cfg)
    assert n >= 12


def test_grid_axes_follow_the_image_decimation():
    g = {"nx": 9, "ny": 5, "dx_m": 0.001, "dy_m": 0.002, "x0_m": 0.0, "y0_m": -0.004,
         "contacts_axial_range_m": {"skirt": [0.0, 0.005], "oil_ring": None, "compression_ring": [0.007, 0.008]}}
    msg = {"grid": g, "image": {"height": 5, "width": 3, "row_spacing_m": 0.002, "col_spacing_m": 0.004,
                                "x0_m": 0.0, "y0_m": -0.004}}
    x, y = ins.grid_axes(msg, 5, 3)  # decimated image (stride 2)
    np.testing.assert_allclose(x, [0, 0.002, 0.004, 0.006, 0.008])
    np.testing.assert_allclose(y, [-0.004, 0.0, 0.004])
    x, y = ins.grid_axes(msg, 9, 5)  # full-precision array
    np.testing.assert_allclose(x[-1], 0.008)
    np.testing.assert_allclose(y, [-0.004, -0.002, 0.0, 0.002, 0.004])
    assert ins._orient(np.zeros((3, 5)), msg).shape == (5, 3)
    assert ins.contact_ranges(msg) == {"skirt": (0.0, 0.005), "compression_ring": (0.007, 0.008)}


def test_header_stamp_read_from_cdr_bytes_equals_decoded():
    _ns, stamp = _stamp(0.0123456789)
    msg = _image(np.ones((3, 2)), stamp, "major")
    data = TS.serialize_cdr(msg, "sensor_msgs/msg/Image")
    assert ins._cdr_header_stamp_ns(data) == stamp.sec * 10**9 + stamp.nanosec
    assert ins._cdr_header_stamp_ns(b"\x00\x05") is None


def test_full_precision_fields_are_preferred(tmp_path):
    bag = make_bag(tmp_path / "f64", angles_deg=np.array([-2.0, 0.0, 2.0, 10.0]), with_f64=True)
    res = ins.inspect_bag(bag, tmp_path / "o")
    with open(res["out"] / "central_pressure_tdc.csv", newline="") as fh:
        got = np.array([float(r["minor_pressure_Pa"]) for r in csv.DictReader(fh)])
    p, _h, _d = _fields("minor", 1, 0.0)
    np.testing.assert_array_equal(got, p[:, NY // 2])  # float64, not the 32FC1 image
    assert not np.array_equal(got, p[:, NY // 2].astype(np.float32).astype(float))


# ----------------------------------------------------------------------------- bags the suite recorded
# (nodes as processes over DDS + recorder_node, started by ``pistontribo run``)
def _config_of_bag(bag, tmp_path):
    _s, _r, info = read_direct(bag)
    f = tmp_path / "params_from_bag.yaml"
    f.write_text(info["params_file_text"])
    return load_config(f)


def _run_cli(tmp_path, env, *args, timeout):
    import subprocess
    import sys

    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "pistontribo_ros.cli", "run", "--output", str(out), "--no-warmup",
                        "--quiet", "--domain-id", env["ROS_DOMAIN_ID"], *args],
                       env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stdout + r.stderr
    return out / "bag"


def _check_recorded_bag(bag, tmp_path, n_steps):
    res = ins.inspect_bag(bag, tmp_path / "inspect")
    assert len(res["run"].states) == n_steps
    assert res["run"].status.get("state") == "finished"
    states, _reacts = check_rows_against_messages(bag, res["rows"], _config_of_bag(bag, tmp_path))
    assert len(states) == n_steps
    has_ranges = all(ins.contact_ranges(g) for g in res["run"].grids.values())  # fake films: none
    for name in EXPECTED_FILES:
        if name == "field_checks.csv" and not has_ranges:
            continue
        assert (res["out"] / name).stat().st_size > 0, name
    # the mcap library decodes every channel's schema as ros2msg
    from mcap.reader import make_reader

    (mc,) = Path(bag).glob("*.mcap")
    with open(mc, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary.channels
    for ch in summary.channels.values():
        assert summary.schemas[ch.schema_id].encoding == "ros2msg", ch.topic
    # cut in the middle, summary/footer gone, no metadata.yaml: still read as far as it goes
    cut = _truncate(bag, tmp_path / "cut", 0.5, keep_metadata=False)
    run = ins.read_run(cut)
    assert 0 < len(run.states) <= n_steps
    for st in run.states:
        assert st == pytest.approx(states[int(st["step"])])


@pytest.mark.ros
def test_inspect_on_a_bag_recorded_by_the_nodes(ros_env, tmp_path):
    """Real nodes, DDS and recorder; the films are test/ros_helpers/fake_cosim (fast)."""
    import _rostest

    env = _rostest.fake_env(ros_env)
    bag = _run_cli(tmp_path, env, "--mesh", "40x8", "--start-deg", "-4", "--end-deg", "14", "--step-deg", "2",
                   "--cosim-module", "fake_cosim", timeout=180)
    _check_recorded_bag(bag, tmp_path, n_steps=10)


@pytest.mark.ros
@pytest.mark.slow
def test_inspect_on_a_short_coarse_real_run(ros_env, tmp_path):
    """``pistontribo run`` with the real solver on a coarse mesh, TDC to past maximum combustion."""
    bag = _run_cli(tmp_path, ros_env, "--mesh", "60x8", "--start-deg", "0", "--end-deg", "12", "--step-deg", "4",
                   timeout=600)
    _check_recorded_bag(bag, tmp_path, n_steps=4)


def test_bag_without_params_says_defaults_are_used(tmp_path, capsys):
    bag = make_bag(tmp_path / "noinfo", angles_deg=np.array([0.0, 2.0]), with_run_info=False)
    assert ins.main([str(bag), "--out", str(tmp_path / "o")]) == 0
    assert "package defaults used for V_d and regimes" in capsys.readouterr().out
    info = {"params_file_text": "/**:\n  ros__parameters:\n    engine:\n      crank_radius_mm: 22.0\n"}
    errors = []
    assert ins.config_from_run_info(info, errors) is None
    assert "crank_radius_mm" in errors[0]
