"""What the simulated autopilots do by themselves: fence breaches, battery failsafes, the
pilot's mode switch.

:class:`AutopilotMonitor` is owned by the world (:class:`vehicle_sim.world.World`), which
calls it every step (the battery draws its current) and, every :data:`CHECK_STEPS` steps
(10 Hz of simulated time, the rate ArduPlane checks its fence and battery at), for the
checks. Each thing an autopilot decides by itself comes out as an :class:`AutopilotEvent`:
the messages it sends (``STATUSTEXT``) and the mode it switches to, if any. The world hands
each event to the aircraft's MAVLink vehicle when it has one (which also reports it),
otherwise flies the mode itself (the offline runner).

Fence (ArduPlane's ``AC_Fence``; parameters ``FENCE_*``)
    On while ``FENCE_ENABLE`` is 1 (a ``PARAM_SET``, or ``MAV_CMD_DO_FENCE_ENABLE``). Each
    check, for the types in ``FENCE_TYPE``: bit 1, above ``FENCE_ALT_MAX`` (m above home);
    bit 2, farther than ``FENCE_RADIUS`` from home; bit 4, outside the FENCE list's zones
    (:mod:`vehicle_sim.fence`). A new breach: ``STATUSTEXT`` (CRITICAL) ``Fence breached:
    polygon`` and ``FENCE_ACTION``: 0 report only; 1 RTL; any other value is flown as RTL
    and said once (``FENCE_ACTION 2 not simulated: RTL``). An aircraft already in the mode
    stays in it (ArduPlane's ``set_mode`` to the mode it is in does nothing), and RTL is
    not left when the breach clears (ArduPlane's neither).
Battery (:mod:`vehicle_sim.battery`; parameters ``BATT_*``)
    With ``BATT_MONITOR`` not 0: a failsafe level reached (low, then critical, each once
    since boot) sends ``STATUSTEXT`` (CRITICAL) ``Battery 1 is low 10.90V used 2800 mAh``
    and takes ``BATT_FS_LOW_ACT`` / ``BATT_FS_CRT_ACT``: 0 none (warn only), 1 RTL, any
    other value flown as RTL and said once.
Pilot (``[faults]`` ``kind = "mode_change"``)
    At its time the aircraft switches to the mode, as if its pilot had moved the mode switch
    on the transmitter (an ``INFO`` text says so; ArduPlane itself says nothing).

Only a running autopilot decides: not while it reboots, nor for a killed aircraft (a mode
switch then is lost), nor while it is disarmed; a rebooted one starts with no breach and no
failsafe level (:meth:`AutopilotMonitor.restart`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .battery import LEVEL_CRITICAL, MONITOR_NONE, MONITOR_VOLTAGE, Battery, PackSpec, failsafe_text
from .fence import EMPTY_ZONES, FenceState, FenceZones, breach_text
from .modes import MODES

__all__ = [
    "AUTOPILOT_PARAMS",
    "AutopilotEvent",
    "AutopilotMonitor",
    "BatteryReport",
    "CHECK_STEPS",
    "EVENT_KINDS",
    "SEVERITY_CRITICAL",
    "SEVERITY_INFO",
    "SEVERITY_WARNING",
]

#: World steps between two checks: 10 Hz at the 100 Hz step.
CHECK_STEPS = 10
#: ``MAV_SEVERITY`` values of the messages (MAVLink's enum; no pymavlink here).
SEVERITY_CRITICAL, SEVERITY_WARNING, SEVERITY_INFO = 2, 4, 6
EVENT_KINDS = ("fence", "battery", "mode_change")
#: The parameters read here (a change of any is taken at once, :meth:`AutopilotMonitor.refresh`).
AUTOPILOT_PARAMS = frozenset({
    "FENCE_ENABLE", "FENCE_TYPE", "FENCE_ALT_MAX", "FENCE_RADIUS", "FENCE_ACTION",
    "BATT_MONITOR", "BATT_CAPACITY", "BATT_LOW_MAH", "BATT_LOW_VOLT", "BATT_CRT_MAH", "BATT_CRT_VOLT",
    "BATT_FS_LOW_ACT", "BATT_FS_CRT_ACT",
})
_RTL = "RTL"


@dataclass(frozen=True)
class AutopilotEvent:
    """Something aircraft ``agent``'s autopilot decided by itself at simulated time ``t``.

    Parameters
    ----------
    agent : int
    t : float
        Simulated time (s).
    kind : {"fence", "battery", "mode_change"}
    mode : str, optional
        The mode it switches to (a :data:`vehicle_sim.modes.MODES` name); None: none.
    texts : tuple of (int, str)
        ``STATUSTEXT`` to send, in order: ``(MAV_SEVERITY, text)``, text <= 50 characters.
    fence_types : int
        ``FENCE_TYPE`` bits newly breached (kind ``"fence"``).
    level : int
        The battery failsafe level reached (kind ``"battery"``).
    """

    agent: int
    t: float
    kind: str
    mode: str | None = None
    texts: tuple[tuple[int, str], ...] = ()
    fence_types: int = 0
    level: int = 0

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"kind must be one of {EVENT_KINDS}")
        if self.mode is not None and self.mode not in MODES:
            raise ValueError(f"mode must be one of {tuple(MODES)}")
        if self.agent < 0 or not self.t >= 0:
            raise ValueError("agent and t must be >= 0")
        for sev, text in self.texts:
            if not 0 <= sev <= 7 or len(text) > 50:
                raise ValueError("a text needs a MAV_SEVERITY (0-7) and at most 50 characters")

    def record(self) -> dict:
        """JSON-ready: ``agent, t, kind, mode, text`` (the texts joined by ``"; "``)."""
        return {"agent": self.agent, "t": round(self.t, 3), "kind": self.kind, "mode": self.mode,
                "text": "; ".join(text for _, text in self.texts)}


class BatteryReport(NamedTuple):
    """One aircraft's battery as its monitor reports it (None where it cannot measure).

    ``volts`` (V); ``current_a`` (A); ``used_mah`` (mAh); ``remaining_pct`` (0-100, -1
    unknown); ``energy_j`` (J); ``level`` (failsafe level since boot).
    """

    volts: float
    current_a: float | None
    used_mah: float | None
    remaining_pct: int
    energy_j: float | None
    level: int


class AutopilotMonitor:
    """Fence, battery and pilot of N aircraft (module docstring).

    Parameters
    ----------
    params : list of ParameterStore
        Each aircraft's parameters (read at launch and at each :meth:`refresh`).
    home_xy : ndarray of shape (N, 2)
        Home (the launch points, ENU m): the centre of the ``FENCE_RADIUS`` circle.
    dt : float
        The world step (s).
    used_mah : array_like of shape (N,)
        Charge already used at launch (mAh).
    current_a : float
        Current drawn while flying (A).
    mode_changes : sequence of ModeChangeEvent
        The scenario's pilot mode switches (``agent``, ``t``, ``mode``).
    """

    def __init__(self, params, *, home_xy: np.ndarray, dt: float, used_mah, current_a: float,
                 mode_changes=()) -> None:
        n = len(params)
        self.params = params
        self.home_xy = np.asarray(home_xy, dtype=float).reshape(n, 2)
        self.fence = FenceState(n)
        pack = [p.get("BATT_CAPACITY") for p in params]
        self.battery = Battery(used_mah, pack, dt=dt, spec=PackSpec(current_a=current_a))
        self._p = {name: np.array([p.get(name) for p in params], dtype=float) for name in AUTOPILOT_PARAMS}
        self._modes = sorted(mode_changes, key=lambda e: (e.t, e.agent))
        self._warned: set[tuple[int, str, int]] = set()
        self._update_masks()

    # -- parameters --------------------------------------------------------------------------
    def refresh(self, i: int) -> None:
        """Read aircraft ``i``'s :data:`AUTOPILOT_PARAMS` again (after a change). A fence
        switched off clears its breach."""
        store = self.params[i]
        for name, arr in self._p.items():
            arr[i] = store.get(name)
        if self._p["FENCE_ENABLE"][i] != 1:
            self.fence.clear(i)
        self._update_masks()

    def _update_masks(self) -> None:
        p = self._p
        self._fence_on = p["FENCE_ENABLE"] == 1
        thresholds = (p["BATT_LOW_MAH"] > 0) | (p["BATT_LOW_VOLT"] > 0) | (p["BATT_CRT_MAH"] > 0) | (p["BATT_CRT_VOLT"] > 0)
        self._batt_watch = (p["BATT_MONITOR"] != MONITOR_NONE) & thresholds
        self._checking = bool(self._fence_on.any() or self._batt_watch.any())

    def fence_enabled(self, i: int) -> bool:
        """Whether aircraft ``i``'s fence is on (``FENCE_ENABLE`` = 1)."""
        return bool(self._fence_on[i])

    def set_zones(self, i: int, zones: FenceZones | None) -> None:
        """Aircraft ``i``'s fence zones (None: none)."""
        self.fence.set_zones(i, EMPTY_ZONES if zones is None else zones)

    # -- battery report ------------------------------------------------------------------------
    def battery_report(self, i: int) -> BatteryReport | None:
        """What aircraft ``i``'s battery monitor reports (None: ``BATT_MONITOR`` 0, no monitor)."""
        monitor = int(self._p["BATT_MONITOR"][i])
        if monitor == MONITOR_NONE:
            return None
        b = self.battery
        used, volts, energy = b.one(i)
        level = int(b.level[i])
        if monitor == MONITOR_VOLTAGE:
            return BatteryReport(volts, None, None, -1, None, level)
        cap = float(self._p["BATT_CAPACITY"][i])
        # As remaining_pct, in plain floats: whole %, rounded down, -1 without a capacity.
        pct = -1 if cap <= 0 else int(math.floor(min(max(100.0 * (cap - used) / cap, 0.0), 100.0)))
        return BatteryReport(volts, b.current_a(i), used, pct, energy, level)

    # -- each step -------------------------------------------------------------------------------
    def tick(self, drawing: np.ndarray) -> None:
        """One world step: the aircraft where ``drawing`` is True draw their current."""
        self.battery.tick(drawing)

    def due(self, step: int, t: float) -> bool:
        """Whether world step ``step`` (at simulated time ``t``, s) has checks to make or a
        mode switch due (cheap: called every step)."""
        if self._modes and self._modes[0].t <= t + 1e-9:
            return True
        return self._checking and step % CHECK_STEPS == 0

    def restart(self, i: int) -> None:
        """Aircraft ``i``'s autopilot came back from a reboot: no breach, no failsafe level,
        nothing said yet."""
        self.fence.restart(i)
        self.battery.restart(i)
        self._warned = {w for w in self._warned if w[0] != i}

    def step(self, step: int, t: float, *, xy: np.ndarray, alt: np.ndarray, running: np.ndarray,
             armed: np.ndarray) -> list[AutopilotEvent]:
        """The decisions at world step ``step`` (simulated time ``t``), in a fixed order:
        pilot mode switches, fence breaches, battery failsafes, each by aircraft.

        Parameters
        ----------
        xy : ndarray (N, 2)
            Positions (ENU m).
        alt : ndarray (N,)
            Altitudes above home (m).
        running : ndarray (N,) of bool
            Aircraft whose autopilot is running (alive, not rebooting): a mode switch for
            another is lost.
        armed : ndarray (N,) of bool
            Aircraft armed: only those check their fence and battery.
        """
        events: list[AutopilotEvent] = []
        while self._modes and self._modes[0].t <= t + 1e-9:
            ev = self._modes.pop(0)
            if running[ev.agent]:
                events.append(AutopilotEvent(ev.agent, t, "mode_change", mode=ev.mode,
                                             texts=((SEVERITY_INFO, f"Pilot mode switch: {ev.mode}"),)))
        if step % CHECK_STEPS:
            return events
        p = self._p
        running = running & armed
        idx = np.flatnonzero(self._fence_on & running)
        for i, bits in self.fence.check(t, idx, xy, alt, self.home_xy, p["FENCE_TYPE"], p["FENCE_ALT_MAX"],
                                        p["FENCE_RADIUS"]):
            mode, notes = self._action(i, "FENCE_ACTION", p["FENCE_ACTION"][i])
            events.append(AutopilotEvent(i, t, "fence", mode=mode, fence_types=bits,
                                         texts=((SEVERITY_CRITICAL, breach_text(bits)),) + notes))
        idx = np.flatnonzero(self._batt_watch & running)
        has_current = p["BATT_MONITOR"] != MONITOR_VOLTAGE
        b = self.battery
        for i, level in b.check(step, idx, p["BATT_CAPACITY"], has_current, p["BATT_LOW_MAH"], p["BATT_LOW_VOLT"],
                                p["BATT_CRT_MAH"], p["BATT_CRT_VOLT"]):
            name = "BATT_FS_CRT_ACT" if level == LEVEL_CRITICAL else "BATT_FS_LOW_ACT"
            mode, notes = self._action(i, name, p[name][i])
            used = float(b.used_mah[i]) if has_current[i] else 0.0
            text = failsafe_text(level, float(b.volts[i]), used)
            events.append(AutopilotEvent(i, t, "battery", mode=mode, level=level,
                                         texts=((SEVERITY_CRITICAL, text),) + notes))
        return events

    def _action(self, i: int, name: str, value: float) -> tuple[str | None, tuple[tuple[int, str], ...]]:
        """The mode an action parameter asks for: 0 none, 1 RTL, others flown as RTL and
        said once per aircraft and value."""
        v = int(value)
        if v == 0:
            return None, ()
        if v == 1:
            return _RTL, ()
        key = (i, name, v)
        if key in self._warned:
            return _RTL, ()
        self._warned.add(key)
        return _RTL, ((SEVERITY_WARNING, f"{name} {v} not simulated: RTL"),)
