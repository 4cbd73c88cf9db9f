"""``events.jsonl``: what the ground station decided and did, one JSON object per line.

Every line has ``kind``; the live run adds ``wall`` (Unix time). The records the live and
the offline runs share are built here, so the two folders read the same:

``mission``
    An order sent to a vehicle: ``t`` (feed s), ``sysid``, ``target`` (target id),
    ``plan`` (plan index), ``reason``, ``waypoints`` (ENU m), and live ``items``.
``replan``
    ``t``, ``plan``, ``reasons``, ``assignments`` (``[agent index, target id]``), ``kept``,
    ``compute_ms``.

Live runs add ``discovery``, ``upload``, ``command``, ``vehicle`` (hub events),
``reconcile``, ``feed-rejected``, ``health``, ``resume``, ``mission-complete`` and ``end``
(the run's metrics); see ``docs/run.md``.
"""

from __future__ import annotations

from ..brain import MissionOrder, ReplanRecord

__all__ = ["mission_event", "replan_event"]


def mission_event(order: MissionOrder, *, items: int | None = None) -> dict:
    """The ``mission`` record of an order (``items``: mission items uploaded, live only)."""
    e = {"kind": "mission", "t": round(order.t, 3), "sysid": order.agent + 1, "target": order.target_id,
         "plan": order.plan_index, "reason": order.reason}
    if items is not None:
        e["items"] = int(items)
    if order.loiter_radius_m is not None:
        e["loiter_radius_m"] = round(float(order.loiter_radius_m), 1)
    if getattr(order, "loiter_direction", 1) == -1:
        e["loiter_direction"] = -1          # counter-clockwise (clockwise, the default, is not written)
    if order.loiter_note:
        e["loiter_note"] = order.loiter_note
    if order.flyable is not None:
        e["flyable"] = order.flyable
        if not order.flyable:
            e["not_flyable"] = order.not_flyable
        elif order.caution:
            e["caution"] = order.caution
    e["waypoints"] = [[round(float(x), 2), round(float(y), 2)] for x, y in order.waypoints]
    if order.acceptance_m is not None:
        e["acceptance_m"] = [round(float(a), 1) for a in order.acceptance_m]
    return e


def replan_event(r: ReplanRecord) -> dict:
    """The ``replan`` record of one replan."""
    return {"kind": "replan", "t": round(r.t, 3), "plan": r.plan_index, "reasons": list(r.reasons),
            "assignments": [[a, tid] for a, tid in r.assignments], "kept": r.kept_previous,
            "compute_ms": round(r.compute_s * 1e3, 2)}
