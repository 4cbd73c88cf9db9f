"""Results, errors and timing options of the mission and command clients."""

from __future__ import annotations

from dataclasses import dataclass

from ._pymavlink import mavlink

__all__ = ["CommandResult", "CommandTimeouts", "MissionTimeouts", "MissionTransferError", "TransferResult",
           "command_name", "mission_result_name", "mav_result_name"]


@dataclass(frozen=True)
class TransferResult:
    """Outcome of one mission operation (upload, download, clear).

    Parameters
    ----------
    ok : bool
        Everything asked succeeded (upload, then set-current and verify when asked).
    result : str
        ``MAV_MISSION_RESULT`` name of the vehicle's last answer (``MAV_MISSION_ACCEPTED``,
        ``MAV_MISSION_NO_SPACE``, ...), or ``TIMEOUT`` / ``NOT_CONNECTED`` /
        ``MAVLINK1_PEER`` / ``CLOSED`` / ``VERIFY_MISMATCH`` / ``SET_CURRENT_FAILED``.
    duration_s : float
        Wall time from the first message sent to the outcome.
    retries : int
        Messages the GCS re-sent on its own timers or after a DENIED (``MISSION_COUNT``,
        ``MISSION_REQUEST_LIST``, download ``MISSION_REQUEST_INT``, ``MISSION_CLEAR_ALL``).
    verified : bool or None
        Verify-by-download outcome; ``None`` when not asked (or not reached).
    error : str or None
        What went wrong, in words.
    sysid : int
    operation : str
        ``upload``, ``download`` or ``clear``.
    count : int
        Items in the mission.
    rerequests : int
        Upload: requests the vehicle repeated (it re-requests lost items itself).
    upload_s : float or None
        Upload: time from the first ``MISSION_COUNT`` to the end of the (last) upload pass,
        before set-current and verify; ``duration_s - upload_s`` is what they took.
    """

    ok: bool
    result: str
    duration_s: float
    retries: int
    verified: bool | None = None
    error: str | None = None
    sysid: int = 0
    operation: str = "upload"
    count: int = 0
    rerequests: int = 0
    upload_s: float | None = None


@dataclass(frozen=True)
class CommandResult:
    """Outcome of one command (``COMMAND_LONG`` answered by ``COMMAND_ACK``) or of a
    ``MISSION_SET_CURRENT`` (confirmed by ``MISSION_CURRENT``).

    Parameters
    ----------
    ok : bool
    command : str
        ``MAV_CMD_*`` name (or ``MISSION_SET_CURRENT``).
    result : str
        ``MAV_RESULT_*`` name, or ``TIMEOUT`` / ``NOT_CONNECTED`` / ``CLOSED`` /
        ``UNKNOWN_MODE`` / ``MAVLINK1_PEER``.
    duration_s : float
    retries : int
    error : str or None
    sysid : int
    """

    ok: bool
    command: str
    result: str
    duration_s: float
    retries: int
    error: str | None = None
    sysid: int = 0


class MissionTransferError(RuntimeError):
    """A download that failed; ``result`` holds the :class:`TransferResult`."""

    def __init__(self, result: TransferResult) -> None:
        super().__init__(f"vehicle {result.sysid}: mission {result.operation} failed: {result.result}"
                         + (f" ({result.error})" if result.error else ""))
        self.result = result


@dataclass(frozen=True)
class MissionTimeouts:
    """Mission protocol timing (wall clock), the MAVLink spec's and QGroundControl's values.

    Parameters
    ----------
    transfer_s : float
        Wait for the vehicle's answer to ``MISSION_COUNT``, ``MISSION_REQUEST_LIST``,
        ``MISSION_CLEAR_ALL``, ``MISSION_SET_CURRENT``, and for the final ``MISSION_ACK``.
    item_s : float
        Download: wait for one requested item before requesting it again.
    max_retries : int
        Re-sends per wait (per item on download) before the operation fails.
    stall_factor : float
        Upload in progress: the vehicle paces the transfer and re-requests lost items itself
        (ArduPilot after 1 s, the simulator and PX4 after 0.25 s); the GCS re-sends ``MISSION_COUNT``
        (which restarts the transfer from item 0) only after ``stall_factor * transfer_s``
        without a request, so a few lost re-requests in a row do not throw away the items
        already accepted.
    backoff_s, backoff_max_s : float
        Delay before retry ``k`` (1-based) after a DENIED, a cancel or a timeout:
        ``min(backoff_s * 2**(k-1), backoff_max_s)``.
    verify_attempts : int
        Downloads tried when verifying an upload (a verify download can time out on a very
        lossy link although the mission is intact).
    download_window : int or None
        Download requests in flight at once. ``None`` (default): 8 for ArduPilot (it answers
        every ``MISSION_REQUEST_INT`` on its own, so lost items are re-requested in parallel
        instead of one after another; the simulator behaves the same), 1 for every other
        autopilot (the spec's sequential order, which PX4 requires).
    final_ack_s : float
        Upload with verify: after the last item was sent, how long without a new request
        before the missing final ``MISSION_ACK`` is settled by the verify download (a
        vehicle still waiting for the last item re-requests it well within this: the
        simulator and PX4 after 0.25 s, ArduPilot after 1 s). Without verify the upload
        waits ``stall_factor * transfer_s`` and restarts.
    """

    transfer_s: float = 1.5
    item_s: float = 0.25
    max_retries: int = 5
    stall_factor: float = 4.0
    backoff_s: float = 0.25
    backoff_max_s: float = 2.0
    verify_attempts: int = 3
    download_window: int | None = None
    final_ack_s: float = 1.5

    def __post_init__(self) -> None:
        if not (self.transfer_s > 0 and self.item_s > 0 and self.stall_factor >= 1 and self.backoff_s >= 0
                and self.final_ack_s > 0):
            raise ValueError("mission timeouts must be positive (stall_factor >= 1)")
        if self.max_retries < 0 or (self.download_window is not None and self.download_window < 1) \
                or self.verify_attempts < 1:
            raise ValueError("max_retries must be >= 0, download_window and verify_attempts >= 1")

    def window_for(self, autopilot: int) -> int:
        """Download requests in flight for a vehicle of this ``MAV_AUTOPILOT``."""
        if self.download_window is not None:
            return self.download_window
        return 8 if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else 1

    def first_answer_s(self, k: int) -> float:
        """Wait for the vehicle's answer to ``MISSION_COUNT`` / ``MISSION_REQUEST_LIST`` on
        try ``k`` (0-based): ``min(item_s * 2**k, transfer_s)``. The answer is immediate on
        the vehicle, so a lost one is re-sent after one item timeout; the wait doubles up to
        ``transfer_s`` so a slow radio link still gets its answer in."""
        return min(self.item_s * 2 ** max(0, k), self.transfer_s)

    def backoff(self, k: int) -> float:
        """Delay before retry ``k`` (1-based)."""
        return min(self.backoff_s * 2 ** max(0, k - 1), self.backoff_max_s)


@dataclass(frozen=True)
class CommandTimeouts:
    """Command protocol timing.

    Parameters
    ----------
    ack_s : float
        Wait for ``COMMAND_ACK`` before re-sending (with ``confirmation`` + 1).
    max_retries : int
    in_progress_s : float
        Longest wait after ``MAV_RESULT_IN_PROGRESS`` for the final ACK.
    backoff_s : float
        Delay before a retry after ``TEMPORARILY_REJECTED``.
    """

    ack_s: float = 1.0
    max_retries: int = 3
    in_progress_s: float = 10.0
    backoff_s: float = 0.25

    def __post_init__(self) -> None:
        if not (self.ack_s > 0 and self.in_progress_s > 0 and self.backoff_s >= 0) or self.max_retries < 0:
            raise ValueError("command timeouts must be positive")


def _enum_name(enum: str, value: int) -> str:
    entry = mavlink.enums.get(enum, {}).get(int(value))
    return entry.name if entry is not None else f"{enum}({int(value)})"


def mission_result_name(value: int) -> str:
    """``MAV_MISSION_RESULT`` name, e.g. ``MAV_MISSION_NO_SPACE``."""
    return _enum_name("MAV_MISSION_RESULT", value)


def mav_result_name(value: int) -> str:
    """``MAV_RESULT`` name, e.g. ``MAV_RESULT_DENIED``."""
    return _enum_name("MAV_RESULT", value)


def command_name(value: int) -> str:
    """``MAV_CMD`` name, e.g. ``MAV_CMD_MISSION_START``."""
    return _enum_name("MAV_CMD", value)
