"""Every command line the README and docs/run.md document is accepted as written, and the
quick ones run once end to end (the long ones, demo and run against vehicles, have their
own loopback tests: test_live_demo, test_live_restart, test_asterix_live)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from lab.cli import _parser as gcs_parser
from vehicle_sim.cli import build_parser as sim_parser

ROOT = Path(__file__).parents[2]
SCENARIO = ROOT / "scenarios" / "paper-fig1-one-agent.toml"


def _documented(text: str) -> list[str]:
    """The ``swarm-gcs ...`` and ``swarm-sim ...`` command lines in backticks or code blocks."""
    found = re.findall(r"`((?:swarm-gcs|swarm-sim) [^`]+)`", text)
    for block in re.findall(r"```\n((?:swarm-gcs|swarm-sim) .*?)```", text, flags=re.S):
        found.append(" ".join(block.split()))
    return found


def _concrete(line: str, tmp: Path) -> list[str]:
    """A documented line with its placeholders filled in, optional parts included, and
    the first of each ``a|b`` alternative."""
    line = line.replace("\\|", "|").replace("...", " ")
    words = []
    for w in re.sub(r"[\[\]]", " ", line).split():
        w = w.split("|")[0]
        if not w:   # a spaced " | " between two alternatives
            continue
        words.append({"SCENARIO": str(SCENARIO), "URL": "udpin:127.0.0.1:14550", "HOST:PORT": "127.0.0.1:14500",
                      "DIR": str(tmp / "d"), "RUN": str(tmp / "run"), "K": "2", "N": "1", "M": "1", "S": "1", "KM": "3",
                      "FILE": str(tmp / "key"), "FILE.png": str(tmp / "p.png"), "FEED.jsonl": str(tmp / "f.jsonl"),
                      "TRACKS.jsonl": str(tmp / "t.jsonl"), "brain.jsonl": str(tmp / "b.jsonl"),
                      "GROUP": "239.255.48.1", "X.Y": "1.32", "14550": "14550"}.get(w, w))
    return words


def test_every_documented_command_line_parses():
    texts = [(ROOT / "README.md").read_text(), (ROOT / "docs" / "run.md").read_text()]
    # Prose names commands too (`swarm-gcs run`); a command line has arguments.
    lines = [x for t in texts for x in _documented(t) if len(x.split()) >= 3]
    assert len(lines) >= 12, lines   # the README's table alone has more
    tmp = Path("/nonexistent")
    for line in lines:
        words = _concrete(line, tmp)
        parser = gcs_parser() if words[0] == "swarm-gcs" else sim_parser()
        try:
            parser.parse_args(words[1:])
        except SystemExit as exc:
            pytest.fail(f"documented command does not parse ({exc.code}): {line}")
        except Exception as exc:  # the simulator's parser raises its own usage error
            pytest.fail(f"documented command does not parse: {line}: {exc}")


def test_the_quick_documented_commands_run_once(tmp_path, capsys):
    from lab.cli import main

    def run(*args):
        rc = main([str(a) for a in args])
        out, err = capsys.readouterr()
        assert rc == 0, err
        return out

    plan = run("plan", SCENARIO, "--json", "--export", tmp_path / "wp", "--plot", tmp_path / "plan.png")
    assert json.loads(plan)["assignments"] and (tmp_path / "plan.png").stat().st_size > 0
    assert sorted(p.name for p in (tmp_path / "wp").iterdir()) == ["agent1.waypoints"]
    run("offline", SCENARIO, "--seeds", "1", "--duration", "60", "--out", tmp_path / "off")
    assert (tmp_path / "off" / "report.md").exists() and (tmp_path / "off" / "feed.jsonl").stat().st_size > 0
    run("track", tmp_path / "off" / "feed.jsonl", "--scenario", SCENARIO, "--out", tmp_path / "t.jsonl")
    n_feed = len((tmp_path / "off" / "feed.jsonl").read_text().splitlines())
    assert len((tmp_path / "t.jsonl").read_text().splitlines()) == n_feed > 10
