"""Write a parsed scenario document back as TOML (the sweep's per-cell scenario files).

Only what ``tomllib`` produces from a scenario is handled: tables, arrays of tables,
arrays, strings, booleans, integers and floats (``inf`` and ``nan`` included). The text is
read back with ``tomllib`` before it is returned, and must give the same document.
"""

from __future__ import annotations

import json
import math
import re
import tomllib

__all__ = ["dumps"]

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def dumps(doc: dict) -> str:
    """TOML text of ``doc``; raises ValueError for a value TOML (or this writer) cannot hold."""
    lines: list[str] = []
    _table(doc, [], lines)
    text = "\n".join(lines).lstrip("\n") + "\n"
    if tomllib.loads(text) != doc:
        raise ValueError("the document does not survive a TOML round trip")
    return text


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k, ensure_ascii=False)


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _table(t: dict, path: list[str], lines: list[str]) -> None:
    for k, v in t.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in t.items():
        sub = path + [k]
        name = ".".join(_key(x) for x in sub)
        if isinstance(v, dict):
            lines += ["", f"[{name}]"]
            _table(v, sub, lines)
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{name}]]"]
                _table(item, sub, lines)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise ValueError(f"cannot write {type(v).__name__} values")
