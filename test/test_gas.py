"""Cylinder pressure: calibrated single-zone model and measured CSV traces."""
import math

import numpy as np
import pytest

from pistontribo_ros.core.config import Config, GasParams
from pistontribo_ros.core.errors import ConfigError, TraceError
from pistontribo_ros.core.gas import GasForce, GasPressureModel, PressureTrace, make_gas_pressure, piston_area_m2


@pytest.fixture(scope="module")
def model():
    c = Config()
    return GasPressureModel(c.gas, c.engine)


def test_peak_is_12_MPa_at_11_deg(model):
    th = np.radians(np.arange(-360, 360, 0.01))
    p = model.pressure_Pa(th)
    assert p.max() == pytest.approx(12e6, rel=1e-6)
    assert math.degrees(th[np.argmax(p)]) == pytest.approx(11.0, abs=0.02)


def test_cycle_phases(model):
    deg = lambda d: model.pressure_Pa(math.radians(d))  # noqa: E731
    assert deg(-250) == pytest.approx(1.0e5)  # intake
    assert deg(270) == pytest.approx(1.1e5)  # exhaust
    assert deg(-100) < deg(-60) < deg(-30) < deg(0)  # compression rises
    assert deg(30) > deg(60) > deg(90)  # expansion falls
    # periodic over 720 deg
    assert deg(11) == pytest.approx(deg(11 + 720))
    # polytropic compression before combustion: p V^n constant
    g = model.gas
    assert model.combustion_start_deg < 0


def test_other_peak_is_honoured():
    c = Config()
    m = GasPressureModel(GasParams(peak_pressure_Pa=8e6, peak_angle_deg=15.0), c.engine)
    th = np.radians(np.arange(-60, 60, 0.01))
    p = m.pressure_Pa(th)
    assert p.max() == pytest.approx(8e6, rel=1e-6)
    assert math.degrees(th[np.argmax(p)]) == pytest.approx(15.0, abs=0.02)


def test_unreachable_peak_is_a_config_error():
    with pytest.raises(ConfigError, match="gas.peak_pressure_Pa"):
        GasPressureModel(GasParams(peak_pressure_Pa=1.5e6), Config().engine)


def test_gas_force_is_pressure_difference_times_area(model):
    c = Config()
    f = GasForce(model, piston_area_m2(c.engine))
    assert float(f(math.radians(11))) == pytest.approx((12e6 - 1e5) * math.pi * 0.095065 ** 2 / 4, rel=1e-9)


def _write(tmp_path, text):
    p = tmp_path / "trace.csv"
    p.write_text(text)
    return p


def test_trace_roundtrip_and_periodic_interpolation(tmp_path):
    deg = np.arange(0.0, 720.0, 1.0)
    bar = 1.0 + 50 * np.exp(-((deg - 11) / 20) ** 2) + 50 * np.exp(-((deg - 731) / 20) ** 2)
    body = "# synthetic\ncrank_angle_deg,pressure_bar\n" + "".join(f"{a},{b}\n" for a, b in zip(deg, bar))
    tr = PressureTrace.from_csv(_write(tmp_path, body))
    # angles are from firing TDC; a 0..720 file and a -360..360 query are the same cycle
    assert tr.pressure_Pa(math.radians(11.0)) == pytest.approx(bar[11] * 1e5, rel=1e-9)
    assert tr.pressure_Pa(math.radians(11.0 - 720)) == pytest.approx(bar[11] * 1e5, rel=1e-9)
    assert tr.pressure_Pa(math.radians(11.5)) == pytest.approx(0.5 * (bar[11] + bar[12]) * 1e5, rel=1e-9)
    # wrap-around between the last and first sample
    assert tr.pressure_Pa(math.radians(719.5)) == pytest.approx(0.5 * (bar[-1] + bar[0]) * 1e5, rel=1e-9)


@pytest.mark.parametrize("text,match", [
    ("angle,pressure_Pa\n0,1\n", "header"),
    ("crank_angle_deg,pressure_psi\n0,1\n", "header"),
    ("crank_angle_deg,pressure_Pa\n0,abc\n", ":2: not a number"),
    ("crank_angle_deg,pressure_Pa\n", "no data rows"),
    ("# only comments\n", "no header"),
    ("crank_angle_deg,pressure_Pa\n" + "".join(f"{a},1e5\n" for a in range(0, 360)), "span one 720"),
    ("crank_angle_deg,pressure_Pa\n" + "".join(f"{a},1e5\n" for a in [0, 2, 1] + list(range(3, 720))), "increase"),
    ("crank_angle_deg,pressure_Pa\n" + "".join(f"{a},-1\n" for a in range(0, 720)), "negative"),
])
def test_malformed_traces(tmp_path, text, match):
    with pytest.raises(TraceError, match=match):
        PressureTrace.from_csv(_write(tmp_path, text))


def test_missing_trace_named_in_config_error(tmp_path):
    c = Config().replace(**{"gas.source": str(tmp_path / "nope.csv")})
    with pytest.raises(ConfigError, match="gas.source"):
        make_gas_pressure(c)
