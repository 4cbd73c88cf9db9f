"""Who flies each vehicle: the ground station's missions, or something else.

A vehicle flies the ground station's missions once it is heard armed in its mission mode
(ArduPilot's ``AUTO``, PX4's ``MISSION``), whether the ground station started it or found
it flying. From then on, a vehicle heard in any other mode, or disarmed, left its mission
by itself: a failsafe (low battery, lost RC), a fence breach, or its pilot's mode switch.
Such a vehicle is *released*: the brain gives its target to another agent and the ground
station sends it nothing (no mission, no mode change), so it never overrides a pilot. It
rejoins when it is heard flying its mission again (put back in ``AUTO`` by its pilot or
by the operator's own ground station).

The reason given is the mode it left for, with the last warning it sent (``STATUSTEXT``
of severity ``WARNING`` or worse within :data:`TEXT_WINDOW_S`): ``RTL`` after ``Fence
breached`` reads as a fence breach, ``RTL`` after ``Battery 1 is low`` as the battery
failsafe, and a mode with no warning as the pilot's (or an unannounced failsafe's).

Only heartbeats heard after the last change count: one sent before a mode command was
answered never releases a vehicle. A vehicle whose link is down, or whose mission is
being checked after its link came back, is skipped: the reconciliation decides first (a
vehicle that rebooted and lost its mission is started again, :meth:`ControlWatch.forget`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from .commands import flies_mission

__all__ = ["ControlChange", "ControlWatch", "TEXT_WINDOW_S"]

#: How recent (wall s) a warning must be to be given as the reason for leaving the mission.
TEXT_WINDOW_S = 5.0
#: MAV_SEVERITY_WARNING: this severity or worse (lower numbers) is a warning.
WARNING = 4


@dataclass(frozen=True)
class ControlChange:
    """A vehicle left its mission by itself (``commandable`` False), or is back on it.

    Parameters
    ----------
    sysid : int
    commandable : bool
    mode : str
        The mode it was heard in.
    armed : bool
    why : str
        In words: the mode and the warning that came with it.
    """

    sysid: int
    commandable: bool
    mode: str
    armed: bool
    why: str


class ControlWatch:
    """Per vehicle: not started, flying its mission, or released (module docstring)."""

    def __init__(self) -> None:
        self._flying: dict[int, float] = {}      # sysid -> wall time it was last seen taking its mission
        self._released: dict[int, float] = {}    # sysid -> wall time it was released
        self._texts: dict[int, deque] = {}       # sysid -> recent (wall t, severity, text)

    def released(self, sysid: int) -> bool:
        """Whether ``sysid`` left its mission by itself and is not back."""
        return sysid in self._released

    def released_sysids(self) -> list[int]:
        return sorted(self._released)

    def on_text(self, sysid: int, text: str, severity: int, now: float) -> None:
        """A ``STATUSTEXT`` from ``sysid`` (wall time ``now``)."""
        if severity <= WARNING:
            self._texts.setdefault(sysid, deque(maxlen=4)).append((now, int(severity), str(text)))

    def operator_release(self, sysid: int) -> None:
        """The operator is taking ``sysid`` off its mission (hold, RTL): released without a
        change of its own to report. Until the command is answered (:meth:`operator_answered`)
        its heartbeats still say AUTO and must not bring it back."""
        self._flying.pop(sysid, None)
        self._released[sysid] = float("inf")

    def operator_answered(self, sysid: int, now: float) -> None:
        """The operator's command to ``sysid`` was answered (accepted or not): from now on
        it comes back, as any released vehicle, once heard flying its mission (a refused
        hold leaves it in AUTO, so it comes back at once)."""
        if self._released.get(sysid) == float("inf"):
            self._released[sysid] = now

    def forget(self, sysid: int) -> None:
        """Start over for ``sysid`` (it rebooted and is to be started again)."""
        self._flying.pop(sysid, None)
        self._released.pop(sysid, None)

    def update(self, vehicles: dict, now: float, *, skip=frozenset()) -> list[ControlChange]:
        """Changes since the last call.

        Parameters
        ----------
        vehicles : dict of int to VehicleSnapshot
            The hub's vehicles (``mode``, ``armed``, ``link_ok``, ``last_heartbeat`` read).
        now : float
            Wall time (the snapshots' clock, ``time.monotonic``).
        skip : set of int
            Sysids not to judge now (link down, mission being checked).
        """
        changes = []
        for sysid, v in sorted(vehicles.items()):
            if sysid in skip or not v.link_ok or not v.mode:
                continue
            on_mission = bool(v.armed) and flies_mission(v.mode)
            if sysid in self._released:
                if on_mission and v.last_heartbeat > self._released[sysid]:
                    del self._released[sysid]
                    self._flying[sysid] = now
                    changes.append(ControlChange(sysid, True, v.mode, True, f"back in {v.mode}"))
            elif sysid in self._flying:
                if on_mission:
                    continue
                if v.last_heartbeat <= self._flying[sysid]:
                    continue      # heard before it took its mission: not a change
                del self._flying[sysid]
                self._released[sysid] = now
                changes.append(ControlChange(sysid, False, v.mode, bool(v.armed), self._why(sysid, v, now)))
            elif on_mission:
                self._flying[sysid] = now
        return changes

    def _why(self, sysid: int, v, now: float) -> str:
        what = f"left its mission for {v.mode}" + ("" if v.armed else ", disarmed")
        recent = [text for t, _, text in self._texts.get(sysid, ()) if now - t <= TEXT_WINDOW_S]
        if recent:
            return f"{what} after \"{recent[-1]}\""
        return what + " (no warning: its pilot, or a failsafe it did not announce)"
