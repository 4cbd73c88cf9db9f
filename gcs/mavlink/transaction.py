"""The shape of a protocol exchange run by the hub's I/O thread.

A :class:`Step` is a small state machine with no sockets and no clock of its own: the hub
calls :meth:`Step.start`, then :meth:`Step.on_message` for every message of its vehicle
and :meth:`Step.on_timer` whenever ``now >= step.deadline``. It talks through a
:class:`VehicleIO` (``send`` to the vehicle, the vehicle's ids). A :class:`Transaction`
is a step that owns a ``concurrent.futures.Future`` and runs on one *lane* of its
vehicle: one mission operation and one command at a time per vehicle, any number of
vehicles at once (the concurrency MAVSDK's async API gives, without an event loop).
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from concurrent.futures import Future
from typing import Protocol

__all__ = ["Step", "Transaction", "VehicleIO", "log"]

log = logging.getLogger("gcs.mavlink")


class VehicleIO(Protocol):
    """What a step may do: send a message to its vehicle."""

    sysid: int
    compid: int
    autopilot: int

    def send(self, msg) -> None: ...


class Step(ABC):
    """One protocol exchange; sets ``finished`` when done (result in the subclass)."""

    def __init__(self) -> None:
        self.deadline = math.inf
        self.finished = False

    @abstractmethod
    def start(self, io: VehicleIO, now: float) -> None:
        ...

    def on_message(self, io: VehicleIO, msg, now: float) -> None:
        pass

    def on_timer(self, io: VehicleIO, now: float) -> None:
        pass


class Transaction(Step):
    """A step with a future, run on ``lane`` (``mission`` or ``command``) of ``sysid``."""

    lane = "mission"

    def __init__(self, sysid: int) -> None:
        super().__init__()
        self.sysid = int(sysid)
        self.future: Future = Future()

    def resolve(self, value) -> None:
        """Complete the future with ``value`` (once) and mark the transaction done."""
        self.finished = True
        self.deadline = math.inf
        if not self.future.done():
            self.future.set_result(value)

    def next_deadline(self) -> float:
        """When the hub should call :meth:`on_timer` next."""
        return self.deadline

    def reject(self, exc: BaseException) -> None:
        self.finished = True
        self.deadline = math.inf
        if not self.future.done():
            self.future.set_exception(exc)

    @abstractmethod
    def abandon(self, result: str, error: str) -> None:
        """Complete without running (hub closing, vehicle unknown); subclasses build the value."""
