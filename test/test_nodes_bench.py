"""Replay of the (synthetic) sample bench file: the dynamics takes its gas force from /bench/*."""
import math
import os
import subprocess

import numpy as np
import pytest

from _rostest import PY, ROOT, fake_env, ros_env  # noqa: F401
from pistontribo_ros import layouts
from pistontribo_ros.tools import bagio

pytestmark = pytest.mark.ros
SAMPLE = os.path.join(ROOT, "config", "sample_bench_pressure.csv")


def _run(env, out, *extra):
    r = subprocess.run([PY, "-m", "pistontribo_ros.cli", "run", "--output", str(out), "--mesh", "40x8",
                        "--start-deg", "-10", "--end-deg", "30", "--no-warmup", "--quiet",
                        "--domain-id", env["ROS_DOMAIN_ID"], "--cosim-module", "fake_cosim", *extra],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    return [dict(zip(m.layout.dim[0].label.split(","), m.data.tolist()))
            for _t, _ty, _ts, m in bagio.iter_messages(out / "bag", topics=[layouts.STATE])]


def test_sample_bench_file_is_labelled_synthetic_with_units():
    head = open(SAMPLE, encoding="utf-8").read().splitlines()
    assert "SYNTHETIC" in head[0]
    assert "crank_angle_deg,pressure_Pa" in head


def test_replay_of_the_sample_bench_file_changes_the_gas_force_as_expected(ros_env, tmp_path):
    from pistontribo_ros.core.config import default_config_path, load_config
    from pistontribo_ros.core.gas import PressureTrace, piston_area_m2

    env = fake_env(ros_env)
    model = _run(env, tmp_path / "model")
    bench = _run(env, tmp_path / "bench", "--gas", SAMPLE)
    assert [s["step"] for s in model] == [s["step"] for s in bench] == list(range(41))
    # the bench run used exactly the CSV trace (received over /bench/*, rebuilt in the dynamics node)
    trace = PressureTrace.from_csv(SAMPLE)
    area = piston_area_m2(load_config(default_config_path()).engine)
    for s in bench:
        p = trace.pressure_Pa(s["crank_angle_rad"])
        assert s["gas_pressure_Pa"] == pytest.approx(p, rel=1e-12)
        assert s["gas_force_N"] == pytest.approx((p - 1e5) * area, rel=1e-9)
    # and near the peak the synthetic trace is ~3 % above the model (its construction)
    i = int(np.argmax([s["gas_force_N"] for s in model]))
    ratio = bench[i]["gas_force_N"] / model[i]["gas_force_N"]
    assert 1.0 < ratio < 1.06, ratio
    assert abs(math.degrees(model[i]["crank_angle_rad"]) - 11.0) <= 2.0
    # the bench topics are in the bag, stamped in simulated time
    info = bagio.bag_info(tmp_path / "bench" / "bag")
    assert info["counts"][layouts.BENCH_PRESSURE] >= 720 and info["counts"][layouts.BENCH_CRANK] >= 720
    assert info["types"][layouts.BENCH_PRESSURE] == "sensor_msgs/msg/FluidPressure"
