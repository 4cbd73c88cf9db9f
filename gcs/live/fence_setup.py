"""Each vehicle's own geofence: the area to stay in, the obstacles to stay out of.

Before the first mission, every vehicle is sent the area as an inclusion polygon and the
obstacles as exclusion rectangles (:func:`planner.fence.plan_fence`), largest first; the
upload is checked by downloading the fence back, and then the fence is enabled. A vehicle's
fence storage is small: when it answers ``MAV_MISSION_NO_SPACE``, the fence is cut to half
its rectangles until one fits, then grown back by halving the gap a few times, and what
was left out is said. A vehicle that refuses fences (``MAV_MISSION_UNSUPPORTED``, a
refusal of any other kind, a timeout) still flies its missions; the outcome says why it has
no fence. Nothing is retried forever: at most :data:`MAX_ATTEMPTS` uploads per vehicle.

Enabling (ArduPilot): ``FENCE_TYPE`` gets its polygon bit (4) if it lacks it, then
``FENCE_ENABLE = 1``, both by ``PARAM_SET`` checked by the echo, when the vehicle's
parameters were read; otherwise ``MAV_CMD_DO_FENCE_ENABLE``. Other autopilots: uploaded and
checked, not enabled (their fence switches are other parameters; docs/mavlink.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from planner.fence import FencePlan, plan_fence
from planner.grid import OccupancyGrid

from ..mavlink import mavlink
from ..missions.fence import MISSION_TYPE_FENCE, build_fence, fence_differs

__all__ = ["FenceOutcome", "MAX_ATTEMPTS", "set_up_fence"]

#: Most fence uploads tried for one vehicle (the cuts to fit its storage included).
MAX_ATTEMPTS = 10
#: Growing steps after the first fit (each halves the gap to the first size that did not).
REFINE_STEPS = 3
POLYGON_BIT = 4
#: ``FENCE_TYPE`` bit of the altitude ceiling, and the room kept below it (m).
ALT_MAX_BIT = 1
CEILING_MARGIN_M = 10.0
#: Longest wait (s) for the vehicle's parameters before enabling by command instead.
PARAMS_WAIT_S = 3.0


@dataclass(frozen=True)
class FenceOutcome:
    """What one vehicle's fence came to.

    Parameters
    ----------
    sysid : int
    result : str
        ``ENABLED``; ``UPLOADED`` (checked, not enabled); ``REFUSED`` (the vehicle refused
        it: no fence); ``FAILED`` (upload, check or enable went wrong).
    detail : str
        In words: the plan's summary, or what went wrong.
    kept, left_out, cells_left_out, vertices : int
        Exclusion rectangles on board and not, blocked cells not covered, fence vertices.
    uploads : int
    """

    sysid: int
    result: str
    detail: str
    kept: int = 0
    left_out: int = 0
    cells_left_out: int = 0
    vertices: int = 0
    uploads: int = 0

    @property
    def ok(self) -> bool:
        return self.result in ("ENABLED", "UPLOADED")


def _plan_with(full: FencePlan, grid: OccupancyGrid, k: int) -> FencePlan:
    return plan_fence(grid, max_vertices=4 + 4 * k, obstacles=full.obstacles, margin_m=full.margin_m) \
        if k < len(full.kept) else full


def set_up_fence(hub, sysid: int, frame, grid: OccupancyGrid, *, obstacles: bool = True, margin_m: float = 0.0,
                 flight_alt_m: float | None = None, timeout_s: float = 60.0) -> FenceOutcome:
    """Upload, check and enable vehicle ``sysid``'s fence (blocking; run it off the main loop).

    Parameters
    ----------
    hub : MavlinkHub
    sysid : int
    frame : LocalFrame
        The mission's ENU origin.
    grid : OccupancyGrid
    obstacles : bool, keyword-only
        Fence the obstacles too (``[run] fence = "area+obstacles"``), not only the area.
    margin_m : float, keyword-only
        The inclusion polygon is the area grown by this (``[run] fence_margin_m``).
    flight_alt_m : float, optional
        The vehicle's flight altitude: a fence whose ceiling (``FENCE_TYPE`` bit 1,
        ``FENCE_ALT_MAX``) is below it would breach at once, and is not enabled.
    timeout_s : float
        Longest wait for one hub operation.
    """
    full = plan_fence(grid, obstacles=obstacles, margin_m=margin_m)
    fits, too_big = None, None       # rectangle counts known to fit / not to fit
    k, uploads, refined, last = len(full.kept), 0, 0, None
    while uploads < MAX_ATTEMPTS:
        r = hub.upload_mission(sysid, build_fence(frame, _plan_with(full, grid, k)),
                               mission_type=MISSION_TYPE_FENCE).result(timeout=timeout_s)
        uploads += 1
        last = r
        if r.ok:
            fits = k
        elif r.result == "MAV_MISSION_NO_SPACE" and k > 0:
            too_big = k
        else:
            refused = r.result.startswith("MAV_MISSION_")
            return FenceOutcome(sysid, "REFUSED" if refused else "FAILED",
                                f"fence upload {'refused' if refused else 'failed'}: {r.result}"
                                + (f" ({r.error})" if r.error else "") + "; flying without a fence", uploads=uploads)
        if fits is None:
            k //= 2                  # halve until one fits
            continue
        if too_big is None or too_big - fits <= 1 or refined >= REFINE_STEPS:
            break
        refined += 1                 # then grow back into the gap
        k = (fits + too_big) // 2
    if fits is None:
        return FenceOutcome(sysid, "FAILED", f"no fence fitted in {uploads} uploads: {last.result}", uploads=uploads)
    plan = _plan_with(full, grid, fits)
    items = build_fence(frame, plan)
    if k != fits:
        # The last try did not fit: what the vehicle holds now is not known; send the fit again.
        r = hub.upload_mission(sysid, items, mission_type=MISSION_TYPE_FENCE).result(timeout=timeout_s)
        uploads += 1
        if not r.ok:
            return FenceOutcome(sysid, "FAILED", f"fence upload failed: {r.result}", uploads=uploads)
    kw = dict(kept=len(plan.kept), left_out=len(plan.left_out), cells_left_out=plan.cells_left_out,
              vertices=plan.n_vertices, uploads=uploads)
    try:
        onboard = hub.download_mission(sysid, mission_type=MISSION_TYPE_FENCE).result(timeout=timeout_s)
    except Exception as exc:  # noqa: BLE001 - a failed check is reported; the mission still flies
        return FenceOutcome(sysid, "FAILED", f"fence check by download failed: {exc}", **kw)
    diff = fence_differs(items, onboard)
    if diff is not None:
        return FenceOutcome(sysid, "FAILED", f"fence check by download: {diff}", **kw)
    v = hub.vehicle(sysid)
    if v is None or v.autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return FenceOutcome(sysid, "UPLOADED", plan.summary() + "; checked, not enabled (not an ArduPilot vehicle)",
                            **kw)
    ceiling = _ceiling_below(hub.parameters(sysid), flight_alt_m)
    if ceiling:
        return FenceOutcome(sysid, "UPLOADED", plan.summary() + f"; checked, not enabled: {ceiling}", **kw)
    enabled, how = _enable(hub, sysid, timeout_s)
    if not enabled:
        return FenceOutcome(sysid, "FAILED", plan.summary() + f"; checked, but enabling failed: {how}", **kw)
    return FenceOutcome(sysid, "ENABLED", plan.summary() + f"; {how}", **kw)


def _ceiling_below(params: dict, flight_alt_m: float | None) -> str:
    """Why the vehicle's own altitude fence would breach at the flight altitude ("" if not)."""
    ftype, alt_max = params.get("FENCE_TYPE"), params.get("FENCE_ALT_MAX")
    if flight_alt_m is None or ftype is None or alt_max is None or not int(ftype.value) & ALT_MAX_BIT:
        return ""
    if float(alt_max.value) >= flight_alt_m + CEILING_MARGIN_M:
        return ""
    return (f"FENCE_ALT_MAX {float(alt_max.value):g} m is below the flight altitude {flight_alt_m:g} m "
            f"(+{CEILING_MARGIN_M:g} m) with the altitude fence on (FENCE_TYPE {int(ftype.value)}): raise it on the "
            "vehicle")


def _enable(hub, sysid: int, timeout_s: float) -> tuple[bool, str]:
    # The parameters are fetched beside the fence; give a late fetch a moment.
    deadline = time.monotonic() + PARAMS_WAIT_S
    params = hub.parameters(sysid)
    while "FENCE_ENABLE" not in params and time.monotonic() < deadline:
        time.sleep(0.1)
        params = hub.parameters(sysid)
    if "FENCE_ENABLE" not in params:
        r = hub.command_long(sysid, mavlink.MAV_CMD_DO_FENCE_ENABLE, (1.0,)).result(timeout=timeout_s)
        return r.ok, f"enabled by MAV_CMD_DO_FENCE_ENABLE ({r.result})" if r.ok else f"MAV_CMD_DO_FENCE_ENABLE {r.result}"
    said = []
    ftype = params.get("FENCE_TYPE")
    if ftype is not None and not int(ftype.value) & POLYGON_BIT:
        value = float(int(ftype.value) | POLYGON_BIT)
        r = hub.set_parameter(sysid, "FENCE_TYPE", value).result(timeout=timeout_s)
        if not r.ok:
            return False, f"FENCE_TYPE {value:g}: {r.result}"
        said.append(f"FENCE_TYPE {int(ftype.value)} -> {int(value)} (polygons on)")
    r = hub.set_parameter(sysid, "FENCE_ENABLE", 1.0).result(timeout=timeout_s)
    if not r.ok:
        return False, f"FENCE_ENABLE = 1: {r.result}"
    return True, "enabled (" + ", ".join(said + ["FENCE_ENABLE = 1"]) + ")"
