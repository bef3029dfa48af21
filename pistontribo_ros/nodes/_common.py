"""Parameter plumbing shared by the nodes: core parameters declared from the core's defaults."""

from __future__ import annotations

import yaml
from rcl_interfaces.msg import ParameterDescriptor

from ..core.config import default_flat_dict, from_flat_dict


def declare_core_params(node) -> None:
    """Declare every core parameter (dotted names == params-file keys) with its core default.

    Dynamic typing: a params file may write ``0`` for a float; the core's validation (not the
    ROS type system) then checks type, unit range and cross-constraints, with clear messages.
    """
    for key, default in default_flat_dict().items():
        node.declare_parameter(key, default, ParameterDescriptor(dynamic_typing=True))


def config_from_node(node):
    """Validated core Config from the node's parameters (raises core.errors.ConfigError)."""
    flat = {key: node.get_parameter(key).value for key in default_flat_dict()}
    return from_flat_dict(flat)


def params_yaml_text(flat: dict, extra: dict | None = None) -> str:
    """ROS 2 params-file text (nested under /**: ros__parameters) of a flat dotted dict."""
    nested: dict = {}
    items = dict(flat)
    if extra:
        items.update(extra)
    for key, value in items.items():
        d = nested
        parts = key.split(".")
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = value
    return yaml.safe_dump({"/**": {"ros__parameters": nested}}, sort_keys=False)
