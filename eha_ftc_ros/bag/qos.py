"""QoS profiles as rosbag2 (metadata version 9) stores them: the ``offered_qos_profiles`` YAML.

A list of profiles with string policies (``rmw_qos_*_policy_to_str``) and ``{sec, nsec}``
durations, indented as yaml-cpp writes it.
"""

from __future__ import annotations

from typing import Dict, List

import yaml

__all__ = ["INFINITE_NS", "default_qos_profiles", "dump_yaml", "profile_dict",
           "qos_profiles_to_yaml"]

# rmw enum values -> the strings rmw_qos_*_policy_to_str() gives (metadata version 9).
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
               4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown",
               5: "best_available"}
INFINITE_NS = 9223372036854775807  # RMW_DURATION_INFINITE == {sec 9223372036, nsec 854775807}


def _duration(value) -> Dict[str, int]:
    """rclpy Duration / ns int / {sec, nsec} dict -> {sec, nsec}."""
    if isinstance(value, dict):
        return {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
    ns = getattr(value, "nanoseconds", value)
    ns = int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _policy(value, table: Dict[int, str]) -> str:
    if isinstance(value, str):
        return value.lower()
    return table.get(int(value), "unknown")


def profile_dict(profile) -> Dict:
    """A QoS profile (rclpy QoSProfile or dict) -> rosbag2 version-9 dict."""
    if isinstance(profile, dict):
        get = profile.get
    else:
        def get(key, default=None):
            return getattr(profile, key, default)
    return {
        "history": _policy(get("history", 1), _HISTORY),
        "depth": int(get("depth", 0) or 0),
        "reliability": _policy(get("reliability", 1), _RELIABILITY),
        "durability": _policy(get("durability", 2), _DURABILITY),
        "deadline": _duration(get("deadline", INFINITE_NS)),
        "lifespan": _duration(get("lifespan", INFINITE_NS)),
        "liveliness": _policy(get("liveliness", 1), _LIVELINESS),
        "liveliness_lease_duration": _duration(get("liveliness_lease_duration", INFINITE_NS)),
        "avoid_ros_namespace_conventions": bool(get("avoid_ros_namespace_conventions", False)),
    }


def default_qos_profiles() -> List[Dict]:
    """One profile like rclpy's default publisher: reliable, volatile, keep_last 10."""
    return [profile_dict({"history": 1, "depth": 10, "reliability": 1, "durability": 2})]


def qos_profiles_to_yaml(profiles) -> str:
    """Profiles (list of rclpy QoSProfile / dicts, or None for the default) -> YAML string."""
    if profiles is None:
        profiles = default_qos_profiles()
    data = [profile_dict(p) for p in profiles]
    if not data:
        return ""
    return yaml.dump(data, Dumper=_Rosbag2Dumper, sort_keys=False,
                     default_flow_style=False).rstrip("\n")


class _Rosbag2Dumper(yaml.SafeDumper):
    """Indents block sequences under their key (``key:\\n  - item``) as yaml-cpp does."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


def dump_yaml(data) -> str:
    """YAML text of ``data`` in the block style of rosbag2's ``metadata.yaml``."""
    return yaml.dump(data, Dumper=_Rosbag2Dumper, sort_keys=False, default_flow_style=False)
