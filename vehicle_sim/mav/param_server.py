"""ArduPlane's MAVLink parameter protocol for one simulated vehicle.

The values live in the world's :class:`vehicle_sim.params.ParameterStore` of the aircraft
(its autopilot storage: they survive a reboot); this server only answers for them, and
asks the world to apply what a ``PARAM_SET`` changes (:meth:`vehicle_sim.world.World.set_parameter`).

``PARAM_REQUEST_LIST``
    Every parameter as ``PARAM_VALUE`` with its ``param_index`` and ``param_count``,
    **paced** as an autopilot paces them: the list is queued and the runtime sends at most
    :data:`PARAMS_PER_STEP` per world step (:meth:`ParamServer.pump`), so a list of 31
    takes 4 steps (40 ms of simulated time). A second request while one is being sent
    starts it again from index 0.
``PARAM_REQUEST_READ``
    By index (``param_index >= 0``) or by name (``param_index == -1``): one
    ``PARAM_VALUE`` with the real index, at once. An unknown name or an index out of range
    gets no reply (as ArduPilot) and is counted in :attr:`ParamServer.unknown`.
``PARAM_SET``
    By name (the sent ``param_type`` is not looked at: the parameter has its own, as in
    ArduPilot). Accepted: stored, applied, and echoed as ``PARAM_VALUE`` with the stored
    value (an integer parameter's rounded). Refused (out of range, NaN, infinite; see
    :class:`~vehicle_sim.params.ParameterStore`): a ``STATUSTEXT`` (severity WARNING)
    saying why, then ``PARAM_VALUE`` with the unchanged value; counted in
    :attr:`ParamServer.refused`. Unknown name: no reply, counted.

Values are encoded by C cast, as ArduPilot does: an integer parameter's value is sent as
the float of the integer (not PX4's bytewise encoding). A value sent outside a list (the
echo of a ``PARAM_SET``) carries ``param_index`` 65535, ArduPilot's -1.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["NO_INDEX", "PARAMS_PER_STEP", "ParamServer"]

#: Most ``PARAM_VALUE`` of a list sent per world step (10 ms): 1000 a second, about what a
#: fast link to ArduPilot carries, and never the whole list in one burst.
PARAMS_PER_STEP = 10
#: ``param_index`` of a value sent outside a list.
NO_INDEX = 65535
#: ``STATUSTEXT.text`` is 50 characters.
_TEXT_LEN = 50
_NEVER = 1 << 62


def _name(raw) -> str:
    """``param_id`` as text (pymavlink gives a str or bytes, NUL-padded when shorter than 16)."""
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).decode("ascii", errors="replace")
    return str(raw).split("\0", 1)[0]


class ParamServer:
    """The parameter protocol of vehicle ``index``.

    Parameters
    ----------
    index : int
        Aircraft index in the world.
    world : World
        Owns the stores (``world.params[index]``) and applies changes.
    mav : pymavlink MAVLink
        The vehicle's encoder.
    send : callable(message)
        Sends one message (signed when the vehicle signs).

    Attributes
    ----------
    unknown : int
        Requests and sets naming no parameter (unknown name, index out of range).
    refused : int
        ``PARAM_SET`` values refused (the old value was kept).
    """

    def __init__(self, index: int, world, mav, send: Callable) -> None:
        self.index = index
        self.world = world
        self.mav = mav
        self._send = send
        self._queue: deque[int] = deque()
        self._last_step = -1
        self.unknown = 0
        self.refused = 0

    @property
    def store(self):
        return self.world.params[self.index]

    @property
    def count(self) -> int:
        """Parameters served (``param_count``): the store's (a PX4-presented vehicle serves
        its own list, :class:`vehicle_sim.mav.px4.Px4ParamServer`)."""
        return self.store.count

    @property
    def pending(self) -> int:
        """``PARAM_VALUE`` of a list still to send."""
        return len(self._queue)

    # -- receive -------------------------------------------------------------------------
    def handle(self, msg) -> bool:
        """Handle ``msg`` if it belongs to the parameter protocol (already addressed to this
        vehicle); returns whether it did."""
        t = msg.get_type()
        if t == "PARAM_REQUEST_LIST":
            self._queue = deque(range(self.count))
        elif t == "PARAM_REQUEST_READ":
            self._read(int(msg.param_index), _name(msg.param_id))
        elif t == "PARAM_SET":
            self._set(_name(msg.param_id), msg.param_value)
        else:
            return False
        return True

    def _read(self, param_index: int, name: str) -> None:
        store = self.store
        if param_index == -1:
            if name not in store:
                self.unknown += 1
                return
            param_index = store.index(name)
        elif not 0 <= param_index < store.count:
            self.unknown += 1
            return
        self._send_value(param_index, param_index)

    def _set(self, name: str, value) -> None:
        store = self.store
        if name not in store:
            self.unknown += 1
            return
        got = self.world.set_parameter(self.index, name, float(value))
        if not got.accepted:
            self.refused += 1
            self._send(self.mav.statustext_encode(mavlink.MAV_SEVERITY_WARNING,
                                                  got.reason[:_TEXT_LEN].encode("ascii", errors="replace")))
        self._send_value(store.index(name), NO_INDEX)

    # -- transmit ------------------------------------------------------------------------
    def _send_value(self, k: int, param_index: int) -> None:
        spec, value = self.store.by_index(k)
        # ArduPilot's C cast: the float of the value (an integer parameter's is integral);
        # pymavlink packs it as the single-precision field.
        self._send(self.mav.param_value_encode(spec.name.encode("ascii"), float(value), spec.param_type,
                                               self.store.count, param_index))

    def pump(self, step: int) -> int:
        """Send the next :data:`PARAMS_PER_STEP` values of a list at world step ``step``
        (nothing more at the same step); returns how many were sent."""
        if not self._queue or step <= self._last_step:
            return 0
        self._last_step = step
        n = 0
        while self._queue and n < PARAMS_PER_STEP:
            k = self._queue.popleft()
            self._send_value(k, k)
            n += 1
        return n

    def next_due_step(self) -> int:
        """The step at which :meth:`pump` has more to send (a large number when nothing)."""
        return self._last_step + 1 if self._queue else _NEVER
