"""``swarm-gcs bench intent``: its three parts registered on the command line and wired to
their benchmarks (a short smoke run of the danger half; the figures themselves are the
benchmarks' own tests)."""

import json

from lab.cli import main


def test_bench_intent_runs_its_danger_half_and_writes_the_json(tmp_path, capsys):
    out = tmp_path / "intent.json"
    assert main(["bench", "intent", "--only", "danger", "--seeds", "1", "--duration", "15", "--workers", "1",
                 "--json", str(out)]) == 0
    printed = capsys.readouterr()
    assert "danger zones, danger-corridor.toml, seeds 1-1" in printed.out
    assert "danger on" in printed.out and "danger off" in printed.out
    assert "[2/2, 0 failed" in printed.err
    result = json.loads(out.read_text())
    assert set(result) == {"danger"} and result["danger"]["seeds"] == [1]


def test_bench_intent_is_listed_and_has_its_help(capsys):
    try:
        main(["bench", "intent", "--help"])
    except SystemExit as exc:
        assert exc.code == 0
    assert "--only {priority,danger,unknown}" in capsys.readouterr().out
