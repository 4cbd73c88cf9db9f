"""Shared helpers of the simulator tests: a small scenario written to a temp file."""

from __future__ import annotations

import textwrap

import pytest

BASE = """
[area]
origin = { lat = 33.2140, lon = -87.5440, alt = 0.0 }
bounds_m = [0.0, 0.0, 3000.0, 2000.0]
cell_m = 50.0

[obstacles]
random_density = 0.0

[[agents]]
x = 100.0
y = 400.0
heading_deg = 90.0
speed = 25.0
alt = 120.0

[[agents]]
x = 100.0
y = 1600.0
heading_deg = 90.0
speed = 20.0
alt = 130.0

[[targets]]
x = 2800.0
y = 500.0
vx = -6.0
vy = 0.0

[run]
duration_s = 600.0
seed = 3
"""


@pytest.fixture
def write_scenario(tmp_path):
    """Write ``BASE`` plus ``extra`` TOML to a file; returns its path."""
    def _write(extra: str = "", base: str = BASE, name: str = "s.toml"):
        p = tmp_path / name
        p.write_text(textwrap.dedent(base) + "\n" + textwrap.dedent(extra))
        return p
    _write.base = BASE
    return _write
