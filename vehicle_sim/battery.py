"""The aircraft's battery and ArduPilot's battery failsafe levels, for N aircraft.

Model (deliberately simple: there is no throttle or drag model to draw a current from)
    A constant current (``[sim] battery_current_a``, by default :data:`CRUISE_CURRENT_A`,
    15 A: a 2-3 kg electric plane cruising) is drawn while the aircraft is alive, so the
    charge used grows linearly with simulated time: ``used_mAh = used_0 + I t / 3.6``
    (``I`` in A, ``t`` in s). The pack is ``BATT_CAPACITY`` at launch (3300 mAh, ArduPlane
    SITL's): its voltage falls linearly with the charge used from a full 3S LiPo,
    :data:`FULL_V` (12.6 V, 4.2 V a cell) to an empty one, :data:`EMPTY_V` (10.5 V, 3.5 V a
    cell), and stays there once the pack is used up (the aircraft keeps flying: there is no
    crash model). A real pack's curve is flatter in the middle and falls steeply at both
    ends; the linear one makes the thresholds easy to predict.

What the autopilot believes
    ``BATT_CAPACITY`` as it is *now* gives the remaining percentage and the capacity
    failsafes (ArduPilot computes both from the parameter); the voltage is the pack's,
    which does not change when the parameter does.

Failsafe levels (ArduPilot's ``AP_BattMonitor_Backend::update_failsafes``)
    *critical* when ``BATT_CRT_VOLT > 0`` and the voltage has been below it for more than
    ``BATT_LOW_TIMER`` (:data:`LOW_TIMER_S`, 10 s), or ``BATT_CRT_MAH > 0`` and the
    remaining charge (``BATT_CAPACITY`` - used) is below it; else *low* by the same rules
    with ``BATT_LOW_VOLT`` / ``BATT_LOW_MAH``. A level is reached once: it only ever rises
    (a critical battery is never reported low afterwards). The capacity rules need a
    current sensor (``BATT_MONITOR`` 4); with a voltage-only monitor (3) only the voltage
    rules act.

No MAVLink here: :mod:`vehicle_sim.autopilot` reads the levels and
:mod:`vehicle_sim.mav.vehicle` reports the values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Battery",
    "CELLS",
    "CRUISE_CURRENT_A",
    "EMPTY_V",
    "FULL_V",
    "LEVEL_CRITICAL",
    "LEVEL_LOW",
    "LEVEL_NONE",
    "LOW_TIMER_S",
    "MONITOR_NONE",
    "MONITOR_VOLTAGE",
    "PackSpec",
    "energy_j",
    "failsafe_text",
    "remaining_pct",
    "voltage",
]

#: Current drawn in cruise (A): about what a 2-3 kg electric plane draws at 25 m/s.
CRUISE_CURRENT_A = 15.0
#: Cells in series (a 3S LiPo, ArduPlane SITL's battery).
CELLS = 3
#: Pack voltage full and empty (V): 4.2 V and 3.5 V a cell.
FULL_V, EMPTY_V = 4.2 * CELLS, 3.5 * CELLS
#: ``BATT_LOW_TIMER`` (s): how long the voltage must stay below a threshold.
LOW_TIMER_S = 10.0
#: ``BATT_MONITOR`` values acted on: none, analog voltage only; any other non-zero value
#: is flown as 4 (analog voltage and current, ArduPlane SITL's).
MONITOR_NONE, MONITOR_VOLTAGE = 0, 3
#: Failsafe levels (ArduPilot's ``AP_BattMonitor::Failsafe``).
LEVEL_NONE, LEVEL_LOW, LEVEL_CRITICAL = 0, 1, 2
_LEVEL_NAMES = {LEVEL_LOW: "low", LEVEL_CRITICAL: "critical"}
_MAH_PER_AS = 1.0 / 3.6   # 1 A for 1 s is 1/3.6 mAh


@dataclass(frozen=True)
class PackSpec:
    """The battery every aircraft carries.

    Parameters
    ----------
    full_v, empty_v : float
        Pack voltage when full and when empty (V), ``0 < empty_v < full_v``.
    current_a : float
        Current drawn while flying (A), >= 0.
    """

    full_v: float = FULL_V
    empty_v: float = EMPTY_V
    current_a: float = CRUISE_CURRENT_A

    def __post_init__(self) -> None:
        if not 0.0 < self.empty_v < self.full_v:
            raise ValueError("need 0 < empty_v < full_v")
        if not (self.current_a >= 0.0 and np.isfinite(self.current_a)):
            raise ValueError("current_a must be finite and >= 0")


def voltage(used_mah, pack_mah, spec: PackSpec = PackSpec()) -> np.ndarray:
    """Pack voltage (V) after ``used_mah`` of a ``pack_mah`` pack: linear from full to empty,
    then empty; a pack of no capacity (0) stays full (nothing to measure it against)."""
    used = np.asarray(used_mah, dtype=float)
    cap = np.asarray(pack_mah, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(cap > 0, np.clip(used / cap, 0.0, 1.0), 0.0)
    return spec.full_v - (spec.full_v - spec.empty_v) * frac


def remaining_pct(used_mah, capacity_mah) -> np.ndarray:
    """Remaining charge (%, whole, 0-100, rounded down as ArduPilot's integer report);
    -1 (unknown) when the capacity is 0."""
    used = np.asarray(used_mah, dtype=float)
    cap = np.asarray(capacity_mah, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        pct = np.floor(np.clip(100.0 * (cap - used) / cap, 0.0, 100.0))
    return np.where(cap > 0, pct, -1.0).astype(np.int64)


def energy_j(used_mah, pack_mah, spec: PackSpec = PackSpec()) -> np.ndarray:
    """Energy drawn (J) for ``used_mah``: the integral of the voltage over the charge,
    ``3.6 * integral V(q) dq`` with ``q`` in mAh (closed form of the linear curve)."""
    used = np.maximum(np.asarray(used_mah, dtype=float), 0.0)
    cap = np.asarray(pack_mah, dtype=float)
    q = np.where(cap > 0, np.minimum(used, cap), used)
    slope = np.where(cap > 0, (spec.full_v - spec.empty_v) / np.where(cap > 0, cap, 1.0), 0.0)
    on_curve = spec.full_v * q - 0.5 * slope * q * q
    flat = np.where(cap > 0, spec.empty_v * (used - q), 0.0)
    return 3.6 * (on_curve + flat)


def failsafe_text(level: int, volts: float, used_mah: float) -> str:
    """ArduPilot's message, e.g. ``"Battery 1 is low 10.90V used 2800 mAh"``."""
    return f"Battery 1 is {_LEVEL_NAMES[level]} {volts:.2f}V used {used_mah:.0f} mAh"


class Battery:
    """The packs of N aircraft and their autopilots' failsafe levels.

    Parameters
    ----------
    used_mah : array_like of shape (N,)
        Charge already used at launch (mAh, >= 0).
    pack_mah : array_like of shape (N,)
        Each pack's capacity (mAh): its ``BATT_CAPACITY`` at launch.
    dt : float
        The simulation step (s).
    spec : PackSpec

    Attributes
    ----------
    level : ndarray of int64, shape (N,)
        Failsafe level reached since boot (:data:`LEVEL_NONE`, ``LOW``, ``CRITICAL``).
    """

    def __init__(self, used_mah, pack_mah, *, dt: float, spec: PackSpec = PackSpec()) -> None:
        self.used0 = np.array(used_mah, dtype=float).reshape(-1)
        if np.any(self.used0 < 0) or not np.all(np.isfinite(self.used0)):
            raise ValueError("used_mah must be finite and >= 0")
        self.pack_mah = np.broadcast_to(np.asarray(pack_mah, dtype=float), self.used0.shape).copy()
        self.spec = spec
        self.dt = float(dt)
        n = self.used0.shape[0]
        # Whole steps drawn so far: the charge is then exact (no running float sum).
        self.steps = np.zeros(n, dtype=np.int64)
        self.level = np.zeros(n, dtype=np.int64)
        # Step at which the voltage went below each threshold (-1: not below).
        self._low_since = np.full(n, -1, dtype=np.int64)
        self._crt_since = np.full(n, -1, dtype=np.int64)
        self._timer_steps = int(round(LOW_TIMER_S / self.dt))

    # -- the pack --------------------------------------------------------------------------
    def tick(self, drawing: np.ndarray) -> None:
        """One step: aircraft where ``drawing`` (N,) is True draw the current."""
        self.steps += drawing

    @property
    def used_mah(self) -> np.ndarray:
        """Charge used (mAh), (N,)."""
        return self.used0 + self.spec.current_a * (self.steps * self.dt) * _MAH_PER_AS

    @property
    def volts(self) -> np.ndarray:
        """Pack voltage (V), (N,)."""
        return voltage(self.used_mah, self.pack_mah, self.spec)

    def current_a(self, i: int) -> float:
        """Current drawn now by aircraft ``i`` (A)."""
        return self.spec.current_a

    def one(self, i: int) -> tuple[float, float, float]:
        """Aircraft ``i``'s charge used (mAh), voltage (V) and energy drawn (J), in plain
        floats: the same formulas as :func:`voltage` and :func:`energy_j`, without their
        array overhead (a report is made per vehicle, a few times a second)."""
        s = self.spec
        used = float(self.used0[i]) + s.current_a * (int(self.steps[i]) * self.dt) * _MAH_PER_AS
        cap = float(self.pack_mah[i])
        if cap <= 0:
            return used, s.full_v, 3.6 * s.full_v * max(used, 0.0)
        q = min(max(used, 0.0), cap)
        slope = (s.full_v - s.empty_v) / cap
        volts = s.full_v - slope * q
        energy = 3.6 * (s.full_v * q - 0.5 * slope * q * q + s.empty_v * (max(used, 0.0) - q))
        return used, volts, energy

    # -- the autopilot's failsafe -------------------------------------------------------------
    def restart(self, i: int) -> None:
        """A fresh autopilot: no failsafe level, no timer (the pack is as it was)."""
        self.level[i] = LEVEL_NONE
        self._low_since[i] = -1
        self._crt_since[i] = -1

    def check(self, step: int, idx: np.ndarray, capacity_mah: np.ndarray, has_current: np.ndarray,
              low_mah: np.ndarray, low_v: np.ndarray, crt_mah: np.ndarray, crt_v: np.ndarray) -> list[tuple[int, int]]:
        """Evaluate the failsafe rules of aircraft ``idx`` at world step ``step``.

        Parameters
        ----------
        step : int
            World step (the voltage timers count whole steps).
        idx : ndarray of int
            Aircraft whose autopilot is running with a battery monitor.
        capacity_mah, has_current, low_mah, low_v, crt_mah, crt_v : ndarray, shape (N,)
            ``BATT_CAPACITY``, whether the monitor measures current, ``BATT_LOW_MAH``,
            ``BATT_LOW_VOLT``, ``BATT_CRT_MAH``, ``BATT_CRT_VOLT``.

        Returns
        -------
        list of (int, int)
            ``(aircraft, new level)`` for each aircraft whose level rose.
        """
        if not len(idx):
            return []
        used, volts = self.used_mah[idx], self.volts[idx]
        left = capacity_mah[idx] - used
        # The capacity rules need the charge measured and a capacity to measure it against.
        cur = has_current[idx] & (capacity_mah[idx] > 0)

        def volt_rule(threshold, since):
            below = (threshold > 0) & (volts < threshold)
            since[idx] = np.where(below, np.where(since[idx] < 0, step, since[idx]), -1)
            return below & (step - since[idx] > self._timer_steps)

        critical = volt_rule(crt_v[idx], self._crt_since) | (cur & (crt_mah[idx] > 0) & (left < crt_mah[idx]))
        low = volt_rule(low_v[idx], self._low_since) | (cur & (low_mah[idx] > 0) & (left < low_mah[idx]))
        now = np.where(critical, LEVEL_CRITICAL, np.where(low, LEVEL_LOW, LEVEL_NONE))
        rise = now > self.level[idx]
        out = [(int(idx[k]), int(now[k])) for k in np.flatnonzero(rise)]
        self.level[idx] = np.maximum(self.level[idx], now)
        return out
