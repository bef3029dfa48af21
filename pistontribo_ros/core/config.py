"""Typed, frozen parameter sets of the F1 V10 case and the loader of ``config/*.yaml``.

The YAML file is a ROS 2 params file (``/**: ros__parameters: {section: {key: value}}``) so
the nodes can take it with ``--ros-args --params-file``.  Every key carries its SI unit in its
name; degrees appear only in keys ending in ``_deg`` and are converted to radians once, here
(``*_rad`` properties).  The defaults below are the core's defaults: the nodes declare their
ROS parameters from them, and ``config/f1_v10.yaml`` documents each with its source.

``load_config(path)`` rejects a missing file, a missing or unknown key (with a hint when the
key is a known one in another unit), a wrong type, NaN/inf, and a value outside the
physically plausible range of its field, always naming the dotted key and the reason.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

import yaml

from .errors import ConfigError


def _f(default, lo=None, hi=None, *, lo_open=False, unit="", choices=None, doc=""):
    """Field with validation metadata: plausible closed range [lo, hi] (lo open if lo_open)."""
    return field(
        default=default,
        metadata={"lo": lo, "hi": hi, "lo_open": lo_open, "unit": unit, "choices": choices, "doc": doc},
    )


@dataclass(frozen=True)
class EngineParams:
    crank_radius_m: float = _f(0.02214, 1e-3, 0.5, lo_open=True, unit="m")
    conrod_length_m: float = _f(0.105, 1e-2, 2.0, lo_open=True, unit="m")
    pin_offset_m: float = _f(10.0e-6, -5e-3, 5e-3, unit="m", doc="C_p, towards the major thrust side")
    speed_rpm: float = _f(18000.0, 0.0, 30000.0, lo_open=True, unit="rpm")
    kinematics_order: int = _f(8, 2, 8, unit="", doc="highest engine order of eq. 13 (even)")
    cylinder_bore_m: float = _f(0.095065, 1e-2, 0.5, lo_open=True, unit="m")

    @property
    def omega_rad_s(self) -> float:
        return self.speed_rpm * 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class PistonParams:
    diameter_m: float = _f(0.09495, 1e-2, 0.5, lo_open=True, unit="m")
    radial_clearance_m: float = _f(57.5e-6, 0.0, 1e-3, lo_open=True, unit="m")
    length_m: float = _f(0.033, 1e-3, 0.3, lo_open=True, unit="m", doc="p_l, skirt bottom to top of modelled length")
    pin_from_top_m: float = _f(0.018, 0.0, 0.3, unit="m", doc="a")
    cg_from_top_m: float = _f(0.014, 0.0, 0.3, unit="m", doc="b")
    cg_offset_m: float = _f(0.0, -5e-3, 5e-3, unit="m", doc="C_g, lateral, +z")
    mass_kg: float = _f(0.25, 0.0, 20.0, lo_open=True, unit="kg", doc="m_p")
    pin_mass_kg: float = _f(0.07, 0.0, 10.0, lo_open=True, unit="kg", doc="m_g")
    inertia_kg_m2: float = _f(2.5e-4, 0.0, 1.0, lo_open=True, unit="kg m^2", doc="I_p about the CG")

    @property
    def radius_m(self) -> float:
        return 0.5 * self.diameter_m


@dataclass(frozen=True)
class SkirtParams:
    bearing_length_m: float = _f(0.022, 1e-3, 0.3, lo_open=True, unit="m", doc="skirt proper, from the bottom")
    barrel_radius_m: float = _f(1000.0, 1.0, 1e5, unit="m", doc="R_x of eq. 17")
    barrel_centre_from_bottom_m: float = _f(0.011, 0.0, 0.3, unit="m", doc="m of eq. 17")
    top_relief_depth_m: float = _f(80e-6, 0.0, 1e-3, unit="m")
    top_relief_length_m: float = _f(4.0e-3, 0.0, 0.1, lo_open=True, unit="m")
    bottom_chamfer_depth_m: float = _f(46e-6, 0.0, 1e-3, unit="m")
    bottom_chamfer_length_m: float = _f(2.0e-3, 0.0, 0.1, lo_open=True, unit="m")
    ovality_m: float = _f(25e-6, 0.0, 1e-3, unit="m", doc="radial gap increase at +-90 deg from the thrust axis")
    land_recess_m: float = _f(150e-6, 0.0, 5e-3, unit="m", doc="radial recess of lands and grooves above the skirt")
    arc_deg: float = _f(180.0, 1.0, 180.0, unit="deg", doc="circumferential extent of each side")

    @property
    def arc_rad(self) -> float:
        return math.radians(self.arc_deg)


@dataclass(frozen=True)
class RingParams:
    centre_from_bottom_m: float = _f(0.0295, 0.0, 0.3, unit="m")
    width_m: float = _f(1.0e-3, 0.0, 0.01, lo_open=True, unit="m")
    crown_height_m: float = _f(10e-6, 0.0, 1e-3, unit="m", doc="barrel drop at the face edges")
    elastic_pressure_Pa: float = _f(0.2e6, 0.0, 50e6, unit="Pa", doc="p_e, ring tension over face area")
    gas_pressure_factor: float = _f(1.0, 0.0, 1.0, unit="", doc="fraction of cylinder pressure behind the ring")


def _oil_ring_defaults():
    return RingParams(
        centre_from_bottom_m=0.0255, width_m=1.6e-3, crown_height_m=5e-6,
        elastic_pressure_Pa=1.0e6, gas_pressure_factor=0.0,
    )


@dataclass(frozen=True)
class RingPackParams:
    model: str = _f("floating", choices=("floating", "lumped"), doc="floating: rings balanced in groove; lumped: paper")
    lands_vented: bool = _f(False, doc="lands and grooves held at ambient pressure (no continuous film there)")
    compression: RingParams = field(default_factory=RingParams)
    oil_control: RingParams = field(default_factory=_oil_ring_defaults)


@dataclass(frozen=True)
class LubricantParams:
    viscosity_Pa_s: float = _f(9.9e-3, 0.0, 10.0, lo_open=True, unit="Pa s", doc="eta_0")
    density_kg_m3: float = _f(792.8, 100.0, 3000.0, unit="kg/m^3", doc="rho_0")
    roelands_z: float = _f(0.6, 0.0, 1.5, lo_open=True, unit="")
    piezoviscous: bool = _f(True)
    compressible: bool = _f(True)


@dataclass(frozen=True)
class ElasticParams:
    enabled: bool = _f(True)
    piston_modulus_Pa: float = _f(72e9, 1e8, 1e12, unit="Pa")
    piston_poisson: float = _f(0.33, 0.0, 0.5, unit="")
    liner_modulus_Pa: float = _f(72e9, 1e8, 1e12, unit="Pa")
    liner_poisson: float = _f(0.33, 0.0, 0.5, unit="")

    @property
    def reduced_modulus_Pa(self) -> float:
        """E' with 2/E' = (1-nu1^2)/E1 + (1-nu2^2)/E2 (Hamrock)."""
        return 2.0 / ((1 - self.piston_poisson ** 2) / self.piston_modulus_Pa
                      + (1 - self.liner_poisson ** 2) / self.liner_modulus_Pa)


@dataclass(frozen=True)
class AsperityParams:
    enabled: bool = _f(True, doc="Greenwood-Tripp asperity contact on the skirt")
    composite_roughness_m: float = _f(0.2e-6, 0.0, 2e-5, lo_open=True, unit="m", doc="sigma, composite RMS")
    eta_beta_sigma: float = _f(0.04, 0.0, 1.0, lo_open=True, unit="", doc="asperity density x radius x sigma")
    sigma_over_beta: float = _f(1e-3, 0.0, 1.0, lo_open=True, unit="", doc="sigma / asperity radius")
    boundary_friction_coefficient: float = _f(0.1, 0.0, 1.0, unit="", doc="mu of the asperity load")
    film_floor_m: float = _f(0.02e-6, 0.0, 1e-5, lo_open=True, unit="m",
                             doc="hydrodynamic film where the rigid skirt film would close")


@dataclass(frozen=True)
class GasParams:
    source: str = _f("model", doc="'model' or a path to a CSV trace (crank_angle_deg, pressure_Pa)")
    peak_pressure_Pa: float = _f(12.0e6, 1e5, 50e6, unit="Pa")
    peak_angle_deg: float = _f(11.0, 0.5, 60.0, unit="deg", doc="ATDC")
    compression_ratio: float = _f(13.0, 4.0, 25.0, unit="")
    intake_pressure_Pa: float = _f(1.0e5, 1e3, 5e6, unit="Pa")
    exhaust_pressure_Pa: float = _f(1.1e5, 1e3, 5e6, unit="Pa")
    polytropic_index: float = _f(1.32, 1.0, 1.67, unit="")
    wiebe_a: float = _f(5.0, 0.1, 20.0, unit="")
    wiebe_m: float = _f(2.0, 0.0, 10.0, unit="")
    combustion_duration_deg: float = _f(45.0, 5.0, 180.0, unit="deg")
    exhaust_valve_open_deg: float = _f(130.0, 90.0, 180.0, unit="deg", doc="ATDC firing")
    intake_valve_close_deg: float = _f(-140.0, -180.0, -90.0, unit="deg", doc="before firing TDC")


@dataclass(frozen=True)
class SolverParams:
    mesh_nx: int = _f(225, 8, 10000, unit="", doc="axial nodes per side")
    mesh_ny: int = _f(23, 4, 2000, unit="", doc="circumferential nodes per side")
    pressure_tol: float = _f(1e-3, 0.0, 0.5, lo_open=True, unit="", doc="eq. 24 relative pressure change")
    residual_tol: float = _f(1e-2, 0.0, 0.5, lo_open=True, unit="",
                             doc="scaled Reynolds residual and relative ring load-balance error")
    max_iterations: int = _f(100, 1, 100000, unit="")
    ein_radius: int = _f(2, 0, 10, unit="", doc="near-field half width (nodes) of the EIN Jacobian")
    ambient_pressure_Pa: float = _f(0.0, 0.0, 1e6, unit="Pa", doc="gauge pressure at open edges")


@dataclass(frozen=True)
class DynamicsParams:
    newmark_gamma: float = _f(0.5, 0.0, 1.0, unit="")
    newmark_beta: float = _f(1.0 / 6.0, 0.0, 0.5, unit="", doc="1/6: linear acceleration")
    accel_tol: float = _f(0.01, 0.0, 1.0, lo_open=True, unit="", doc="eq. 22 (1 %)")
    accel_floor_m_s2: float = _f(1.0, 0.0, 1e6, unit="m/s^2", doc="absolute floor of eq. 22 near zero")
    max_iterations: int = _f(50, 1, 10000, unit="")
    newton_step_limit_m: float = _f(0.5e-6, 0.0, 1e-3, lo_open=True, unit="m",
                                    doc="largest change of e_t or e_b one eq. 22 Newton step may make")


@dataclass(frozen=True)
class SimulationParams:
    start_deg: float = _f(-60.0, -7200.0, 7200.0, unit="deg", doc="crank angle from firing TDC")
    end_deg: float = _f(90.0, -7200.0, 7200.0, unit="deg")
    step_deg: float = _f(1.0, 0.0, 90.0, lo_open=True, unit="deg")
    warmup: bool = _f(True)
    warmup_max_cycles: int = _f(8, 0, 1000, unit="")
    warmup_tol_m: float = _f(0.5e-6, 0.0, 1e-3, lo_open=True, unit="m", doc="cycle-to-cycle change of e_t, e_b")
    warmup_mesh_nx: int = _f(120, 8, 10000, unit="")
    warmup_mesh_ny: int = _f(12, 4, 2000, unit="")
    warmup_step_deg: float = _f(4.0, 0.0, 90.0, lo_open=True, unit="deg")
    lead_in_steps: int = _f(6, 0, 1000, unit="", doc="last warm-up steps before the window start replayed on the "
                            "window mesh as the first solve's film history (more if the first would fall on a reversal; 0: steady "
                            "first solve)")

    @property
    def start_rad(self) -> float:
        return math.radians(self.start_deg)

    @property
    def end_rad(self) -> float:
        return math.radians(self.end_deg)

    @property
    def step_rad(self) -> float:
        return math.radians(self.step_deg)


@dataclass(frozen=True)
class Config:
    engine: EngineParams = field(default_factory=EngineParams)
    piston: PistonParams = field(default_factory=PistonParams)
    skirt: SkirtParams = field(default_factory=SkirtParams)
    rings: RingPackParams = field(default_factory=RingPackParams)
    lubricant: LubricantParams = field(default_factory=LubricantParams)
    elastic: ElasticParams = field(default_factory=ElasticParams)
    asperity: AsperityParams = field(default_factory=AsperityParams)
    gas: GasParams = field(default_factory=GasParams)
    solver: SolverParams = field(default_factory=SolverParams)
    dynamics: DynamicsParams = field(default_factory=DynamicsParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)

    def replace(self, **dotted: Any) -> "Config":
        """Return a copy with dotted keys replaced, e.g. ``cfg.replace(**{"solver.mesh_nx": 90})``."""
        flat = to_flat_dict(self)
        for k, v in dotted.items():
            if k not in flat:
                raise ConfigError(k, "unknown parameter")
            flat[k] = v
        return from_flat_dict(flat)


# ----------------------------------------------------------------------------- flattening

def _is_section(tp) -> bool:
    return dataclasses.is_dataclass(tp)


def to_flat_dict(obj, prefix: str = "") -> dict:
    """Dotted-key dict of every leaf parameter (the ROS parameter names)."""
    out = {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(v):
            out.update(to_flat_dict(v, key + "."))
        else:
            out[key] = v
    return out


def default_flat_dict() -> dict:
    return to_flat_dict(Config())


def _field_map(cls, prefix=""):
    """dotted key -> (dataclasses.Field, default value)"""
    out = {}
    inst = cls()
    for f in fields(cls):
        key = f"{prefix}{f.name}"
        v = getattr(inst, f.name)
        if dataclasses.is_dataclass(v):
            sub = _field_map(type(v), key + ".")
            # nested defaults may differ from the class defaults (oil ring): patch them
            for k2, (f2, _d) in sub.items():
                sub[k2] = (f2, to_flat_dict(v, key + ".")[k2])
            out.update(sub)
        else:
            out[key] = (f, v)
    return out


_FIELDS = None


def _fields():
    global _FIELDS
    if _FIELDS is None:
        _FIELDS = _field_map(Config)
    return _FIELDS


_UNIT_SUFFIXES = ("_mm", "_um", "_cm", "_bar", "_MPa", "_kPa", "_GPa", "_rad", "_g", "_cP", "_mPa_s")


def _validate_value(key: str, value: Any, f, default: Any):
    md = f.metadata
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(key, f"must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(key, f"must be an integer, got {value!r}")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, f"must be a number in {md.get('unit') or 'SI units'}, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(key, f"must be finite, got {value!r}")
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(key, f"must be a string, got {value!r}")
        if md.get("choices") and value not in md["choices"]:
            raise ConfigError(key, f"must be one of {', '.join(md['choices'])}, got {value!r}")
        return value
    lo, hi = md.get("lo"), md.get("hi")
    unit = md.get("unit") or "dimensionless"
    if lo is not None:
        if md.get("lo_open") and value <= lo:
            reason = "must be positive" if lo == 0 else f"must be > {lo:g} {unit}"
            raise ConfigError(key, f"{reason}, got {value!r} (unit: {unit})")
        if value < lo:
            reason = "must not be negative" if lo == 0 else f"must be >= {lo:g} {unit}"
            raise ConfigError(key, f"{reason}, got {value!r} (unit: {unit})")
    if hi is not None and value > hi:
        raise ConfigError(key, f"must be <= {hi:g} {unit}, got {value!r}: check the unit (expected {unit})")
    return value


def from_flat_dict(flat: Mapping[str, Any], *, partial: bool = False) -> Config:
    """Build a validated Config from dotted keys.  ``partial`` fills missing keys by default."""
    fm = _fields()
    for key in flat:
        if key not in fm:
            raise ConfigError(key, _unknown_reason(key, fm))
    values = {}
    for key, (f, default) in fm.items():
        if key not in flat:
            if partial:
                values[key] = default
                continue
            raise ConfigError(key, "missing (every parameter must be given in the file)")
        values[key] = _validate_value(key, flat[key], f, default)
    cfg = _build(Config, values, "")
    _cross_check(cfg)
    return cfg


def _unknown_reason(key: str, fm) -> str:
    base = key
    for suf in _UNIT_SUFFIXES:
        if key.endswith(suf):
            base = key[: -len(suf)]
            break
    candidates = [k for k in fm if k.rsplit("_", 1)[0] == base or k.startswith(base + "_")]
    if candidates:
        return f"unknown parameter; did you mean {candidates[0]!r}? (SI units are used in names)"
    return "unknown parameter"


def _build(cls, values, prefix):
    kwargs = {}
    for f in fields(cls):
        key = f"{prefix}{f.name}"
        sub_default = getattr(cls(), f.name)
        if dataclasses.is_dataclass(sub_default):
            kwargs[f.name] = _build(type(sub_default), values, key + ".")
        else:
            kwargs[f.name] = values[key]
    return cls(**kwargs)


def _cross_check(cfg: Config):
    p, e, s, r = cfg.piston, cfg.engine, cfg.skirt, cfg.rings
    if p.pin_from_top_m > p.length_m:
        raise ConfigError("piston.pin_from_top_m", "must lie within piston.length_m")
    if p.cg_from_top_m > p.length_m:
        raise ConfigError("piston.cg_from_top_m", "must lie within piston.length_m")
    if e.crank_radius_m >= e.conrod_length_m:
        raise ConfigError("engine.crank_radius_m", "must be smaller than engine.conrod_length_m")
    if e.kinematics_order % 2:
        raise ConfigError("engine.kinematics_order", "must be even (the series pairs odd/even orders)")
    if abs(e.cylinder_bore_m - (p.diameter_m + 2 * p.radial_clearance_m)) > 1e-6:
        raise ConfigError("engine.cylinder_bore_m",
                          "must equal piston.diameter_m + 2 * piston.radial_clearance_m (within 1 um)")
    if s.bearing_length_m > p.length_m:
        raise ConfigError("skirt.bearing_length_m", "must not exceed piston.length_m")
    if s.top_relief_length_m + s.bottom_chamfer_length_m >= s.bearing_length_m:
        raise ConfigError("skirt.top_relief_length_m", "relief + chamfer lengths must be shorter than the skirt")
    for name, ring in (("compression", r.compression), ("oil_control", r.oil_control)):
        lo = ring.centre_from_bottom_m - ring.width_m / 2
        hi = ring.centre_from_bottom_m + ring.width_m / 2
        if lo <= s.bearing_length_m or hi >= p.length_m:
            raise ConfigError(f"rings.{name}.centre_from_bottom_m",
                              "ring face must lie between the skirt top and the top of piston.length_m")
    if cfg.simulation.end_deg <= cfg.simulation.start_deg:
        raise ConfigError("simulation.end_deg", "must be greater than simulation.start_deg")


# ----------------------------------------------------------------------------- YAML

class _Loader(yaml.SafeLoader):
    """SafeLoader that reads ``2.0e5`` as a float (YAML 1.2 / ROS 2 params behaviour)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)


def _flatten_yaml(d: Mapping, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten_yaml(v, key + "."))
        else:
            out[key] = v
    return out


def params_from_yaml_text(text: str, source: str = "<string>") -> dict:
    """Dotted parameter dict from ROS 2 params-file text (the ``/**`` or any node section)."""
    try:
        doc = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise ConfigError("<file>", f"{source} is not valid YAML: {exc}") from None
    if not isinstance(doc, Mapping) or not doc:
        raise ConfigError("<file>", f"{source}: expected a ROS 2 params file (/**: ros__parameters: ...)")
    node_key = "/**" if "/**" in doc else next(iter(doc))
    section = doc[node_key]
    if not isinstance(section, Mapping) or "ros__parameters" not in section:
        raise ConfigError(str(node_key), f"{source}: missing 'ros__parameters' under {node_key!r}")
    params = section["ros__parameters"]
    if not isinstance(params, Mapping):
        raise ConfigError(f"{node_key}.ros__parameters", "must be a mapping of sections")
    return _flatten_yaml(params)


def load_config(path: str | os.PathLike, *, overrides: Mapping[str, Any] | None = None) -> Config:
    """Load, validate and freeze a params file.  ``overrides`` are dotted keys applied on top."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ConfigError("<file>", f"config file not found: {path}")
    with open(path, encoding="utf-8") as fh:
        flat = params_from_yaml_text(fh.read(), source=path)
    flat.pop("use_sim_time", None)  # ROS-level parameter, not physics
    flat.pop("side", None)
    if overrides:
        flat.update(overrides)
    return from_flat_dict(flat)


def default_config_path() -> str:
    """The shipped F1 V10 params file (source tree or installed share/)."""
    here = os.path.dirname(os.path.abspath(__file__))
    cand = os.path.normpath(os.path.join(here, "..", "..", "config", "f1_v10.yaml"))
    if os.path.isfile(cand):
        return cand
    import sys

    cand = os.path.join(sys.prefix, "share", "pistontribo_ros", "config", "f1_v10.yaml")
    if os.path.isfile(cand):
        return cand
    raise ConfigError("<file>", "shipped config/f1_v10.yaml not found")
