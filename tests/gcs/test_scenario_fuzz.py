"""Scenario files with one value replaced by junk: a clear error naming the key, or a valid
scenario; never another exception, never a half-built result.

Every bundled scenario, both readers (the ground station's and the simulator's), values
swapped for wrong types, non-finite and absurd numbers, empty and nested containers.
"""

import copy
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.scenario import Scenario, parse_scenario
from planner.schema import ScenarioError, load_toml
from vehicle_sim.scenario import SimScenario, parse_sim_scenario

SCENARIOS = sorted((Path(__file__).parents[2] / "scenarios").glob("*.toml"))
JUNK = ["junk", "", -1.0, -1e9, 0, 1e300, math.nan, math.inf, -math.inf, True, [], {}, [1, "a"], [[1, 2], [3]],
        {"x": 1.0}, 2**70]


def _leaves(doc, prefix=""):
    """Dotted paths (``agents[1].x``, ``obstacles.rects_m[0][2]``) of every leaf value."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _leaves(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(doc, list) and doc:
        for i, v in enumerate(doc):
            yield from _leaves(v, f"{prefix}[{i}]")
    else:
        yield prefix, doc


def _set(doc, path, value):
    import re

    parts = re.findall(r"[^.\[\]]+|\[\d+\]", path)
    node = doc
    for p in parts[:-1]:
        node = node[int(p[1:-1])] if p.startswith("[") else node[p]
    last = parts[-1]
    if last.startswith("["):
        node[int(last[1:-1])] = value
    else:
        node[last] = value


def _related(error_key: str, path: str) -> bool:
    """The error names the changed key, something inside it, the table holding it, or a
    sibling in that table (cross-field rules such as t_death > t_birth)."""
    parent = path.rsplit(".", 1)[0] if "." in path else ""
    parent = parent.split("[")[0] if not path.startswith(parent + "[") else parent
    return (error_key == path or error_key.startswith(path) or path.startswith(error_key)
            or (parent != "" and error_key.startswith(parent)))


DOCS = {p.name: load_toml(p) for p in SCENARIOS}
# Keys the files leave at their defaults are fuzzed too: give every file a sensor name.
for _doc in DOCS.values():
    _doc.setdefault("sensor", {}).setdefault("name", "central-1")
CASES = [(name, path) for name, doc in DOCS.items() for path, _ in _leaves(doc)]


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=st.sampled_from(CASES), junk=st.sampled_from(JUNK))
def test_one_bad_value_names_its_key_or_is_accepted(case, junk):
    name, path = case
    doc = copy.deepcopy(DOCS[name])
    _set(doc, path, copy.deepcopy(junk))
    for parse, kind in ((parse_scenario, Scenario), (parse_sim_scenario, SimScenario)):
        try:
            result = parse(copy.deepcopy(doc))
        except ScenarioError as exc:
            assert exc.key, f"{name}: {path} = {junk!r}: error without a key: {exc}"
            assert _related(exc.key, path), f"{name}: {path} = {junk!r} reported as {exc}"
        else:
            assert isinstance(result, kind)


@pytest.mark.parametrize("name", sorted(DOCS))
def test_every_bundled_scenario_is_valid_for_both_readers(name):
    assert isinstance(parse_scenario(copy.deepcopy(DOCS[name])), Scenario)
    assert isinstance(parse_sim_scenario(copy.deepcopy(DOCS[name])), SimScenario)
