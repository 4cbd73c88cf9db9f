"""``swarm-gcs`` on several command lines in one fresh interpreter.

``python -m lab.cli ARGS`` is ``sys.exit(main(ARGS))``; each interpreter spends seconds
importing the ground station (and, for a radar, the ASTERIX editions) before it can refuse
anything, so tests that check several refusals run them all in one child process: its
exit status and standard error for each command line, as a separate process would give.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[2]

_MAIN_EACH = """
import contextlib, io, json, sys
from lab.cli import main
done = []
for argv in json.loads(sys.argv[1]):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
    done.append([rc, err.getvalue()])
print(json.dumps(done))
"""


def cli_each(*argvs, env=None, timeout=120, cwd=ROOT) -> list[tuple[int, str]]:
    """(exit status, stderr) of ``swarm-gcs ARGV`` for each ARGV, in order, in one interpreter.
    An exception out of ``main``, or a traceback printed outside the calls (a thread's, at
    exit), fails the whole call."""
    proc = subprocess.run([sys.executable, "-c", _MAIN_EACH, json.dumps([list(map(str, a)) for a in argvs])],
                          capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env, check=False)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    return [tuple(x) for x in json.loads(proc.stdout.splitlines()[-1])]
