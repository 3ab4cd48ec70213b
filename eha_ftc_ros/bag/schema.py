"""Message definitions as rosbag2 stores them in an MCAP schema, from the installed interfaces.

A schema is one per type, named ``pkg/msg/Type``, encoding ``ros2msg``. Its data is the
type's installed ``.msg`` text, followed for each (transitive) dependency by
``"\\n" + "=" * 80 + "\\n" + "MSG: pkg/Type\\n"`` and that dependency's text, exactly as
``rosbag2_cpp::LocalMessageDefinitionSource::get_full_text`` builds it: depth first, each
dependency once, the dependencies of one message in sorted (``std::set``) order, and the name
after ``MSG:`` as the parent ``.msg`` spells it (``std_msgs/Header``). Foxglove's decoder
rejects the other spelling. ``.idl`` (``ros2idl``) is the fallback, as in rosbag2.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import sys
from pathlib import Path
from typing import List, Optional, Tuple

from .errors import BagError

__all__ = ["SEPARATOR", "message_class", "message_definition", "parse_msg_dependencies",
           "type_description_hash"]

SEPARATOR = "=" * 80

PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})


def _split_type_name(type_name: str) -> Tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, 'msg', Type)."""
    parts = type_name.split("/")
    if len(parts) == 2 and all(parts):
        return parts[0], "msg", parts[1]
    if len(parts) == 3 and all(parts):
        return parts[0], parts[1], parts[2]
    raise BagError(f"message type name {type_name!r} is not of the form 'pkg/msg/Type'")


def _share_dirs(package: str) -> List[Path]:
    """Candidate share directories of ``package``: ament index first, then prefixes."""
    dirs: List[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory(package)))
    except Exception:  # not found, or AMENT_PREFIX_PATH unset
        pass
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        candidate = Path(prefix) / "share" / package
        if candidate not in dirs:
            dirs.append(candidate)
    return dirs


def _find_interface_file(package: str, subfolder: str, name: str, ext: str) -> Optional[Path]:
    for share in _share_dirs(package):
        path = share / subfolder / f"{name}{ext}"
        if path.is_file():
            return path
    return None


def _field_base_type(token: str) -> str:
    """Strip array suffix (``[]``, ``[N]``, ``[<=N]``) and string bound (``<=N``)."""
    token = token.split("[", 1)[0]
    token = token.split("<=", 1)[0]
    return token


def parse_msg_dependencies(text: str, package: str) -> List[str]:
    """Non-primitive field types of a ``.msg`` text, as rosbag2 names them, sorted.

    ``Type`` (no package) means ``package/Type``; ``Header`` means ``std_msgs/Header``;
    constants, comments, arrays and bounded strings are handled.
    """
    deps = set()
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        base = _field_base_type(parts[0])
        if not base or base in PRIMITIVE_TYPES:
            continue
        if "/" in base:
            deps.add(base)
        elif base == "Header":
            deps.add("std_msgs/Header")
        else:
            deps.add(f"{package}/{base}")
    return sorted(deps)


def _parse_idl_dependencies(text: str) -> List[str]:
    return sorted(set(re.findall(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)', text)))


def message_definition(type_name: str) -> Tuple[str, str]:
    """(encoding, full text) of ``type_name`` as rosbag2 stores it in an MCAP schema.

    Uses the ``.msg`` files (``ros2msg``); falls back to ``.idl`` (``ros2idl``) like rosbag2.
    Raises :class:`BagError` if no definition is installed.
    """
    for ext, encoding in ((".msg", "ros2msg"), (".idl", "ros2idl")):
        seen: set = set()
        try:
            body = _full_text(type_name, ext, seen, depth=50)
        except FileNotFoundError:
            continue
        if ext == ".idl":
            body = f"{SEPARATOR}\nIDL: {type_name}\n" + body
        return encoding, body
    pkg = type_name.split("/", 1)[0]
    raise BagError(
        f"no message definition found for {type_name!r}: looked for {pkg}/msg/*.msg and *.idl "
        f"in {', '.join(str(d) for d in _share_dirs(pkg))} (set AMENT_PREFIX_PATH?)")


def _full_text(type_name: str, ext: str, seen: set, depth: int) -> str:
    if depth <= 0:
        raise BagError(f"maximum recursion depth reached resolving {type_name!r}")
    package, subfolder, name = _split_type_name(type_name)
    path = _find_interface_file(package, subfolder, name, ext)
    if path is None:
        raise FileNotFoundError(type_name)
    text = path.read_text(encoding="utf-8")
    deps = parse_msg_dependencies(text, package) if ext == ".msg" else _parse_idl_dependencies(text)
    out = text
    for dep in deps:
        if dep in seen:
            continue
        seen.add(dep)
        tag = "MSG" if ext == ".msg" else "IDL"
        out += f"\n{SEPARATOR}\n{tag}: {dep}\n" + _full_text(dep, ext, seen, depth - 1)
    return out


def type_description_hash(type_name: str) -> str:
    """``RIHS01_...`` hash of ``type_name`` from its installed ``Type.json``, or ''."""
    try:
        package, subfolder, name = _split_type_name(type_name)
    except BagError:
        return ""
    path = _find_interface_file(package, subfolder, name, ".json")
    if path is None:
        return ""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        full = f"{package}/{subfolder}/{name}"
        for entry in data.get("type_hashes", []):
            if entry.get("type_name") == full:
                return str(entry.get("hash_string", ""))
    except (OSError, ValueError, AttributeError):
        pass
    return ""


def message_class(type_name: str):
    """Python class of ``pkg/msg/Type`` (imports ``pkg.msg``); BagError if unknown."""
    package, subfolder, name = _split_type_name(type_name)
    try:
        module = importlib.import_module(f"{package}.{subfolder}")
    except ImportError as err:
        raise BagError(f"unknown message type {type_name!r}: cannot import "
                       f"{package}.{subfolder} ({err})") from None
    cls = getattr(module, name, None)
    if cls is None:
        raise BagError(f"unknown message type {type_name!r}: {package}.{subfolder} has no {name}")
    return cls
