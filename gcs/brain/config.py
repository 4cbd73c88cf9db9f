"""The brain's own settings (beyond the scenario's ``[planner]`` and ``[tracker.*]``)."""

from __future__ import annotations

from dataclasses import dataclass

from .trackers import PAIRING_DEFAULT, PairingConfig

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
    target_acquire_s : float
        For this long (s) after a listed target appears, the tracks of the listed targets
        being acquired are bound to them jointly at every scan, by the most likely binding
        under their stated start spread, instead of each keeping the first track within its
        gate (:class:`gcs.brain.identity.TargetRegistry`, ``acquire_s``); 0: the first.
    confirm_scans : int
        A target track counts after being estimated on this many scans in a row, so a
        clutter-born track does not trigger a replan.
    drop_scans : int
        A target counts as gone after its track is missing this many scans in a row.
    lead_time_s : float
        Replans start from the point the vehicle reaches after this long on its current
        heading, so the first waypoint is ahead of a fixed-wing, not behind it.
    reassign_gain_s : float
        Hysteresis of the assignment, in seconds of flight: a fresh assignment replaces the
        one kept from the last plan (repaired: an agent whose target vanished or fell out of
        reach is given one of the targets nobody keeps) only when it saves more than this
        much total flight time, path lengths over each agent's speed, counting for every
        agent it sends to another target the time it spends turning onto the new aim point
        (:func:`gcs.brain.stability.turn_time_s`: heading error times
        :attr:`planner.mission.AgentSpec.turn_radius_m` over speed). An assignment that
        assigns more agents or more targets wins outright. Near-equal assignments (grid
        artefacts, a moved lead point, tracker noise) then do not flip the swarm.
    switch_margin : float
        A relative test on top of ``reassign_gain_s``: the saving must also exceed this
        fraction of the flight time the switching agents have left on their kept targets.
        The estimates' error grows with the time to go (an intercept point is a velocity
        estimate extrapolated up to ``intercept_horizon_s``; a reborn track's velocity
        restarts at zero and moves its aim hundreds of metres), so the margin does too. A
        fraction of the switching agents' time, not of the whole swarm's as before: a real
        improvement for a few agents of a large swarm still counts.
    path_change_m : float
        An agent that keeps its target gets a new mission only if the new path differs from
        the one it flies by more than this (m) and is faster by more than ``path_gain_s``,
        or if its aim point, within the window, moved at least the scenario's
        ``move_threshold_m`` times the aim's distance over the window's length (the whole
        threshold at the window's edge, less nearer: an aim not corrected is missed by the
        whole shift). The distance is the largest from a point of either path to the
        other (sampled every 10 m), both taken from the aircraft forward (the flown one from
        the end of its leg nearest the aircraft) and cut to the next ``path_window_s`` of
        flight (:func:`gcs.brain.stability.path_change`). A failed upload, a mission lost
        or changed over a link outage, an agent joining or reaching its aim point without
        its target always send.
    path_gain_s : float
        Seconds a path beyond ``path_change_m`` must save over staying on the flown path to
        the end of the window and flying on to the new aim from there (grid path lengths):
        through a dense obstacle field successive plans often take another route of about
        the same length, which is not worth an upload.
    path_window_s : float
        How much of each path the comparison covers (s of flight at the agent's speed). A
        far aim point that moved shows within it as a change of the path's direction;
        flying a while towards a stale far aim costs a detour second order in the angle,
        and the aim is compared on its own once it is within the window.
    imminent_entry_s : float
        An aircraft on its way to its target (loiters joined from outside) is not sent a
        mission whose flight, predicted from its state now, enters a blocked cell within
        this many seconds, when the rest of the mission it flies, predicted from the same
        state, enters none, was predicted to reach its target, and still circles over it
        (``Brain._keeps_clear_flight``): a later plan, from another point, cannot mend an
        entry that close (measured on the street grid: such a mission sent to an aircraft
        in a street put it into the building beside it 3 s later). 0: always sent, as
        before. Holding aircraft back from every mission predicted into a cell made the
        paper's missions 10-15 % longer.
    stale_circle_s : float
        How long a circling aircraft is still kept on its circle (``Brain._keeps_clear_flight``:
        against a mission predicted near a blocked cell) once that circle no longer passes
        over its aim; then the new mission is sent. Default: one replan period at the paper's
        rate (one more check, from another point of the circle). Unbounded, the last agent of
        single seeds of the paper's maps circled where its target had been for minutes
        (fitted/l1: missions done at 368-628 s). 0: not kept at all.
    stale_into_s : float
        The same against a mission predicted *into* a blocked cell (where the obstacles are
        fenced such a mission is never sent). 5 s here too made two street-grid seeds of 20
        enter a building (fitted/l1; 10 s the same); 20 s none.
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
    pairing : PairingConfig
        What the two filters share and what the agent filter is told beyond the scans
        (issue 17 part 2: joint exclusion, the agents' known count and speed,
        re-acquisition, telemetry updates; :class:`gcs.brain.trackers.PairingConfig`).
        Default :data:`gcs.brain.trackers.PAIRING_DEFAULT`; ``PairingConfig()`` (every
        part off) is the brain as before issue 17 part 2, bit for bit. A dict of its
        fields (a journal's record) is accepted and converted.
    """

    position_source: str = "both"
    telemetry_fresh_s: float = 2.0
    agent_timeout_s: float = 10.0
    agent_gate_m: float = 150.0
    target_gate_m: float = 300.0
    target_acquire_s: float = 20.0
    confirm_scans: int = 3
    drop_scans: int = 5
    lead_time_s: float = 3.0
    reassign_gain_s: float = 10.0
    switch_margin: float = 0.25
    path_change_m: float = 50.0
    path_gain_s: float = 5.0
    path_window_s: float = 60.0
    imminent_entry_s: float = 20.0
    stale_circle_s: float = 5.0
    stale_into_s: float = 20.0
    intercept: bool = True
    intercept_iterations: int = 12
    intercept_horizon_s: float = 30.0
    drop_agent_detections: bool = True
    link_grace_s: float = 20.0
    pairing: PairingConfig = PAIRING_DEFAULT

    def __post_init__(self) -> None:
        if isinstance(self.pairing, dict):       # as a journal records it (dataclasses.asdict)
            try:
                object.__setattr__(self, "pairing", PairingConfig(**self.pairing))
            except TypeError as exc:
                raise ValueError(f"pairing: {exc}") from None
        if not isinstance(self.pairing, PairingConfig):
            raise ValueError("pairing must be a PairingConfig")
        if self.position_source not in POSITION_SOURCES:
            raise ValueError(f"position_source must be one of {POSITION_SOURCES}, got {self.position_source!r}")
        for name in ("telemetry_fresh_s", "agent_timeout_s", "agent_gate_m", "target_gate_m", "link_grace_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if self.confirm_scans < 1 or self.drop_scans < 1 or self.intercept_iterations < 1:
            raise ValueError("confirm_scans, drop_scans and intercept_iterations must be >= 1")
        if not self.intercept_horizon_s > 0:
            raise ValueError("intercept_horizon_s must be > 0")
        if not 0 <= self.target_acquire_s < float("inf"):
            raise ValueError("target_acquire_s must be finite and >= 0")
        if not self.lead_time_s >= 0 or not 0 <= self.switch_margin < 1:
            raise ValueError("lead_time_s must be >= 0 and switch_margin in [0, 1)")
        if not 0 <= self.reassign_gain_s < float("inf") or not 0 <= self.path_gain_s < float("inf"):
            raise ValueError("reassign_gain_s and path_gain_s must be finite and >= 0")
        if not 0 <= self.imminent_entry_s < float("inf"):
            raise ValueError("imminent_entry_s must be finite and >= 0")
        if not 0 <= self.stale_circle_s < float("inf") or not 0 <= self.stale_into_s < float("inf"):
            raise ValueError("stale_circle_s and stale_into_s must be finite and >= 0")
        if not 0 < self.path_change_m < float("inf") or not 0 < self.path_window_s < float("inf"):
            raise ValueError("path_change_m and path_window_s must be finite and > 0")
