"""Starting a vehicle on its mission: arm, AUTO, mission start."""

from __future__ import annotations

__all__ = ["flies_mission", "start_mission"]


def flies_mission(mode: str | None) -> bool:
    """Whether ``mode`` flies the uploaded mission: ArduPilot's ``AUTO`` or PX4's ``MISSION``."""
    return bool(mode) and mode.upper() in ("AUTO", "MISSION")


def start_mission(hub, sysid: int, *, timeout_s: float = 10.0) -> list[dict]:
    """Arm vehicle ``sysid``, switch it to AUTO and start its mission, in that order.

    Each step waits for its acknowledgement (at most ``timeout_s``); a refused or timed-out
    step is reported and the next is still tried (a vehicle already armed refuses ARM and
    must still be switched to AUTO).

    Returns
    -------
    list of dict
        Per step: ``command``, ``ok``, ``result``.
    """
    steps = (("arm", hub.arm), ("mode AUTO", lambda s: hub.set_mode(s, "AUTO")), ("mission start", hub.mission_start))
    done = []
    for name, call in steps:
        try:
            r = call(sysid).result(timeout=timeout_s)
            done.append({"command": name, "ok": bool(getattr(r, "ok", True)), "result": str(getattr(r, "result", ""))})
        except Exception as exc:   # one vehicle's failure never stops the run
            done.append({"command": name, "ok": False, "result": f"{type(exc).__name__}: {exc}"})
    return done
