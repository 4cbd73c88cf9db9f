"""Reading scenario tables with one clear message per mistake.

Scenario files are TOML (schema v1, see ``docs/scenario.md``). Each package validates
its own sections with a :class:`Table` reader: every value is fetched by key with its
type and range, so an error names the full dotted key
(``agents[2].speed: must be > 0, got -3``), and :meth:`Table.done` rejects keys nobody
asked for (a typo never silently becomes a default).

The top-level sections of schema v1 are listed once, in :data:`SECTIONS`.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

__all__ = ["SECTIONS", "ScenarioError", "Table", "load_toml"]

#: Top-level tables of scenario schema v1 and the package that validates each.
SECTIONS: dict[str, str] = {
    "area": "planner",
    "obstacles": "planner",
    "agents": "planner",
    "targets": "planner",
    "danger": "planner",
    "planner": "planner",
    "sensor": "vehicle_sim",
    "faults": "vehicle_sim",
    "sim": "vehicle_sim",
    "run": "planner",
    "tracker": "gcs",
}

_MISSING = object()


class ScenarioError(ValueError):
    """A scenario value is missing, of the wrong type, out of range or unknown.

    Attributes
    ----------
    key : str
        Dotted path of the offending key, e.g. ``"agents[1].speed"``.
    """

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.reason = message
        super().__init__(f"{key}: {message}" if key else message)


def load_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file into a dict, turning every failure into :class:`ScenarioError`."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ScenarioError("", f"cannot read scenario {str(path)!r}: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError("", f"{path.name}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("", f"{path.name}: invalid TOML: {exc}") from None


def _type_name(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)


class Table:
    """Typed, key-checked access to one TOML table.

    Parameters
    ----------
    data : dict
        The parsed table.
    path : str
        Its dotted location, used in error messages (``""`` for the document root).
    """

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(path, f"must be a table, got {_type_name(data)}")
        self._data = data
        self._path = path
        self._used: set[str] = set()

    # -- helpers -------------------------------------------------------------------------
    @property
    def path(self) -> str:
        """Dotted location of this table (``""`` for the document root)."""
        return self._path

    def key(self, name: str) -> str:
        """Dotted path of ``name`` inside this table."""
        return f"{self._path}.{name}" if self._path else name

    def has(self, name: str) -> bool:
        return name in self._data

    def peek(self, name: str) -> Any:
        """The raw value of ``name`` (None when absent), for keys that take more than one
        type; read it with a typed getter afterwards, which also marks it known."""
        return self._data.get(name)

    def _get(self, name: str, default: Any) -> Any:
        self._used.add(name)
        if name in self._data:
            return self._data[name]
        if default is _MISSING:
            raise ScenarioError(self.key(name), "is required")
        return default

    def done(self) -> None:
        """Raise on the first key of this table that was never read."""
        unknown = sorted(set(self._data) - self._used)
        if unknown:
            known = ", ".join(sorted(self._used)) or "none"
            raise ScenarioError(self.key(unknown[0]), f"unknown key (known here: {known})")

    # -- scalars -------------------------------------------------------------------------
    def number(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        min: float | None = None,
        max: float | None = None,
        gt: float | None = None,
        lt: float | None = None,
    ) -> float:
        """A finite float (TOML integers are accepted), optionally range-checked."""
        value = self._get(name, default)
        return check_number(value, self.key(name), min=min, max=max, gt=gt, lt=lt)

    def integer(self, name: str, default: Any = _MISSING, *, min: int | None = None,
                max: int | None = None) -> int:
        value = self._get(name, default)
        key = self.key(name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(key, f"must be an integer, got {_type_name(value)}")
        if min is not None and value < min:
            raise ScenarioError(key, f"must be >= {min}, got {value}")
        if max is not None and value > max:
            raise ScenarioError(key, f"must be <= {max}, got {value}")
        return value

    def string(self, name: str, default: Any = _MISSING, *, choices: tuple[str, ...] | None = None) -> str:
        value = self._get(name, default)
        key = self.key(name)
        if not isinstance(value, str):
            raise ScenarioError(key, f"must be a string, got {_type_name(value)}")
        if choices is not None and value not in choices:
            raise ScenarioError(key, f"must be one of {', '.join(map(repr, choices))}, got {value!r}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self._get(name, default)
        if not isinstance(value, bool):
            raise ScenarioError(self.key(name), f"must be true or false, got {_type_name(value)}")
        return value

    # -- containers ----------------------------------------------------------------------
    def table(self, name: str, *, required: bool = False) -> Table:
        """A sub-table (an empty one when absent and not required)."""
        value = self._get(name, _MISSING if required else {})
        return Table(value, self.key(name))

    def tables(self, name: str, *, required: bool = False) -> list[Table]:
        """An array of tables (``[[name]]``)."""
        value = self._get(name, _MISSING if required else [])
        key = self.key(name)
        if not isinstance(value, list):
            raise ScenarioError(key, f"must be an array of tables, got {_type_name(value)}")
        return [Table(item, f"{key}[{i}]") for i, item in enumerate(value)]

    def number_list(self, name: str, default: Any = _MISSING, *, length: int | None = None) -> tuple[float, ...]:
        value = self._get(name, default)
        key = self.key(name)
        if not isinstance(value, list):
            raise ScenarioError(key, f"must be an array of numbers, got {_type_name(value)}")
        if length is not None and len(value) != length:
            raise ScenarioError(key, f"must have {length} numbers, got {len(value)}")
        return tuple(check_number(v, f"{key}[{i}]") for i, v in enumerate(value))

    def list_of_number_lists(self, name: str, *, length: int, integer: bool = False) -> tuple[tuple, ...]:
        """An array of fixed-length arrays of numbers, e.g. ``rects_m`` or ``cells``."""
        value = self._get(name, [])
        key = self.key(name)
        if not isinstance(value, list):
            raise ScenarioError(key, f"must be an array of arrays, got {_type_name(value)}")
        out = []
        for i, item in enumerate(value):
            ikey = f"{key}[{i}]"
            if not isinstance(item, list) or len(item) != length:
                raise ScenarioError(ikey, f"must be an array of {length} numbers")
            if integer:
                for j, v in enumerate(item):
                    if isinstance(v, bool) or not isinstance(v, int):
                        raise ScenarioError(f"{ikey}[{j}]", f"must be an integer, got {_type_name(v)}")
                out.append(tuple(item))
            else:
                out.append(tuple(check_number(v, f"{ikey}[{j}]") for j, v in enumerate(item)))
        return tuple(out)


def check_number(value: Any, key: str, *, min: float | None = None, max: float | None = None,
                 gt: float | None = None, lt: float | None = None) -> float:
    """Validate one scalar as a finite float in range; raise :class:`ScenarioError` naming ``key``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(key, f"must be a number, got {_type_name(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(key, f"must be finite, got {value}")
    if min is not None and value < min:
        raise ScenarioError(key, f"must be >= {min:g}, got {value:g}")
    if max is not None and value > max:
        raise ScenarioError(key, f"must be <= {max:g}, got {value:g}")
    if gt is not None and value <= gt:
        raise ScenarioError(key, f"must be > {gt:g}, got {value:g}")
    if lt is not None and value >= lt:
        raise ScenarioError(key, f"must be < {lt:g}, got {value:g}")
    return value
