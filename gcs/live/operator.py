"""The operator's commands from the view (hold, resume, return to launch), carried out.

Each command is a mode change per vehicle (``hold`` LOITER where it is, ``resume`` AUTO on
its mission, ``rtl`` RTL), sent through the hub's own command path (``COMMAND_LONG``
``MAV_CMD_DO_SET_MODE``, acknowledged and retried as every command of the ground
station's). A command for ``"all"`` goes to every vehicle heard.

What the brain is told: a vehicle put on hold or sent home is released at once (its target
goes to another agent, nothing more is sent to it), before its acknowledgement arrives, so
no newer mission races the operator's choice. It comes back the way a pilot's vehicle does
(:mod:`.control`): once it is heard flying its mission again, whether the operator said
``resume`` or its pilot switched it back to AUTO. A vehicle that refused the hold is heard
still in AUTO and so comes back by itself.
"""

from __future__ import annotations

import time
from concurrent.futures import Future
from dataclasses import dataclass, field

from ..view.protocol import ACTIONS

__all__ = ["OperatorCommand", "OperatorDesk", "RELEASING"]

#: Actions that take a vehicle out of the plan, and the state the view shows for it.
RELEASING = {"hold": "held", "rtl": "returning"}


@dataclass
class OperatorCommand:
    """One command on its way: per vehicle, its future and then its result."""

    id: str
    action: str
    sysids: tuple[int, ...]
    wall: float
    reply: object
    futures: dict = field(default_factory=dict)     # sysid -> Future[CommandResult]
    results: dict = field(default_factory=dict)     # sysid -> "ok" or what went wrong
    deadline: float = 0.0

    def record(self, state: str) -> dict:
        """The ``operator`` event and the frame's command row."""
        return {"id": self.id, "action": self.action, "sysids": list(self.sysids), "state": state,
                "results": {str(s): r for s, r in sorted(self.results.items())}, "wall": round(self.wall, 3)}


class OperatorDesk:
    """Commands taken from the view, sent, and answered once every vehicle has.

    Parameters
    ----------
    hub : gcs.mavlink.MavlinkHub
    timeout_s : float
        A vehicle that has not answered by then is reported as not answering.
    clock : callable
        Wall clock (``time.monotonic``) for the timeout.
    """

    def __init__(self, hub, *, timeout_s: float = 15.0, clock=time.monotonic) -> None:
        self.hub, self.timeout_s, self.clock = hub, float(timeout_s), clock
        self.pending: list[OperatorCommand] = []

    def send(self, command: dict, reply, *, heard: list[int], wall: float) -> OperatorCommand:
        """Send ``command`` (already checked by the server: action, token) to its vehicles.

        ``heard``: the vehicles ``"all"`` stands for. A vehicle not heard is answered at
        once as not connected (the hub says so).
        """
        sysids = tuple(sorted(heard)) if command["sysids"] == "all" else tuple(sorted(set(command["sysids"])))
        cmd = OperatorCommand(command["id"], command["action"], sysids, wall, reply,
                              deadline=self.clock() + self.timeout_s)
        mode = ACTIONS[cmd.action]
        for s in sysids:
            cmd.futures[s] = self.hub.set_mode(s, mode)
        if not sysids:
            cmd.results = {}
        self.pending.append(cmd)
        return cmd

    def done(self) -> list[OperatorCommand]:
        """Commands every vehicle of which has answered (or timed out), oldest first."""
        now, out, keep = self.clock(), [], []
        for cmd in self.pending:
            for s, f in list(cmd.futures.items()):
                if f.done():
                    cmd.results[s] = _result(f)
                    del cmd.futures[s]
                elif now >= cmd.deadline:
                    cmd.results[s] = f"no answer within {self.timeout_s:g} s"
                    del cmd.futures[s]
            (keep if cmd.futures else out).append(cmd)
        self.pending = keep
        return out


def _result(f: Future) -> str:
    try:
        r = f.result(timeout=0)
    except Exception as exc:  # noqa: BLE001 - a closed link or a timeout is the answer
        return f"failed ({type(exc).__name__}: {exc})"
    if getattr(r, "ok", False):
        return "ok"
    return str(getattr(r, "error", None) or getattr(r, "result", "refused"))
