"""[planner] priority_order in flight (the offline lockstep runner on the paper's map)."""

from pathlib import Path

import numpy as np

from lab.bench.intent_priority import important_first, scenario_with_priorities
from lab.bench.safety import toml_dumps
from lab.offline import run_offline
from planner.schema import load_toml

BASE = load_toml(Path(__file__).parents[2] / "scenarios" / "paper-horizontal.toml")


def _fly(tmp_path, name, doc, seed=3):
    path = tmp_path / f"{name}.toml"
    path.write_text(toml_dumps(doc))
    return run_offline(path, seed=seed, duration_s=160.0, keep_history=False)


def test_parallel_flies_as_before_and_strict_reaches_the_important_targets_first(tmp_path):
    """``priority_order = "parallel"`` written out flies exactly as the key left out (the
    same orders, replans and captures); ``"strict"`` on the same seed holds the others back
    until both important targets are captured."""
    plain = scenario_with_priorities(BASE, objective="weighted-time", important=(0, 4), ratio=3.0)
    parallel = scenario_with_priorities(BASE, objective="weighted-time", important=(0, 4), ratio=3.0,
                                        priority_order="parallel")
    strict = scenario_with_priorities(BASE, objective="weighted-time", important=(0, 4), ratio=3.0,
                                      priority_order="strict")
    a, b, s = (_fly(tmp_path, n, d) for n, d in (("plain", plain), ("parallel", parallel), ("strict", strict)))
    assert [(o.agent, o.t, o.target_id, o.reason) for o in a.orders] == \
        [(o.agent, o.t, o.target_id, o.reason) for o in b.orders]
    for x, y in zip(a.orders, b.orders):
        np.testing.assert_array_equal(x.waypoints, y.waypoints)
    assert [(r.reasons, r.assignments) for r in a.replans] == [(r.reasons, r.assignments) for r in b.replans]
    assert a.metrics["capture_t_s"] == b.metrics["capture_t_s"]
    assert not any("hold" in o.reason for o in a.orders)

    assert important_first(s.metrics["capture_t_s"], (0, 4)) and s.metrics["completed"]
    held = {o.agent for o in s.orders if "holding 400 m short of target" in o.reason}
    assert held and all(any(w.startswith(f"agent {i} released to target") for r in s.replans for w in r.reasons)
                        for i in held)
