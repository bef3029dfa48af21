"""Parameter file loader: the shipped file, and every error path naming the key."""
import math
import pathlib

import pytest

from pistontribo_ros.core.config import (Config, ConfigError, default_config_path, default_flat_dict,
                                         load_config, params_from_yaml_text, to_flat_dict)

SHIPPED = pathlib.Path(__file__).resolve().parents[1] / "config" / "f1_v10.yaml"


def test_shipped_file_loads_and_matches_core_defaults():
    cfg = load_config(SHIPPED)
    assert to_flat_dict(cfg) == default_flat_dict()
    assert cfg.engine.crank_radius_m == 0.02214 and cfg.engine.conrod_length_m == 0.105
    assert cfg.piston.diameter_m == 0.09495 and cfg.piston.radial_clearance_m == 57.5e-6
    assert cfg.engine.pin_offset_m == 10e-6 and cfg.piston.length_m == 0.033
    assert cfg.gas.peak_pressure_Pa == 12e6 and cfg.gas.peak_angle_deg == 11.0
    assert pathlib.Path(default_config_path()).samefile(SHIPPED)


def test_every_key_has_a_comment_with_unit_or_source():
    # each leaf line of the shipped file carries a comment (unit in the name, source in the comment)
    bare = []
    for line in SHIPPED.read_text().splitlines():
        s = line.strip()
        if ":" in s and not s.startswith("#") and not s.endswith(":") and "#" not in s:
            bare.append(s)
    # a few leaves share the comment of the line above (second of a pair); keep that list short
    assert len(bare) <= 12, bare


def test_frozen():
    cfg = Config()
    with pytest.raises(Exception):
        cfg.engine.crank_radius_m = 1.0  # type: ignore[misc]


def test_degrees_converted_once():
    cfg = Config()
    assert cfg.simulation.start_rad == pytest.approx(math.radians(-60))
    assert cfg.skirt.arc_rad == pytest.approx(math.pi)


def _yaml_with(tmp_path, old, new):
    text = SHIPPED.read_text().replace(old, new, 1)
    assert text != SHIPPED.read_text()
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("old,new,key,reason", [
    ("crank_radius_m: 0.02214", "crank_radius_mm: 22.14", "engine.crank_radius_mm", "did you mean 'engine.crank_radius_m'"),
    ("crank_radius_m: 0.02214", "crank_radius_m: 22.14", "engine.crank_radius_m", "check the unit"),
    ("radial_clearance_m: 5.75e-5", "radial_clearance_m: -5.75e-5", "piston.radial_clearance_m", "must be positive"),
    ("radial_clearance_m: 5.75e-5", "radial_clearance_m: .nan", "piston.radial_clearance_m", "finite"),
    ("mass_kg: 0.25", "mass_kg: heavy", "piston.mass_kg", "must be a number"),
    ("mesh_nx: 225", "mesh_nx: 45.5", "solver.mesh_nx", "integer"),
    ("model: floating", "model: glued", "rings.model", "one of floating, lumped"),
    ("piezoviscous: true", "piezoviscous: 1", "lubricant.piezoviscous", "true or false"),
    ("      speed_rpm: 18000.0", "      speed_rps: 300.0\n      speed_rpm: 18000.0", "engine.speed_rps", "unknown"),
    ("pin_from_top_m: 0.018", "pin_from_top_m: 0.05", "piston.pin_from_top_m", "within piston.length_m"),
    ("cylinder_bore_m: 0.095065", "cylinder_bore_m: 0.096", "engine.cylinder_bore_m", "must equal"),
    ("end_deg: 90.0", "end_deg: -90.0", "simulation.end_deg", "greater than"),
])
def test_bad_values_name_key_and_reason(tmp_path, old, new, key, reason):
    with pytest.raises(ConfigError) as info:
        load_config(_yaml_with(tmp_path, old, new))
    assert info.value.key == key
    assert reason in str(info.value)


def test_missing_key(tmp_path):
    p = _yaml_with(tmp_path, "      speed_rpm: 18000.0", "      # speed removed")
    with pytest.raises(ConfigError, match="engine.speed_rpm: missing"):
        load_config(p)


def test_not_a_params_file(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("engine: {crank_radius_m: 0.02}\n")
    with pytest.raises(ConfigError, match="ros__parameters"):
        load_config(p)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "absent.yaml")
    with pytest.raises(ConfigError, match="not valid YAML"):
        params_from_yaml_text("a: [1, 2", "bad.yaml")


def test_yaml12_floats_accepted():
    flat = params_from_yaml_text("/**:\n  ros__parameters:\n    solver: {pressure_tol: 2e-4}\n")
    assert flat == {"solver.pressure_tol": 2e-4}


def test_replace_validates():
    cfg = Config().replace(**{"solver.mesh_nx": 90})
    assert cfg.solver.mesh_nx == 90
    with pytest.raises(ConfigError, match="solver.mesh_nx"):
        Config().replace(**{"solver.mesh_nx": -1})
