"""A tiny block-style YAML emitter laid out as yaml-cpp's ``YAML::Dump`` lays out rosbag2's metadata.

Mappings keep insertion order; a nested mapping or sequence under a key is indented by two; a
sequence item is ``- `` with its mapping continued two columns further; an empty sequence is
``[]`` and an empty mapping ``{}`` on the next line, ``None`` is ``~``; strings are plain when
that is unambiguous, ``""`` when empty, else double-quoted with escapes.  No trailing newline.
"""
from __future__ import annotations

import re
from typing import Any, Mapping

_PLAIN = re.compile(r"^[A-Za-z0-9_/.][A-Za-z0-9_/.\-+]*$")
_RESERVED = {"~", "null", "Null", "NULL", "true", "True", "TRUE", "false", "False", "FALSE", "yes", "no", "on",
             "off", "Yes", "No", "On", "Off", "YES", "NO", "ON", "OFF", "y", "n", "Y", "N"}


def scalar(value: Any) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    if text == "":
        return '""'
    if _PLAIN.match(text) and text not in _RESERVED and not _looks_numeric(text):
        return text
    out = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\t", "\\t")
    out = "".join(c if ord(c) >= 0x20 else f"\\x{ord(c):02x}" for c in out)
    return f'"{out}"'


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return text.startswith(("0x", "0o"))


def _is_block(value: Any) -> bool:
    return isinstance(value, (Mapping, list, tuple))


def _lines(value: Any, indent: int) -> list[str]:
    pad = " " * indent
    if isinstance(value, Mapping):
        if not value:
            return [pad + "{}"]
        out = []
        for key, item in value.items():
            if _is_block(item):
                out.append(f"{pad}{scalar(key)}:")
                out += _lines(item, indent + 2)
            else:
                out.append(f"{pad}{scalar(key)}: {scalar(item)}")
        return out
    if isinstance(value, (list, tuple)):
        if not value:
            return [pad + "[]"]
        out = []
        for item in value:
            if isinstance(item, Mapping) and item:
                inner = _lines(item, indent + 2)
                out.append(pad + "- " + inner[0][indent + 2:])
                out += inner[1:]
            elif isinstance(item, (list, tuple)) and item:
                inner = _lines(item, indent + 2)
                out.append(pad + "- " + inner[0][indent + 2:])
                out += inner[1:]
            else:
                out.append(pad + "- " + (_lines(item, 0)[0] if _is_block(item) else scalar(item)))
        return out
    return [pad + scalar(value)]


def dump(value: Any) -> str:
    """``value`` (dicts, lists, scalars) as yaml-cpp block YAML, without a trailing newline."""
    return "\n".join(_lines(value, 0))
