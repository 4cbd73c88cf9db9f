"""The brain's own settings (beyond the scenario's ``[planner]`` and ``[tracker.*]``)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BrainConfig", "POSITION_SOURCES"]

POSITION_SOURCES = ("both", "tracker", "telemetry")


@dataclass(frozen=True)
class BrainConfig:
    """Parameters of :class:`gcs.brain.Brain`.

    Parameters
    ----------
    position_source : {"both", "tracker", "telemetry"}
        Where agent positions come from: the agent tracker (the paper's measurement-only
        mode), the vehicles' telemetry, or telemetry while fresh and the tracker otherwise.
    telemetry_fresh_s : float
        Telemetry older than this (s) is not used as the agent's position.
    agent_timeout_s : float
        An agent with neither a track nor telemetry for this long (s) is lost; its target
        is reassigned at the next replan check.
    agent_gate_m : float
        Largest distance (m) at which an agent track is associated with a vehicle.
    target_gate_m : float
        Largest distance (m) at which a new target track takes over a known target's id.
    confirm_scans : int
        A target track counts after being estimated on this many scans in a row, so a
        clutter-born track does not trigger a replan.
    drop_scans : int
        A target counts as gone after its track is missing this many scans in a row.
    lead_time_s : float
        Replans start from the point the vehicle reaches after this long on its current
        heading, so the first waypoint is ahead of a fixed-wing, not behind it.
    switch_margin : float
        Keep the current assignment unless the new one is shorter by this fraction, so
        the swarm does not dither between near-equal assignments.
    intercept : bool
        Aim at where a moving target will be when the agent gets there (beyond the paper).
    intercept_iterations : int
        Fixed-point iterations of the intercept time.
    intercept_horizon_s : float
        Predict a target's motion at most this far ahead (s).
    drop_agent_detections : bool
        Remove from the target filter's input the detections the agents explain, so agents
        arriving near targets do not spawn false targets (beyond the paper).
    link_grace_s : float
        A vehicle whose MAVLink link is lost keeps flying its last mission, but can no
        longer be re-tasked. For this long (feed s) it keeps its target, so a short link
        outage costs nothing; after that its target goes to a vehicle that can be
        commanded. It rejoins the plan when its link is back and its mission has been
        downloaded and compared with the plan.
    """

    position_source: str = "both"
    telemetry_fresh_s: float = 2.0
    agent_timeout_s: float = 10.0
    agent_gate_m: float = 150.0
    target_gate_m: float = 300.0
    confirm_scans: int = 3
    drop_scans: int = 5
    lead_time_s: float = 3.0
    switch_margin: float = 0.1
    intercept: bool = True
    intercept_iterations: int = 12
    intercept_horizon_s: float = 30.0
    drop_agent_detections: bool = True
    link_grace_s: float = 20.0

    def __post_init__(self) -> None:
        if self.position_source not in POSITION_SOURCES:
            raise ValueError(f"position_source must be one of {POSITION_SOURCES}, got {self.position_source!r}")
        for name in ("telemetry_fresh_s", "agent_timeout_s", "agent_gate_m", "target_gate_m", "link_grace_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if self.confirm_scans < 1 or self.drop_scans < 1 or self.intercept_iterations < 1:
            raise ValueError("confirm_scans, drop_scans and intercept_iterations must be >= 1")
        if not self.intercept_horizon_s > 0:
            raise ValueError("intercept_horizon_s must be > 0")
        if not self.lead_time_s >= 0 or not 0 <= self.switch_margin < 1:
            raise ValueError("lead_time_s must be >= 0 and switch_margin in [0, 1)")
