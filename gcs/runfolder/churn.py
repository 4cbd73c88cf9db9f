"""How much a run re-tasked its vehicles: target switches and uploads per vehicle per minute.

Both come from the orders alone (no truth), so a live run and an offline run report them
alike. A *target switch* is an order that sends a vehicle to another target than its
previous order did (its first order is not a switch); every order is one mission upload.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["order_churn"]


def order_churn(orders: Iterable, *, n_vehicles: int, duration_s: float) -> dict:
    """Target switches and uploads, in total and per vehicle per minute.

    Parameters
    ----------
    orders : iterable of gcs.brain.MissionOrder
        In the order they were issued.
    n_vehicles : int
        Vehicles of the scenario.
    duration_s : float
        Mission time the orders span (s).

    Returns
    -------
    dict
        ``target_switches``, ``uploads``, ``target_switches_per_agent_min``,
        ``uploads_per_vehicle_min`` (None when the duration or the fleet is empty).
    """
    last: dict[int, int] = {}
    switches = uploads = 0
    for o in orders:
        uploads += 1
        if o.agent in last and last[o.agent] != o.target_id:
            switches += 1
        last[o.agent] = o.target_id
    per = n_vehicles * duration_s / 60.0
    return {"target_switches": switches, "uploads": uploads,
            "target_switches_per_agent_min": round(switches / per, 4) if per > 0 else None,
            "uploads_per_vehicle_min": round(uploads / per, 4) if per > 0 else None}
