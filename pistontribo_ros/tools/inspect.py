"""``pistontribo inspect BAG [--out DIR]``: summary table, CSV time series and plots of a run.

Reads any bag the recorder wrote (rosbag2 directory with metadata.yaml + .mcap, a bare .mcap
file, or a directory whose recorder was killed: no metadata.yaml, .mcap without summary and
footer) through ``tools.bagio`` (mcap + rosbags' Jazzy typestore; no ROS install).
Everything inside is SI; degrees, um, MPa, kPa appear only in the printed table and on plot
axes.

The reading and the arithmetic are generators / pure functions (``read_run``, ``summarize``,
``timeseries_columns``, ``regime_groups`` ...); ``main(argv)`` is the only place with I/O
policy (argparse, printing, exit codes).  See docs/inspect.md for the definitions.

Definitions (also in docs/inspect.md):

* converged reaction of a step = the reaction record of that step with the highest iteration;
* friction power of a side  P_f = |friction_power_W| of its converged reaction (W);
  mean friction power = (1/T) * integral P_f dt over the window (trapezoidal rule in time_s);
* FMEP contribution = W_f / V_d, W_f = integral P_f dt (J), V_d = pi/4 * bore^2 * 2 * crank
  radius (one cylinder's displacement, m^3), in Pa;
* lubrication regime from the rectangular-conjunction groups of Johnson (1970) in Hamrock's
  form: g_V = G W'^(3/2) / U^(1/2), g_E = W' / U^(1/2), W' = w'/(E' R), U = eta0 u/(E' R),
  G = alpha E' (``regime_groups`` / ``classify_regime``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import layouts
from ..core.config import Config, from_flat_dict, params_from_yaml_text

SIDES = ("major", "minor")
CONTACT_TITLES = {"skirt": "skirt", "oil_ring": "oil-control ring", "compression_ring": "compression ring"}
SHORT_TITLES = {"skirt": "skirt", "oil_ring": "oil ring", "compression_ring": "top ring"}
SIM_TIME_ORIGIN_S = getattr(layouts, "SIM_TIME_ORIGIN_S", 1.0)
ROELANDS_P0_INV_Pa = 5.1e-9  # 1/p0 of Roelands (p0 = 1.96e8 Pa), as in core/lubricant.py
ROELANDS_LN_ETA_INF = 9.67
REVERSAL_SPEED_M_S = 0.01  # below this entrainment speed a step is pure squeeze: no regime


class BagError(Exception):
    """The path is not a readable bag (message names the path and the reason)."""


class InspectError(Exception):
    """The bag was read but does not hold what inspect needs."""


# ============================================================================ bag reading
def _mcap_files(path: Path):
    if path.is_file():
        return [path]
    return sorted(path.glob("*.mcap"))


def check_bag_path(bag_path) -> Path:
    """Path of a bag (directory or .mcap file) or BagError naming the path and the reason."""
    path = Path(bag_path)
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    if path.is_dir():
        if not _mcap_files(path):
            has_db3 = any(path.glob("*.db3"))
            why = "it holds a .db3 (sqlite3) bag; pistontribo bags are MCAP" if has_db3 else \
                "it is a directory with no .mcap file (not a rosbag2 MCAP bag)"
            raise BagError(f"{path}: {why}")
        return path
    with open(path, "rb") as fh:
        magic = fh.read(8)
    if magic != b"\x89MCAP0\r\n":
        raise BagError(f"{path}: not an MCAP file (bad magic bytes; expected a rosbag2 directory or .mcap file)")
    return path


def iter_messages(bag_path, topics=None, stats=None, raw=False):
    """(topic, msgtype, timestamp_ns, msg) of a complete or cut-off bag (``raw``: CDR bytes).

    The reading itself is the recorder's ``tools.bagio.iter_messages`` (one implementation
    for the suite: a sequential MCAP scan that stops at the first incomplete record);
    ``stats`` receives its ``complete`` / ``truncated`` / ``error`` flags.
    """
    from . import bagio

    path = check_bag_path(bag_path)
    stats = {} if stats is None else stats
    try:
        yield from bagio.iter_messages(path, topics=topics, state=stats, raw=raw)
    except bagio.BagError as exc:
        raise BagError(str(exc)) from exc


# ============================================================================ decoding
def record_from_msg(msg, default_fields) -> dict:
    """Float64MultiArray record -> dict (field names from ``layout.dim[0].label``)."""
    data = np.asarray(msg.data, dtype=float)
    names = None
    if msg.layout.dim and msg.layout.dim[0].label:
        names = msg.layout.dim[0].label.split(",")
    if not names or len(names) != len(data):
        names = list(default_fields)
    if len(names) != len(data):
        raise InspectError(f"record has {len(data)} values, layout expects {len(names)}")
    return {k: float(v) for k, v in zip(names, data)}


def image_to_array(msg) -> np.ndarray:
    """sensor_msgs/Image 32FC1/64FC1 -> float64 array (height, width)."""
    if msg.encoding not in ("32FC1", "64FC1"):
        raise InspectError(f"unsupported image encoding {msg.encoding!r}")
    dt = np.dtype("f4" if msg.encoding == "32FC1" else "f8").newbyteorder(">" if msg.is_bigendian else "<")
    row = dt.itemsize * msg.width
    buf = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, msg.step)[:, :row]
    return np.ascontiguousarray(buf).view(dt).reshape(msg.height, msg.width).astype(np.float64)


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def config_from_run_info(info: dict, errors: list | None = None):
    """Config of the params-file text inside run_info (None when absent or unreadable).

    ``errors`` (a list, optional) receives why a params text present in run_info was rejected.
    """
    cands = []
    for key in ("params_file_text", "params_text", "params_file", "config_text", "config_yaml", "config"):
        if isinstance(info.get(key), str):
            cands.append(info[key])
    cands += [v for v in info.values() if isinstance(v, str) and "ros__parameters" in v]
    for text in cands:
        if "ros__parameters" not in text:
            continue
        try:
            flat = params_from_yaml_text(text, source="run_info")
            flat.pop("use_sim_time", None)
            flat.pop("side", None)
            return from_flat_dict(flat, partial=True)
        except Exception as exc:  # noqa: BLE001 - try the next candidate
            if errors is not None:
                errors.append(f"{type(exc).__name__}: {exc}")
            continue
    return None


@dataclass
class Run:
    """Everything inspect needs from a bag, SI units."""

    path: Path
    run_info: dict = field(default_factory=dict)
    warmup: dict = field(default_factory=dict)
    config: Config | None = None
    config_from_bag: bool = False
    states: list = field(default_factory=list)  # converged state records, by step
    failed_states: list = field(default_factory=list)  # state records of steps that did not converge (eq. 22)
    reactions: dict = field(default_factory=dict)  # side -> converged reaction records, by step
    grids: dict = field(default_factory=dict)  # side -> grid JSON
    status: dict = field(default_factory=dict)  # last /pistontribo/run_status JSON
    config_errors: list = field(default_factory=list)  # why the params text in run_info was rejected
    n_trial_states: int = 0
    n_reaction_msgs: dict = field(default_factory=dict)
    # side -> sorted (step, exchange) of the solves that did not converge (trials included: the
    # dynamics iterated on with their reactions)
    unconverged_solves: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)

    @property
    def sides(self):
        return [s for s in SIDES if self.reactions.get(s)]


def converged_by_step(records) -> list:
    """Record with the highest iteration of each step, sorted by step."""
    best = {}
    for r in records:
        s = int(r["step"])
        if s not in best or r["iteration"] >= best[s]["iteration"]:
            best[s] = r
    return [best[s] for s in sorted(best)]


def read_run(bag_path) -> Run:
    """One pass over the record topics of a bag (images are not read here)."""
    path = check_bag_path(bag_path)
    run = Run(path=path)
    run_status = getattr(layouts, "RUN_STATUS", "/pistontribo/run_status")
    topics = {layouts.RUN_INFO, layouts.WARMUP, layouts.STATE, layouts.TRIAL_STATE, run_status}
    for s in SIDES:
        topics |= {layouts.side_topic(s, "reaction"), layouts.side_topic(s, "grid")}
    states, reactions = [], {s: [] for s in SIDES}
    try:
        for topic, _typ, _ts, msg in iter_messages(path, topics, stats=run.stats):
            if topic == layouts.STATE:
                states.append(record_from_msg(msg, layouts.STATE_FIELDS))
            elif topic == layouts.TRIAL_STATE:
                run.n_trial_states += 1
            elif topic == layouts.RUN_INFO:
                run.run_info = _json(msg.data)
            elif topic == layouts.WARMUP:
                run.warmup = _json(msg.data)
            elif topic == run_status:
                run.status = _json(msg.data)  # the last one counts
            else:
                side, leaf = topic.split("/")[2], topic.split("/")[3]
                if leaf == "reaction":
                    reactions[side].append(record_from_msg(msg, layouts.REACTION_FIELDS))
                else:
                    run.grids[side] = _json(msg.data)
    except (BagError, InspectError):
        raise
    except Exception as exc:  # noqa: BLE001 - unreadable bag: name the path and the reason
        raise BagError(f"{path}: cannot be read as a rosbag2 MCAP bag ({type(exc).__name__}: {exc})") from exc
    # a run that stops on a step that did not converge (eq. 22) publishes that step's last state
    # with converged = 0: it is not a converged step, and is reported apart from them
    finished = converged_by_step(states)
    run.states = [r for r in finished if r.get("converged", 1.0) >= 0.5]
    run.failed_states = [r for r in finished if r.get("converged", 1.0) < 0.5]
    done = {int(r["step"]) for r in run.states}
    for s in SIDES:
        run.n_reaction_msgs[s] = len(reactions[s])
        run.unconverged_solves[s] = sorted({(int(r["step"]), int(r["iteration"])) for r in reactions[s]
                                            if r.get("converged", 1.0) < 0.5})
        # only steps with a converged state: a failed step's, or an interrupted step's, last
        # exchange is a trial of the dynamics, not a converged reaction
        run.reactions[s] = [r for r in converged_by_step(reactions[s]) if int(r["step"]) in done]
    cfg = config_from_run_info(run.run_info, run.config_errors) if run.run_info else None
    run.config_from_bag = cfg is not None
    run.config = cfg if cfg is not None else Config()
    if not run.states:
        raise InspectError(f"{path}: no converged state on {layouts.STATE} (nothing to inspect)")
    return run


def _json(text):
    try:
        out = json.loads(text)
    except (TypeError, ValueError):
        return {"_text": text}
    return out if isinstance(out, dict) else {"_value": out}


def _cdr_header_stamp_ns(data) -> int | None:
    """Header stamp of a CDR message that starts with std_msgs/Header (Image), undecoded."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    order = "<" if data[1] == 1 else ">"
    sec = int(np.frombuffer(bytes(data[4:8]), dtype=np.dtype(f"{order}i4"))[0])
    nsec = int(np.frombuffer(bytes(data[8:12]), dtype=np.dtype(f"{order}u4"))[0])
    return sec * 1_000_000_000 + nsec


def read_fields(bag_path, sides, leaves, times_s, tol_s: float, origin_s: float = SIM_TIME_ORIGIN_S):
    """{side: {leaf: {time_s: array (nx, ny)}}} of the field images nearest the wanted times.

    One pass over the bag.  Images are matched by header stamp (simulated time =
    ``origin_s`` + time_s) within ``tol_s``, read from the CDR bytes so that only the matched
    images are decoded; the full-precision ``*_f64`` arrays are preferred when recorded.
    """
    from rosbags.typesys import Stores, get_typestore

    ts_store = get_typestore(Stores.ROS2_JAZZY)
    want = sorted(set(float(t) for t in times_s))
    out = {side: {leaf: {} for leaf in leaves} for side in sides}
    best = {}  # (side, leaf, t) -> (dt, is_f64)
    topics = {}
    for side in sides:
        for leaf in leaves:
            topics[layouts.side_topic(side, leaf)] = (side, leaf, False)
            topics[layouts.side_topic(side, leaf + "_f64")] = (side, leaf, True)
    for topic, typ, ts, data in iter_messages(bag_path, set(topics), raw=True):
        side, leaf, is_f64 = topics[topic]
        msg = None
        if is_f64:
            msg = ts_store.deserialize_cdr(bytes(data), typ)
            d = msg.layout.dim
            tags = dict(kv.split("=", 1) for kv in d[2].label.split(";") if "=" in kv) if len(d) > 2 else {}
            t = float(tags.get("time_s", ts * 1e-9 - origin_s))
        else:
            ns = _cdr_header_stamp_ns(data)
            if ns is None:
                msg = ts_store.deserialize_cdr(bytes(data), typ)
                ns = stamp_ns(msg.header.stamp)
            t = ns * 1e-9 - origin_s
        for tw in want:
            dt = abs(t - tw)
            if dt > tol_s:
                continue
            prev = best.get((side, leaf, tw))
            if prev is not None and ((prev[1] and not is_f64) or (prev[1] == is_f64 and prev[0] <= dt)):
                continue
            if msg is None:
                msg = ts_store.deserialize_cdr(bytes(data), typ)
            if is_f64:
                nx, ny = int(msg.layout.dim[0].size), int(msg.layout.dim[1].size)
                arr = np.asarray(msg.data, dtype=float).reshape(nx, ny).copy()
            else:
                arr = image_to_array(msg)
            best[(side, leaf, tw)] = (dt, is_f64)
            out[side][leaf][tw] = arr
    return out


# ============================================================================ physics helpers
def roelands_alpha(eta0_Pa_s: float, z: float) -> float:
    """Roelands-equivalent pressure-viscosity coefficient at p = 0 (1/Pa).

    d ln(eta)/dp at p = 0 of eta0 exp{(ln eta0 + 9.67)[-1 + (1 + p/p0)^Z]}:
    alpha = Z (ln eta0 + 9.67) / p0, p0 = 1.96e8 Pa (the pressure-viscosity coefficient that
    matches Roelands at low pressure, as Hamrock uses it to define G = alpha E').
    """
    return z * (math.log(eta0_Pa_s) + ROELANDS_LN_ETA_INF) * ROELANDS_P0_INV_Pa


def roelands_viscosity_ratio(p_Pa: float, eta0_Pa_s: float, z: float) -> float:
    """eta(p)/eta0 of the Roelands law the solver uses (seed eq. 19 with Z; p < 0 taken as 0)."""
    p = max(float(p_Pa), 0.0)
    return math.exp((math.log(eta0_Pa_s) + ROELANDS_LN_ETA_INF) * (-1.0 + (1.0 + ROELANDS_P0_INV_Pa * p) ** z))


def field_checks(p, h, d, x_m, ranges: dict, cfg: Config) -> list:
    """A posteriori regime indicators of one side's fields at one step, per contact.

    Rows of the contact's axial range ``[lo, hi]`` (``contacts_axial_range_m`` of the grid):
    h_min (m), max |deflection| (m), their ratio (elastic deformation against the film),
    p_max (Pa) and eta(p_max)/eta0 (Roelands: how much the peak pressure thickens the oil).
    """
    out = []
    for c in layouts.CONTACTS:
        if c not in ranges:
            continue
        lo, hi = ranges[c]
        rows = (x_m >= lo - 1e-12) & (x_m <= hi + 1e-12)
        if not rows.any():
            continue
        r = {"contact": c}
        r["h_min_m"] = float(np.nanmin(h[rows])) if h is not None else float("nan")
        r["deflection_max_m"] = float(np.nanmax(np.abs(d[rows]))) if d is not None else float("nan")
        r["deflection_over_film"] = (r["deflection_max_m"] / r["h_min_m"]
                                     if h is not None and d is not None and r["h_min_m"] > 0 else float("nan"))
        r["p_max_Pa"] = float(np.nanmax(p[rows])) if p is not None else float("nan")
        r["viscosity_ratio"] = (roelands_viscosity_ratio(r["p_max_Pa"], cfg.lubricant.viscosity_Pa_s,
                                                         cfg.lubricant.roelands_z)
                                if p is not None else float("nan"))
        out.append(r)
    return out


def displacement_volume_m3(cfg: Config) -> float:
    """V_d = pi/4 * bore^2 * stroke, stroke = 2 * crank radius (one cylinder)."""
    return math.pi / 4.0 * cfg.engine.cylinder_bore_m ** 2 * 2.0 * cfg.engine.crank_radius_m


def contact_geometry(cfg: Config, contact: str):
    """(R_m, L_m): radius of curvature in the sliding (axial) direction and loaded length.

    Skirt: R = barrel radius R_x (eq. 17).  Rings: crowned face of width w and crown height c,
    R = (w/2)^2 / (2 c).  L = arc of one side at the bore radius, (arc_rad) * bore / 2.
    """
    length = cfg.skirt.arc_rad * cfg.engine.cylinder_bore_m / 2.0
    if contact == "skirt":
        return cfg.skirt.barrel_radius_m, length
    ring = cfg.rings.oil_control if contact == "oil_ring" else cfg.rings.compression
    return (ring.width_m / 2.0) ** 2 / (2.0 * ring.crown_height_m), length


def regime_groups(load_N, u_m_s, R_m, L_m, eta0_Pa_s, alpha_1_Pa, E_red_Pa):
    """(g_V, g_E) of a rectangular conjunction (Johnson 1970; Hamrock's form).

    w' = load / L, W' = w'/(E' R), U = eta0 u / (E' R), G = alpha E';
    g_V = G W'^(3/2) / U^(1/2) = alpha w'^(3/2) / (R (eta0 u)^(1/2)),
    g_E = W' / U^(1/2)         = w' / (E' eta0 u R)^(1/2).
    u is the mean entrainment speed (u_piston + u_liner)/2.  NaN for u <= 0 or load <= 0.
    """
    load_N, u_m_s = float(load_N), abs(float(u_m_s))
    if not (load_N > 0 and u_m_s > 0) or not all(math.isfinite(v) for v in (load_N, u_m_s)):
        return float("nan"), float("nan")
    w = load_N / L_m
    W = w / (E_red_Pa * R_m)
    U = eta0_Pa_s * u_m_s / (E_red_Pa * R_m)
    G = alpha_1_Pa * E_red_Pa
    return G * W ** 1.5 / math.sqrt(U), W / math.sqrt(U)


# Film parameter g_H = H W'/U = h w' / (eta0 u R) of the four limiting regimes (Hamrock,
# rectangular conjunctions): IR Martin, VR Blok, IE Herrebrugh, VE Dowson-Higginson form.
G_H_IR = 4.9
G_V_PIEZO = (G_H_IR / 1.66) ** 1.5  # 1.66 g_V^(2/3) = 4.9  ->  g_V = 5.07
G_E_ELASTIC = (G_H_IR / 2.45) ** (1 / 0.8)  # 2.45 g_E^0.8 = 4.9  ->  g_E = 2.38

REGIMES = {"IR": "iso-viscous rigid", "VR": "piezo-viscous rigid",
           "IE": "iso-viscous elastic", "VE": "piezo-viscous elastic"}


def classify_regime(g_V: float, g_E: float) -> str:
    """'IR', 'VR', 'IE', 'VE' (or '' when the groups are undefined).

    Piezo-viscous when the rigid piezo-viscous film (Blok, g_H = 1.66 g_V^(2/3)) exceeds the
    iso-viscous rigid one (Martin, g_H = 4.9): g_V > 5.07.  Elastic when the iso-viscous
    elastic film (Herrebrugh, g_H = 2.45 g_E^0.8) exceeds it: g_E > 2.38.  The two boundaries
    of the IR corner of the regime map are kept as the dividing lines of the whole map.
    """
    if not (math.isfinite(g_V) and math.isfinite(g_E)):
        return ""
    piezo, elastic = g_V > G_V_PIEZO, g_E > G_E_ELASTIC
    return ("V" if piezo else "I") + ("E" if elastic else "R")


# ============================================================================ summary
def _contact_load_key(rec: dict, contact: str) -> str:
    for k in (f"{contact}_share_load_N", f"{contact}_load_N"):
        if k in rec:
            return k
    raise InspectError(f"reaction record has no load field for {contact}")


def _friction_power_key(rec: dict, contact: str | None):
    cands = [f"{contact}_friction_power_W"] if contact else ["friction_power_W"]
    for k in cands:
        if k in rec:
            return k
    return None


def _states_by_step(run: Run) -> dict:
    return {int(s["step"]): s for s in run.states}


def window_friction(recs, key) -> tuple:
    """(mean power W, work J, duration s) of |P| over the records' time_s (trapezoid)."""
    t = np.array([r["time_s"] for r in recs], dtype=float)
    p = np.abs(np.array([r[key] for r in recs], dtype=float))
    if len(t) == 0:
        return float("nan"), float("nan"), 0.0
    if len(t) == 1:
        return float(p[0]), 0.0, 0.0
    work = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))
    dur = float(t[-1] - t[0])
    return work / dur, work, dur


def summarize(run: Run) -> list:
    """Rows (dicts, SI) per side and contact, plus a friction row per side and for both sides."""
    cfg = run.config
    eta0 = cfg.lubricant.viscosity_Pa_s
    alpha = roelands_alpha(eta0, cfg.lubricant.roelands_z)
    E_red = cfg.elastic.reduced_modulus_Pa
    V_d = displacement_volume_m3(cfg)
    st = _states_by_step(run)
    rows = []
    total_work, total_dur = 0.0, 0.0
    for side in run.sides:
        recs = run.reactions[side]
        for contact in layouts.CONTACTS:
            film = np.array([r[f"{contact}_min_film_m"] for r in recs])
            lkey = _contact_load_key(recs[0], contact)
            load = np.array([r[lkey] for r in recs])
            pk = np.array([r[f"{contact}_peak_pressure_Pa"] for r in recs])
            i_min = int(np.nanargmin(film)) if np.isfinite(film).any() else 0
            i_load = int(np.nanargmax(load)) if np.isfinite(load).any() else 0
            R, L = contact_geometry(cfg, contact)
            regimes, groups = [], []
            for r in recs:
                s = st.get(int(r["step"]))
                u = abs(s["x_dot_m_s"]) / 2.0 if s is not None else float("nan")
                if not (u >= REVERSAL_SPEED_M_S):
                    regimes.append("")
                    groups.append((float("nan"), float("nan")))
                    continue
                gv, ge = regime_groups(r[lkey], u, R, L, eta0, alpha, E_red)
                groups.append((gv, ge))
                regimes.append(classify_regime(gv, ge))
            classified = [x for x in regimes if x]
            share = {k: classified.count(k) / len(classified) for k in REGIMES if classified.count(k)}
            row = {
                "side": side, "contact": contact,
                "min_film_m": float(film[i_min]),
                "crank_angle_at_min_film_rad": float(recs[i_min]["crank_angle_rad"]),
                "peak_pressure_Pa": float(np.nanmax(pk)) if np.isfinite(pk).any() else float("nan"),
                "peak_load_N": float(load[i_load]),
                "crank_angle_at_peak_load_rad": float(recs[i_load]["crank_angle_rad"]),
                "g_V_at_peak_load": groups[i_load][0], "g_E_at_peak_load": groups[i_load][1],
                "regime_at_peak_load": regimes[i_load],
                "regime_share": share,
                "regime": max(share, key=share.get) if share else "",
                "mean_friction_power_W": float("nan"), "friction_work_J": float("nan"),
                "fmep_Pa": float("nan"),
            }
            fkey = _friction_power_key(recs[0], contact)
            if fkey:
                mean_p, work, _ = window_friction(recs, fkey)
                row.update(mean_friction_power_W=mean_p, friction_work_J=work, fmep_Pa=work / V_d)
            rows.append(row)
        fkey = _friction_power_key(recs[0], None)
        if fkey:
            mean_p, work, dur = window_friction(recs, fkey)
            total_work += work
            total_dur = max(total_dur, dur)
            rows.append({"side": side, "contact": "all", "mean_friction_power_W": mean_p,
                         "friction_work_J": work, "fmep_Pa": work / V_d})
    if len(run.sides) > 1 and any(r["contact"] == "all" for r in rows):
        sums = [r for r in rows if r["contact"] == "all"]
        rows.append({"side": "both", "contact": "all",
                     "mean_friction_power_W": sum(r["mean_friction_power_W"] for r in sums),
                     "friction_work_J": sum(r["friction_work_J"] for r in sums),
                     "fmep_Pa": sum(r["fmep_Pa"] for r in sums)})
    return rows


def _fmt(v, scale=1.0, nd=2):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v * scale:.{nd}f}"


TABLE_COLUMNS = (
    ("side", 6), ("contact", 17), ("min film [um]", 13), ("at [deg]", 9), ("peak p [MPa]", 12),
    ("peak load [N]", 13), ("at [deg]", 9), ("P_f mean [W]", 12), ("FMEP [kPa]", 10),
    ("regime (share of steps)", 30), ("@peak load", 10), ("g_V", 8), ("g_E", 8),
)


def table_lines(rows) -> list:
    """The summary table as text lines (degrees, um, MPa, kPa for reading only)."""
    head = " ".join(f"{name:>{w}}" if i > 1 else f"{name:<{w}}" for i, (name, w) in enumerate(TABLE_COLUMNS))
    lines = [head, "-" * len(head)]
    for r in rows:
        share = r.get("regime_share") or {}
        reg = ", ".join(f"{k} {100 * v:.0f}%" for k, v in sorted(share.items(), key=lambda kv: -kv[1]))
        contact = CONTACT_TITLES.get(r["contact"], "all contacts" if r["contact"] == "all" else r["contact"])
        vals = [
            r["side"], contact,
            _fmt(r.get("min_film_m"), 1e6, 3),
            _fmt(_deg(r.get("crank_angle_at_min_film_rad")), 1, 1),
            _fmt(r.get("peak_pressure_Pa"), 1e-6, 3),
            _fmt(r.get("peak_load_N"), 1, 1),
            _fmt(_deg(r.get("crank_angle_at_peak_load_rad")), 1, 1),
            _fmt(r.get("mean_friction_power_W"), 1, 2),
            _fmt(r.get("fmep_Pa"), 1e-3, 3),
            reg if r["contact"] != "all" else "",
            r.get("regime_at_peak_load", "") or ("-" if r["contact"] != "all" else ""),
            _sci(r.get("g_V_at_peak_load")) if r["contact"] != "all" else "",
            _sci(r.get("g_E_at_peak_load")) if r["contact"] != "all" else "",
        ]
        lines.append(" ".join(f"{v:>{w}}" if i > 1 else f"{v:<{w}}"
                              for i, (v, (_n, w)) in enumerate(zip(vals, TABLE_COLUMNS))))
    return lines


def _sci(v):
    return "-" if v is None or not math.isfinite(v) else f"{v:.1e}"


def _deg(rad):
    return None if rad is None else math.degrees(rad)


# ============================================================================ time series
def timeseries_columns(run: Run) -> dict:
    """Ordered {column name with unit: numpy array} over the converged steps (SI; angle in deg)."""
    steps = [int(s["step"]) for s in run.states]
    g = lambda key: np.array([s.get(key, np.nan) for s in run.states], dtype=float)  # noqa: E731
    cols = {
        "step": np.array(steps, dtype=float),
        "time_s": g("time_s"),
        "crank_angle_deg": np.degrees(g("crank_angle_rad")),
        "x_dot_m_s": g("x_dot_m_s"),
        "e_t_m": g("e_t_m"),
        "e_b_m": g("e_b_m"),
        "tilt_rad": g("tilt_rad"),
        "gas_pressure_Pa": g("gas_pressure_Pa"),
        "gas_force_N": g("gas_force_N"),
        "side_force_N": g("side_force_N"),
        "reaction_force_N": g("reaction_force_N"),
        "reaction_moment_Nm": g("reaction_moment_Nm"),
        "friction_N": g("friction_N"),
    }
    for side in run.sides:
        by = {int(r["step"]): r for r in run.reactions[side]}

        def rc(key, by=by):
            return np.array([by[s][key] if s in by and key in by[s] else np.nan for s in steps], dtype=float)

        cols[f"{side}_force_z_N"] = rc("force_z_N")
        cols[f"{side}_moment_Nm"] = rc("moment_Nm")
        cols[f"{side}_friction_N"] = rc("friction_N")
        cols[f"{side}_friction_power_W"] = rc("friction_power_W")
        cols[f"{side}_load_N"] = rc("load_N")
        cols[f"{side}_min_film_m"] = rc("min_film_m")
        for c in layouts.CONTACTS:
            cols[f"{side}_{c}_min_film_m"] = rc(f"{c}_min_film_m")
        for c in layouts.CONTACTS:
            cols[f"{side}_{c}_peak_pressure_Pa"] = rc(f"{c}_peak_pressure_Pa")
        for c in layouts.CONTACTS:
            key = f"{c}_share_load_N" if f"{c}_share_load_N" in layouts.REACTION_FIELDS else f"{c}_load_N"
            cols[f"{side}_{c}_load_N"] = rc(key)
    return cols


def write_csv(path: Path, cols: dict):
    names = list(cols)
    n = len(next(iter(cols.values()))) if cols else 0
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for i in range(n):
            w.writerow([_csv_val(cols[k][i], k) for k in names])


def _csv_val(v, name):
    v = float(v)
    if name == "step" and math.isfinite(v):
        return str(int(v))
    return repr(v) if math.isfinite(v) else "nan"


def write_summary_csv(path: Path, rows):
    names = ["side", "contact", "min_film_m", "crank_angle_at_min_film_deg", "peak_pressure_Pa",
             "peak_load_N", "crank_angle_at_peak_load_deg", "mean_friction_power_W", "friction_work_J",
             "fmep_Pa", "g_V_at_peak_load", "g_E_at_peak_load", "regime_at_peak_load", "regime"]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for r in rows:
            out = []
            for k in names:
                if k.endswith("_deg"):
                    v = r.get(k[:-4] + "_rad")
                    out.append("" if v is None else repr(math.degrees(v)))
                else:
                    v = r.get(k, "")
                    out.append(repr(v) if isinstance(v, float) else str(v))
            w.writerow(out)


# ============================================================================ field steps
def pick_field_steps(run: Run) -> dict:
    """{'tdc': state, 'max_combustion': state}: closest to 0 deg and to the gas-pressure peak.

    The gas-pressure peak is the recorded step of highest gas_pressure_Pa; without a usable
    gas pressure, the step closest to config gas.peak_angle_deg (11 deg ATDC).
    """
    ang = np.array([s["crank_angle_rad"] for s in run.states])
    out = {"tdc": run.states[int(np.argmin(np.abs(ang)))]}
    pg = np.array([s.get("gas_pressure_Pa", np.nan) for s in run.states], dtype=float)
    if np.isfinite(pg).any() and np.nanmax(pg) > 0:
        out["max_combustion"] = run.states[int(np.nanargmax(pg))]
    else:
        target = math.radians(run.config.gas.peak_angle_deg)
        out["max_combustion"] = run.states[int(np.argmin(np.abs(ang - target)))]
    return out


def grid_axes(grid_msg: dict, nx: int, ny: int):
    """(x_m (nx,), y_m (ny,)) of a field array: axial position from the skirt bottom and
    circumferential arc length (centred on the thrust axis).

    ``grid_msg`` is the /lubrication/<side>/grid JSON: the solver grid under ``grid`` (nx, ny,
    dx_m, dy_m, x0_m, y0_m) and the published image under ``image`` (height, width,
    row_spacing_m, col_spacing_m: the images may be decimated by a stride).  A flat message
    with the grid keys at the top level is read too.  The spacing is the one whose node count
    matches the array; without a match, node indices are returned.
    """
    g = grid_msg.get("grid") if isinstance(grid_msg.get("grid"), dict) else grid_msg
    img = grid_msg.get("image") if isinstance(grid_msg.get("image"), dict) else {}

    def ax(n, count_g, d_g, count_i, d_i, o_key):
        o = float(img.get(o_key, g.get(o_key, 0.0)) or 0.0)
        for count, d in ((g.get(count_g), g.get(d_g)), (img.get(count_i), img.get(d_i))):
            if count == n and isinstance(d, (int, float)) and d > 0:
                return o + float(d) * np.arange(n)
        return np.arange(n, dtype=float)

    return (ax(nx, "nx", "dx_m", "height", "row_spacing_m", "x0_m"),
            ax(ny, "ny", "dy_m", "width", "col_spacing_m", "y0_m"))


def _orient(arr, grid_msg):
    """Transpose a field that arrives as (ny, nx) instead of (nx, ny) rows = axial."""
    if arr is None:
        return None
    g = grid_msg.get("grid") if isinstance(grid_msg.get("grid"), dict) else grid_msg
    img = grid_msg.get("image") if isinstance(grid_msg.get("image"), dict) else {}
    rows = {g.get("nx"), img.get("height")} - {None}
    cols = {g.get("ny"), img.get("width")} - {None}
    if rows and arr.shape[0] not in rows and arr.shape[0] in cols and arr.shape[1] in rows:
        return arr.T
    return arr


def contact_ranges(grid: dict) -> dict:
    """{contact: (x_lo_m, x_hi_m)} from the grid JSON, wherever it keeps them."""
    def find(obj):
        if isinstance(obj, dict):
            if any(c in obj for c in layouts.CONTACTS):
                got = {}
                for c in layouts.CONTACTS:
                    v = obj.get(c)
                    if isinstance(v, dict):
                        lo = next((v[k] for k in v if k.startswith(("x_lo", "lo", "start", "x0", "min"))), None)
                        hi = next((v[k] for k in v if k.startswith(("x_hi", "hi", "end", "x1", "max"))), None)
                        v = (lo, hi)
                    if isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v):
                        got[c] = (float(v[0]), float(v[1]))
                if got:
                    return got
            for v in obj.values():
                r = find(v)
                if r:
                    return r
        return {}
    return find(grid)


# ============================================================================ plots
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _log_if_positive(ax):
    """Log y axis when the plotted data has positive values (a film of 0 cannot be shown)."""
    ys = [np.asarray(line.get_ydata(), dtype=float) for line in ax.get_lines()]
    if any(np.any(np.isfinite(y) & (y > 0)) for y in ys):
        ax.set_yscale("log")


def _legend(ax):
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def plot_secondary_motion(cols, path):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    th = cols["crank_angle_deg"]
    a1.plot(th, cols["e_t_m"] * 1e6, label="e_t (top)")
    a1.plot(th, cols["e_b_m"] * 1e6, label="e_b (bottom)")
    a1.set_ylabel("e [um] (+: major side)")
    a1.legend()
    a1.grid(True, alpha=0.3)
    a2.plot(th, cols["tilt_rad"] * 1e3, color="C2")
    a2.set_ylabel("tilt beta [mrad]")
    a2.set_xlabel("crank angle [deg] (0 = firing TDC)")
    a2.grid(True, alpha=0.3)
    fig.suptitle("Piston secondary motion")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_reactions(cols, sides, path):
    plt = _plt()
    fig, (a1, a2, a3) = plt.subplots(3, 1, sharex=True, figsize=(8, 8))
    th = cols["crank_angle_deg"]
    for s in sides:
        a1.plot(th, cols[f"{s}_force_z_N"], label=f"{s} force_z")
        a1.plot(th, cols[f"{s}_load_N"], "--", label=f"{s} load |integral p dA|")
        a2.plot(th, cols[f"{s}_moment_Nm"], label=f"{s}")
        a3.plot(th, cols[f"{s}_friction_N"], label=f"{s}")
    a1.plot(th, cols["side_force_N"], "k:", label="side force (dynamics)")
    a1.set_ylabel("force [N]")
    a2.set_ylabel("moment about pin [N m]")
    a3.set_ylabel("friction force (+x) [N]")
    a3.set_xlabel("crank angle [deg] (0 = firing TDC)")
    for a in (a1, a2, a3):
        a.grid(True, alpha=0.3)
        _legend(a)
    fig.suptitle("Film reactions on the piston")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_min_films(cols, sides, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    th = cols["crank_angle_deg"]
    for s, ls in zip(sides, ("-", "--")):
        for i, c in enumerate(layouts.CONTACTS):
            y = cols[f"{s}_{c}_min_film_m"] * 1e6
            ax.plot(th, y, ls, color=f"C{i}", label=f"{s} {CONTACT_TITLES[c]}")
    _log_if_positive(ax)
    ax.set_xlabel("crank angle [deg] (0 = firing TDC)")
    ax.set_ylabel("minimum film thickness [um]")
    ax.grid(True, which="both", alpha=0.3)
    _legend(ax)
    ax.set_title("Minimum film per contact")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_pressure_map(p, x, y, title, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    m = ax.pcolormesh(y * 1e3, x * 1e3, p * 1e-6, shading="auto", cmap="viridis")
    fig.colorbar(m, ax=ax, label="pressure [MPa]")
    ax.set_xlabel("circumferential position [mm]")
    ax.set_ylabel("axial position from skirt bottom [mm]")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_pressure_surface(p, x, y, title, path, max_nodes=120):
    plt = _plt()
    si = max(1, len(x) // max_nodes)
    sj = max(1, len(y) // max_nodes)
    X, Y = np.meshgrid(x[::si] * 1e3, y[::sj] * 1e3, indexing="ij")
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(111, projection="3d")
    ax.plot_surface(Y, X, p[::si, ::sj] * 1e-6, cmap="viridis", linewidth=0)
    ax.set_xlabel("circumferential [mm]")
    ax.set_ylabel("axial from skirt bottom [mm]")
    ax.set_zlabel("pressure [MPa]")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_central_lines(lines, ylabel, scale, title, path, ranges=None, logy=False):
    """lines: list of (label, x_m, values)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, x, v in lines:
        ax.plot(x * 1e3, v * scale, label=label)
    for c, (lo, hi) in (ranges or {}).items():
        ax.axvspan(lo * 1e3, hi * 1e3, alpha=0.08, color="k")
        ax.text(0.5 * (lo + hi) * 1e3, 1.0, SHORT_TITLES.get(c, c), transform=ax.get_xaxis_transform(),
                ha="center", va="bottom", fontsize=7)
    if logy:
        _log_if_positive(ax)
    ax.set_xlabel("axial position from skirt bottom [mm]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, pad=14)
    ax.grid(True, alpha=0.3)
    _legend(ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_field_outputs(run: Run, out: Path, log=lambda _text: None):
    """Pressure maps / surface, central pressure and film lines at TDC and max combustion.

    Returns (files written, field-check rows: ``field_checks`` per side and step).
    """
    written, checks = [], []
    picks = pick_field_steps(run)
    times = {k: s["time_s"] for k, s in picks.items()}
    t_all = np.array([s["time_s"] for s in run.states])
    tol = 0.5 * float(np.min(np.diff(t_all))) if len(t_all) > 1 else 1e-6
    central = {k: {"pressure": [], "film": []} for k in picks}
    ranges = {}
    origin = run.run_info.get("sim_time_origin_s", SIM_TIME_ORIGIN_S)
    origin = float(origin) if isinstance(origin, (int, float)) else SIM_TIME_ORIGIN_S
    all_fields = read_fields(run.path, SIDES, ("pressure", "film", "deflection"), times.values(), tol, origin)
    for side in SIDES:
        fields = all_fields[side]
        grid = run.grids.get(side, {})
        ranges = ranges or contact_ranges(grid)
        for key, t in times.items():
            deg = math.degrees(picks[key]["crank_angle_rad"])
            what = "TDC" if key == "tdc" else "maximum combustion"
            p = fields["pressure"].get(t)
            h = fields["film"].get(t)
            if p is None and h is None:
                continue
            p, h = _orient(p, grid), _orient(h, grid)
            d = _orient(fields["deflection"].get(t), grid)
            ref = p if p is not None else h
            nx, ny = ref.shape
            x, y = grid_axes(grid, nx, ny)
            jc = ny // 2
            if d is not None and d.shape != ref.shape:
                d = None
            for r in field_checks(p, h, d, x, ranges, run.config):
                checks.append({"side": side, "at": key, "crank_angle_deg": deg, **r})
            if p is not None:
                f = out / f"pressure_map_{side}_{key}.png"
                plot_pressure_map(p, x, y, f"Pressure, {side} thrust side, {what} ({deg:.1f} deg)", f)
                written.append(f)
                if side == "major":
                    f = out / f"pressure_surface_{side}_{key}.png"
                    plot_pressure_surface(p, x, y, f"Pressure, {side} side, {what} ({deg:.1f} deg)", f)
                    written.append(f)
                central[key]["pressure"].append((f"{side}", x, p[:, jc]))
            if h is not None:
                central[key]["film"].append((f"{side}", x, h[:, jc]))
    for key, d in central.items():
        deg = math.degrees(picks[key]["crank_angle_rad"])
        what = "TDC" if key == "tdc" else "maximum combustion"
        if d["pressure"]:
            f = out / f"central_pressure_{key}.png"
            plot_central_lines(d["pressure"], "pressure [MPa]", 1e-6,
                               f"Central pressure line (mid-arc), {what}, {deg:.1f} deg", f, ranges)
            written.append(f)
            _write_lines_csv(out / f"central_pressure_{key}.csv", d["pressure"], "pressure_Pa")
            written.append(out / f"central_pressure_{key}.csv")
        if d["film"]:
            f = out / f"central_film_{key}.png"
            plot_central_lines(d["film"], "film thickness [um]", 1e6,
                               f"Central film line (mid-arc), {what}, {deg:.1f} deg", f, ranges, logy=True)
            written.append(f)
            _write_lines_csv(out / f"central_film_{key}.csv", d["film"], "film_m")
            written.append(out / f"central_film_{key}.csv")
        if not d["pressure"] and not d["film"]:
            log(f"note: no pressure/film image recorded at {what} ({deg:.1f} deg); field plots skipped")
    if checks:
        f = out / "field_checks.csv"
        names = ["side", "at", "crank_angle_deg", "contact", "h_min_m", "deflection_max_m",
                 "deflection_over_film", "p_max_Pa", "viscosity_ratio"]
        with open(f, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            for r in checks:
                w.writerow([repr(r[k]) if isinstance(r[k], float) else r[k] for k in names])
        written.append(f)
    return written, checks


def _write_lines_csv(path, lines, unit_name):
    cols = {"axial_position_m": lines[0][1]}
    for label, x, v in lines:
        if len(x) == len(cols["axial_position_m"]):
            cols[f"{label}_{unit_name}"] = v
    write_csv(path, cols)


# ============================================================================ main
def inspect_bag(bag_path, out_dir=None, log=None) -> dict:
    """Read, summarize, write CSV/PNG; returns {'run', 'rows', 'files', 'out', 'notes'}.

    ``log`` (optional callable) also receives each note as it arises.
    """
    notes = []

    def note(text):
        notes.append(text)
        if log is not None:
            log(text)

    run = read_run(bag_path)
    for side in SIDES:
        if not run.reactions.get(side):
            note(f"note: no reaction records on {layouts.side_topic(side, 'reaction')}; "
                 f"no {side}-side rows in the table")
    rows = summarize(run)
    out = Path(out_dir) if out_dir else Path(str(run.path).rstrip("/").removesuffix(".mcap") + "_inspect")
    out.mkdir(parents=True, exist_ok=True)
    cols = timeseries_columns(run)
    files = []
    f = out / "timeseries.csv"
    write_csv(f, cols)
    files.append(f)
    f = out / "summary.csv"
    write_summary_csv(f, rows)
    files.append(f)
    for name, fn in (("secondary_motion.png", lambda p: plot_secondary_motion(cols, p)),
                     ("reactions.png", lambda p: plot_reactions(cols, run.sides, p)),
                     ("min_film.png", lambda p: plot_min_films(cols, run.sides, p))):
        fn(out / name)
        files.append(out / name)
    more, checks = write_field_outputs(run, out, log=note)
    files += more
    return {"run": run, "rows": rows, "files": files, "out": out, "notes": notes, "field_checks": checks}


def field_check_lines(checks) -> list:
    """A posteriori indicators at TDC and maximum combustion, one line per side and contact."""
    lines = ["fields at TDC / maximum combustion (a posteriori: deflection against film, "
             "oil thickening at the peak pressure)",
             f"{'side':<6} {'at':<15} {'deg':>6} {'contact':<17} {'h_min [um]':>10} {'defl max [um]':>13} "
             f"{'defl/h_min':>10} {'p_max [MPa]':>11} {'eta/eta0':>9}"]
    for r in checks:
        lines.append(f"{r['side']:<6} {r['at']:<15} {r['crank_angle_deg']:>6.1f} "
                     f"{CONTACT_TITLES.get(r['contact'], r['contact']):<17} {_fmt(r['h_min_m'], 1e6, 3):>10} "
                     f"{_fmt(r['deflection_max_m'], 1e6, 3):>13} {_fmt(r['deflection_over_film'], 1, 3):>10} "
                     f"{_fmt(r['p_max_Pa'], 1e-6, 3):>11} {_fmt(r['viscosity_ratio'], 1, 3):>9}")
    return lines


def header_lines(run: Run) -> list:
    cols_deg = [math.degrees(s["crank_angle_rad"]) for s in run.states]
    lines = [f"bag: {run.path}"]
    ver = run.run_info.get("version") or run.run_info.get("package_version")
    if ver:
        lines.append(f"pistontribo_ros version: {ver}")
    lines.append(f"converged steps: {len(run.states)} ({cols_deg[0]:.1f} .. {cols_deg[-1]:.1f} deg), "
                 f"trial states: {run.n_trial_states}, reaction messages: "
                 + ", ".join(f"{s} {run.n_reaction_msgs.get(s, 0)}" for s in SIDES))
    for r in run.failed_states:
        lines.append(f"not converged: step {int(r['step'])} ({math.degrees(r['crank_angle_rad']):.1f} deg) after "
                     f"{int(r['iteration'])} iterations (eq. 22); left out of the tables, the time series "
                     f"and the plots")
    for s in SIDES:
        bad = run.unconverged_solves.get(s) or []
        if bad:
            lines.append(f"{s} side: {len(bad)} solve(s) did not converge ({layouts.exchanges_text(bad)}); the "
                         f"dynamics iterated on with their reactions")
    if run.status:
        st = run.status.get("state", "?")
        why = run.status.get("reason") or run.status.get("error") or run.status.get("message") or ""
        lines.append(f"run status: {st}" + (f" ({why})" if why else ""))
    if run.stats.get("truncated") or not run.stats.get("complete", True):
        why = run.stats.get("error") or "no MCAP footer"
        lines.append(f"note: bag is truncated (recorder stopped early); read up to the last complete "
                     f"record [{why}]")
    if not run.config_from_bag:
        why = (f"its params text was rejected ({run.config_errors[0]})" if run.config_errors
               else "no params file in it")
        lines.append(f"note: /pistontribo/run_info: {why}; package defaults used for V_d and regimes")
    cfg = run.config
    lines.append(f"V_d = pi/4 bore^2 * 2 r = {displacement_volume_m3(cfg) * 1e6:.2f} cm^3; "
                 f"alpha (Roelands-equivalent) = {roelands_alpha(cfg.lubricant.viscosity_Pa_s, cfg.lubricant.roelands_z):.3e} 1/Pa; "
                 f"E' = {cfg.elastic.reduced_modulus_Pa * 1e-9:.1f} GPa")
    return lines


def build_parser():
    p = argparse.ArgumentParser(
        prog="pistontribo inspect",
        description="Summarize a pistontribo bag: table per side and contact, CSV time series, PNG plots.")
    p.add_argument("bag", help="rosbag2 directory (metadata.yaml + .mcap) or .mcap file; a truncated bag is read as far as it goes")
    p.add_argument("--out", default=None, help="output directory for CSV/PNG (default: BAG_inspect next to the bag)")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        res = inspect_bag(args.bag, args.out)
    except BagError as exc:
        print(f"pistontribo inspect: error: {exc}", file=sys.stderr)
        return 2
    except InspectError as exc:
        print(f"pistontribo inspect: error: {exc}", file=sys.stderr)
        return 2
    try:
        for line in report_lines(res):
            print(line)
        sys.stdout.flush()
    except BrokenPipeError:  # output piped into `head` & co.: the files are written anyway
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


def report_lines(res) -> list:
    """Everything ``main`` prints after a successful inspect."""
    lines = header_lines(res["run"]) + [""] + table_lines(res["rows"]) + [""]
    if res["field_checks"]:
        lines += field_check_lines(res["field_checks"]) + [""]
    lines += list(res["notes"])
    lines.append("regimes: IR iso-viscous rigid, VR piezo-viscous rigid, IE iso-viscous elastic, "
                 "VE piezo-viscous elastic (Johnson/Hamrock groups; see docs/inspect.md); g_V, g_E at the "
                 "peak-load step; shares over the steps with entrainment speed >= "
                 f"{REVERSAL_SPEED_M_S} m/s (reversal steps are pure squeeze, not classified)")
    lines.append("FMEP contribution = friction work over the window / V_d of one cylinder")
    lines.append(f"wrote {len(res['files'])} files to {res['out']}")
    return lines


if __name__ == "__main__":
    sys.exit(main())
