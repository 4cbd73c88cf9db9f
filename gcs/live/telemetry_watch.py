"""The telemetry a live run needs from each vehicle: asked for, then watched.

Each vehicle is asked (:meth:`gcs.mavlink.MavlinkHub.request_telemetry`) for
:data:`TELEMETRY_HZ` when it is discovered and again whenever its link comes back: an
autopilot forgets intervals set over MAVLink when it reboots. Then every message asked for
is watched: one not heard for :func:`stale_after_s` of its rate (after a grace period for
the first ones to come) is reported once, and reported again when it is back. A stale
position is what matters most: the brain then plans that vehicle from an old one.
"""

from __future__ import annotations

from concurrent.futures import Future

__all__ = ["ARRIVAL_GRACE_S", "TELEMETRY_HZ", "TelemetryWatch", "stale_after_s"]

#: Message -> the rate (Hz) the ground station asks for. The brain takes a position every
#: 0.25 s; mission progress and status once a second.
TELEMETRY_HZ = {"GLOBAL_POSITION_INT": 4.0, "ATTITUDE": 4.0, "MISSION_CURRENT": 1.0, "SYS_STATUS": 1.0}
#: Wall seconds after a request before its messages are expected.
ARRIVAL_GRACE_S = 3.0


def stale_after_s(hz: float) -> float:
    """A message asked for at ``hz`` is stale after this long unheard: three periods, and
    never less than 2 s (a radio link's bursts)."""
    return max(3.0 / hz, 2.0)


class TelemetryWatch:
    """Requests in flight and the staleness of what they asked for.

    Parameters
    ----------
    hub : MavlinkHub
    rates_hz : dict, optional
        Message -> Hz (default :data:`TELEMETRY_HZ`).
    """

    def __init__(self, hub, rates_hz: dict | None = None) -> None:
        self._hub = hub
        self.rates_hz = dict(TELEMETRY_HZ if rates_hz is None else rates_hz)
        self._pending: dict[int, Future] = {}
        self._asked_at: dict[int, float] = {}
        self._stale: set[tuple[int, str]] = set()

    def request(self, sysid: int, now: float) -> None:
        f = self._pending.get(sysid)
        if f is not None and not f.done():
            return
        self._pending[sysid] = self._hub.request_telemetry(sysid, self.rates_hz)
        self._asked_at[sysid] = now

    def done(self) -> list:
        """Finished requests: (sysid, TelemetryRequestResult or the exception's text)."""
        out = []
        for sysid, f in list(self._pending.items()):
            if f.done():
                del self._pending[sysid]
                try:
                    out.append((sysid, f.result()))
                except Exception as exc:  # noqa: BLE001 - a failed request is reported, not fatal
                    out.append((sysid, f"{type(exc).__name__}: {exc}"))
        return out

    def check(self, sysid: int, now: float, *, link_ok: bool) -> list[tuple[str, str, float]]:
        """Changes of staleness of ``sysid``'s messages: ``(message, "stale" | "back", age_s)``.

        Nothing is judged before :data:`ARRIVAL_GRACE_S` after its last request, nor while its
        link is lost (the link-loss report says it all).
        """
        asked = self._asked_at.get(sysid)
        if asked is None or now - asked < ARRIVAL_GRACE_S or not link_ok:
            return []
        ages = self._hub.message_ages(sysid)
        since_ask = now - asked
        out = []
        for name, hz in self.rates_hz.items():
            age = ages.get(name, since_ask)
            key = (sysid, name)
            if age > stale_after_s(hz):
                if key not in self._stale:
                    self._stale.add(key)
                    out.append((name, "stale", age))
            elif key in self._stale:
                self._stale.discard(key)
                out.append((name, "back", age))
        return out
