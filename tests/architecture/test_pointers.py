"""Every pointer in the code and the docs goes to something in the repository: file paths
(``gcs/feeds/validator.py``, ``docs/feed.md``) and Sphinx-style references to our modules
and their members (``:mod:`feedwire.mac```, ``:func:`gcs.live.run_live```)."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

ROOT = Path(__file__).parents[2]
PACKAGES = ("planner", "tracker", "mavsign", "feedwire", "vehicle_sim", "gcs", "lab")
PATH_RE = re.compile(r"(?<![\w/.])((?:%s|docs|scenarios)/[\w/.-]*\w\.(?:py|md|toml))" % "|".join(PACKAGES))
REF_RE = re.compile(r":(?:mod|func|class|meth|data|attr):`~?((?:%s)(?:\.\w+)*)`" % "|".join(PACKAGES))


def _texts():
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            if "__pycache__" not in p.parts:
                yield p, p.read_text()
    for p in [ROOT / "README.md", ROOT / "pyproject.toml", *sorted((ROOT / "docs").glob("*.md"))]:
        yield p, p.read_text()


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for name in parts[k:]:
            if not hasattr(obj, name):
                # A dataclass field or an instance attribute documented on its class.
                fields = getattr(obj, "__dataclass_fields__", {})
                annotations = getattr(obj, "__annotations__", {})
                return name in fields or name in annotations
            obj = getattr(obj, name)
        return True
    return False


def test_file_paths_in_code_and_docs_exist():
    missing = []
    for path, text in _texts():
        for ref in PATH_RE.findall(text):
            if not (ROOT / ref).exists():
                missing.append(f"{path.relative_to(ROOT)}: {ref}")
    assert not missing, "pointers to files that are not in the repository:\n" + "\n".join(sorted(set(missing)))


def test_references_to_our_modules_and_members_resolve():
    broken = []
    for path, text in _texts():
        for ref in REF_RE.findall(text):
            if not _resolves(ref):
                broken.append(f"{path.relative_to(ROOT)}: {ref}")
    assert not broken, "references that do not resolve:\n" + "\n".join(sorted(set(broken)))
