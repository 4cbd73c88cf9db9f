"""Each vehicle's parameters, fetched when it is discovered and again when its link comes back.

A vehicle that rebooted, or was reconfigured while out of reach, may come back with other
parameters; so every link restoration fetches again. One fetch per vehicle at a time;
:meth:`ParameterFetches.done` hands over those finished, oldest first.
"""

from __future__ import annotations

from concurrent.futures import Future

from ..mavlink.flight_params import FlightParams, flight_params
from ..mavlink.param_client import ParamFetch

__all__ = ["ParameterFetches", "describe_fetch"]


class ParameterFetches:
    """Fetches in flight on a hub.

    Parameters
    ----------
    hub : MavlinkHub
    """

    def __init__(self, hub) -> None:
        self._hub = hub
        self._pending: dict[int, Future] = {}
        self.requested: dict[int, int] = {}      # sysid -> fetches asked for

    def request(self, sysid: int) -> None:
        """Fetch ``sysid``'s parameters (nothing new while one is in flight)."""
        f = self._pending.get(sysid)
        if f is not None and not f.done():
            return
        self._pending[sysid] = self._hub.fetch_parameters(sysid)
        self.requested[sysid] = self.requested.get(sysid, 0) + 1

    def in_flight(self) -> int:
        return sum(1 for f in self._pending.values() if not f.done())

    def done(self) -> list[tuple[int, ParamFetch]]:
        out = []
        for sysid, f in list(self._pending.items()):
            if f.done():
                del self._pending[sysid]
                try:
                    out.append((sysid, f.result()))
                except Exception as exc:  # noqa: BLE001 - a failed transaction is a failed fetch
                    out.append((sysid, ParamFetch(ok=False, result="ERROR", error=str(exc), sysid=sysid)))
        return out


def describe_fetch(fetch: ParamFetch, autopilot: int) -> tuple[FlightParams | None, str]:
    """The flight parameters a fetch gives (None when nothing arrived), and one line on it."""
    if not fetch.values:
        return None, f"parameters not fetched ({fetch.result}: {fetch.error}); planned with the scenario's values"
    got = f"{len(fetch.values)} of {fetch.count}" if fetch.count else f"{len(fetch.values)}"
    head = f"parameters {got} in {fetch.duration_s:.2f} s"
    if not fetch.ok:
        head += f" ({fetch.result}: {fetch.error})"
    return flight_params(fetch.as_floats(), autopilot), head
