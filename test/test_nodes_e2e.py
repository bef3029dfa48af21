"""End-to-end with the real core: nodes as separate processes over DDS (isolated domain, localhost),
a short window on a coarse mesh; the bag is checked against core.cosim.run_in_process.

Tolerance: the DDS run must equal the in-process run to 1e-9 relative (plus 1e-15 m / 1e-9 N
absolute).  Every number crosses the wire as float64 and both runs do the same operations in the
same order, so they agree to round-off; the margin covers only thread-count-dependent reductions
in the numba kernels.
"""
import json
import math
import subprocess

import numpy as np
import pytest

from _rostest import PY, ros_env  # noqa: F401
from pistontribo_ros import layouts
from pistontribo_ros.tools import bagio

pytestmark = pytest.mark.ros
MESH = "60x8"


def _recs(bag, topic):
    return [dict(zip(m.layout.dim[0].label.split(","), m.data.tolist()))
            for _t, _ty, _ts, m in bagio.iter_messages(bag, topics=[topic])]


def _run(env, out, *extra, timeout=300):
    r = subprocess.run([PY, "-m", "pistontribo_ros.cli", "run", "--output", str(out), "--mesh", MESH,
                        "--quiet", "--domain-id", env["ROS_DOMAIN_ID"], *extra],
                       env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stdout + r.stderr
    return r


def test_dds_run_equals_in_process_run(ros_env, tmp_path):
    from pistontribo_ros.core.config import load_config
    from pistontribo_ros.core.cosim import run_in_process

    out = tmp_path / "run"
    r = _run(ros_env, out, "--start-deg", "-3", "--end-deg", "0", "--no-warmup")
    assert "warm-up: off (step 0 solved steady from the still piston)" in r.stdout
    bag = out / "bag"
    info = bagio.bag_info(bag)
    assert info["complete"] and info["first_topic"] == layouts.RUN_INFO
    states = _recs(bag, layouts.STATE)
    assert [int(s["step"]) for s in states] == list(range(4))  # exactly one per step, none missing
    ref = run_in_process(load_config(out / "params.yaml"))
    assert ref.success and len(ref.states) == len(states)
    for a, b in zip(ref.states, states):
        assert int(a["iteration"]) == int(b["iteration"])
        for k in ("e_t_m", "e_b_m", "e_t_dot_m_s", "e_b_dot_m_s", "reaction_force_N", "reaction_moment_Nm",
                  "friction_N", "gas_force_N", "side_force_N"):
            tol = 1e-15 if k.endswith("_m") or k.endswith("_m_s") else 1e-9
            assert b[k] == pytest.approx(a[k], rel=1e-9, abs=tol), (k, a["step"])
    for side in ("major", "minor"):
        reac = _recs(bag, layouts.side_topic(side, "reaction"))
        keys = [(int(r["step"]), int(r["iteration"])) for r in reac]
        assert len(keys) == len(set(keys))
        # the reaction each step converged on (iteration K-1 of step n; step 0: iteration 0)
        conv = {(int(s["step"]), max(int(s["iteration"]) - 1, 0)) for s in states}
        assert conv <= set(keys)
        by_key = {(int(r["step"]), int(r["iteration"])): r for r in reac}
        for n, rec in enumerate(ref.reactions[side]):
            k = max(int(states[n]["iteration"]) - 1, 0)
            got = by_key[(n, k)]
            for f in ("force_z_N", "moment_Nm", "load_N", "min_film_m", "skirt_peak_pressure_Pa"):
                assert got[f] == pytest.approx(rec[f], rel=1e-9, abs=1e-15), (side, n, f)
        grid = [json.loads(m.data) for _t, _ty, _ts, m in
                bagio.iter_messages(bag, topics=[layouts.side_topic(side, "grid")])]
        assert len(grid) == 1 and grid[0]["image"]["height"] == 60 and grid[0]["image"]["width"] == 8
        for leaf in layouts.FIELD_LEAVES:
            imgs = [m for _t, _ty, _ts, m in bagio.iter_messages(bag, topics=[layouts.side_topic(side, leaf)])]
            assert len(imgs) == 4 and all((m.height, m.width, m.encoding) == (60, 8, "32FC1") for m in imgs)
        last = imgs[-1]
        assert np.isfinite(np.frombuffer(bytes(last.data), "<f4")).all()


@pytest.mark.slow
def test_dds_run_with_periodic_warm_up(ros_env, tmp_path):
    cfg = tmp_path / "warm.yaml"
    text = open(bagio.__file__.replace("pistontribo_ros/tools/bagio.py", "config/f1_v10.yaml")).read()
    # (a 40x6 warm-up mesh no longer resolves the 1 mm compression ring face, and 8 deg steps no
    # longer converge: one cycle of the shipped warm-up)
    text = text.replace("warmup_max_cycles: 8", "warmup_max_cycles: 1")
    cfg.write_text(text)
    out = tmp_path / "run"
    r = _run(ros_env, out, "--config", str(cfg), "--start-deg", "-2", "--end-deg", "0", timeout=900)
    assert "step 0 after a lead-in of 6 warm-up states (-25.2 to -5.9 deg) on the window's mesh" in r.stdout
    warm = [json.loads(m.data) for _t, _ty, _ts, m in bagio.iter_messages(out / "bag", topics=[layouts.WARMUP])]
    assert len(warm) == 1 and warm[0]["cycles"] >= 1 and "changes_m" in warm[0]
    states = _recs(out / "bag", layouts.STATE)
    assert states[0]["e_t_m"] == pytest.approx(warm[0]["e_t_m"], abs=1e-15)
    # step 0 was solved after the report's lead-in (the last 6 of the 15 warm-up steps from -60 to -2 deg):
    # the same solves in-process give the same step-0 reactions
    from pistontribo_ros.core.config import load_config
    from pistontribo_ros.core.cosim import SideSolver, lead_in_from_dict, state_from_record

    lead_in = lead_in_from_dict(warm[0])
    assert [math.degrees(s.crank_angle_rad) for s in lead_in] == pytest.approx([-2 - k * 58 / 15 for k in range(6, 0, -1)])
    pcfg = load_config(out / "params.yaml")
    for side in ("major", "minor"):
        got = [r for r in _recs(out / "bag", layouts.side_topic(side, "reaction")) if int(r["step"]) == 0]
        want = SideSolver(pcfg, side).commit(0, state_from_record(states[0]), lead_in=lead_in).record
        steady = SideSolver(pcfg, side).commit(0, state_from_record(states[0])).record
        for f in ("force_z_N", "moment_Nm", "compression_ring_min_film_m", "oil_ring_min_film_m"):
            assert got[0][f] == pytest.approx(want[f], rel=1e-9, abs=1e-15), (side, f)
        assert got[0]["compression_ring_min_film_m"] != pytest.approx(steady["compression_ring_min_film_m"], rel=0.05)
