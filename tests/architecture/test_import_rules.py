"""Who may import whom (docs/architecture.md), checked on every import in the source,
module level or inside a function, and on what ``swarm-gcs run`` actually loads."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lab.ports import free_udp_port

ROOT = Path(__file__).parents[2]
OURS = ("planner", "tracker", "mavsign", "feedwire", "vehicle_sim", "gcs", "lab")

#: Each package and the packages of ours it may import (itself always).
ALLOWED = {
    "planner": set(),
    "tracker": set(),
    "mavsign": set(),
    "feedwire": set(),
    "vehicle_sim": {"planner", "mavsign", "feedwire"},
    "gcs": {"planner", "tracker", "mavsign", "feedwire"},
    "lab": {"planner", "tracker", "mavsign", "feedwire", "vehicle_sim", "gcs"},
}


def imported_packages(path: Path, package: str, *, root: Path = ROOT) -> dict[str, int]:
    """Top-level packages of ours that ``path`` imports, with the first line of each.

    Relative imports are resolved against the file's own package, so ``from ..x import y``
    counts as well as ``import x``; imports inside functions count too.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    rel = path.relative_to(root).with_suffix("").parts
    here = rel[:-1] if rel[-1] != "__init__" else rel[:-1]
    found: dict[str, int] = {}
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - (node.level - 1)] if node.level > 1 else here
                names = [".".join(base + ((node.module,) if node.module else ()))]
            else:
                names = [node.module or ""]
        for name in names:
            top = name.split(".")[0]
            if top in OURS and top != package:
                found.setdefault(top, node.lineno)
    return found


def source_files(package: str) -> list[Path]:
    return sorted(p for p in (ROOT / package).rglob("*.py") if "__pycache__" not in p.parts)


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_every_import_keeps_to_the_layering(package):
    files = source_files(package)
    assert files, f"no source files in {package}/"
    bad = []
    for path in files:
        for top, line in imported_packages(path, package).items():
            if top not in ALLOWED[package]:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {top}")
    assert not bad, "imports that break docs/architecture.md:\n" + "\n".join(bad)


def test_the_checker_sees_relative_and_function_level_imports(tmp_path):
    # The rule test is only as good as its parser: a hand-made module with each import form.
    (tmp_path / "gcs" / "feeds").mkdir(parents=True)
    probe = tmp_path / "gcs" / "feeds" / "probe.py"
    probe.write_text("from ...vehicle_sim import world\nfrom ..brain import x\nfrom . import y\n\n"
                     "def f():\n    import lab.cli\n    from planner import grid\n")
    assert imported_packages(probe, "gcs", root=tmp_path) == {"vehicle_sim": 1, "lab": 6, "planner": 7}


def test_swarm_gcs_run_loads_neither_the_simulator_nor_the_lab_runners(tmp_path):
    """``swarm-gcs run`` over a recorded feed with no vehicle: what the process imported."""
    scenario = ROOT / "scenarios" / "paper-fig1-one-agent.toml"
    feed = tmp_path / "feed.jsonl"
    port = free_udp_port()
    feed.write_text('{"type":"scan","v":1,"sensor":"s","seq":0,"t":0.0,"frame":"enu","detections":[[1.0,2.0]]}\n')
    code = (
        "import sys, lab.cli\n"
        f"rc = lab.cli.main(['run', {str(scenario)!r}, '--feed-replay', {str(feed)!r}, '--replay-speedup', 'inf',"
        f" '--discover', '0.2', '--connect', 'udpin:127.0.0.1:{port}', '--out', {str(tmp_path / 'run')!r}])\n"
        "loaded = sorted(m for m in sys.modules if m.split('.')[0] == 'vehicle_sim'"
        " or m in ('lab.offline', 'lab.demo', 'lab.evaluation') or m.startswith('lab.bench'))\n"
        "print('LOADED', loaded, 'RC', rc)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT,
                          env=dict(os.environ, MAVLINK20="1"))
    assert "LOADED [] RC 3" in proc.stdout, proc.stdout[-2000:] + proc.stderr[-2000:]
