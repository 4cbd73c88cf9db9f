"""The rules by which the ground station tells a vehicle that left its mission by itself."""

from dataclasses import dataclass

from gcs.live.control import TEXT_WINDOW_S, ControlWatch


@dataclass(frozen=True)
class V:
    mode: str
    armed: bool = True
    link_ok: bool = True
    last_heartbeat: float = 0.0


def test_a_vehicle_is_watched_once_heard_flying_its_mission():
    w = ControlWatch()
    assert w.update({1: V("MANUAL", last_heartbeat=1.0)}, 1.0) == []     # not started yet: nothing
    assert w.update({1: V("AUTO", last_heartbeat=2.0)}, 2.0) == []
    [c] = w.update({1: V("FBWA", last_heartbeat=3.0)}, 3.0)
    assert (c.sysid, c.commandable, c.mode) == (1, False, "FBWA") and "its pilot" in c.why
    assert w.released(1) and w.released_sysids() == [1]
    assert w.update({1: V("FBWA", last_heartbeat=4.0)}, 4.0) == []       # said once
    [back] = w.update({1: V("AUTO", last_heartbeat=5.0)}, 5.0)
    assert back.commandable and back.why == "back in AUTO" and not w.released(1)


def test_the_warning_before_it_left_is_the_reason():
    w = ControlWatch()
    w.update({2: V("AUTO", last_heartbeat=1.0)}, 1.0)
    w.on_text(2, "Fence breached: polygon", 2, 9.0)
    w.on_text(2, "Mission: 3 WP", 6, 9.5)                 # info: not a warning
    [c] = w.update({2: V("RTL", last_heartbeat=10.0)}, 10.0)
    assert c.why == 'left its mission for RTL after "Fence breached: polygon"'
    # A warning older than the window is not taken as the reason.
    w2 = ControlWatch()
    w2.update({2: V("AUTO", last_heartbeat=1.0)}, 1.0)
    w2.on_text(2, "Battery 1 is low", 2, 1.0)
    [c2] = w2.update({2: V("RTL", last_heartbeat=20.0)}, 1.0 + TEXT_WINDOW_S + 1.0)
    assert "Battery" not in c2.why


def test_disarmed_in_auto_left_its_mission_and_mission_mode_of_px4_counts():
    w = ControlWatch()
    w.update({1: V("MISSION", last_heartbeat=1.0), 2: V("AUTO", last_heartbeat=1.0)}, 1.0)
    changes = w.update({1: V("MISSION", armed=False, last_heartbeat=2.0), 2: V("AUTO", last_heartbeat=2.0)}, 2.0)
    assert [(c.sysid, c.commandable, c.armed) for c in changes] == [(1, False, False)]
    assert "disarmed" in changes[0].why


def test_stale_heartbeats_links_down_and_skipped_vehicles_change_nothing():
    w = ControlWatch()
    w.update({1: V("AUTO", last_heartbeat=5.0)}, 5.0)
    # The snapshot still holds a heartbeat from before it was seen on its mission.
    assert w.update({1: V("LOITER", last_heartbeat=4.0)}, 6.0) == []
    assert w.update({1: V("LOITER", link_ok=False, last_heartbeat=7.0)}, 7.0) == []
    assert w.update({1: V("LOITER", last_heartbeat=8.0)}, 8.0, skip={1}) == []
    # A vehicle that rebooted and is to be started again starts over.
    w.forget(1)
    assert w.update({1: V("LOITER", last_heartbeat=9.0)}, 9.0) == []
    [c] = w.update({1: V("AUTO", last_heartbeat=10.0)}, 10.0) or [None]
    assert c is None, "a vehicle seen on its mission for the first time is no change"


def test_an_operator_hold_is_not_undone_by_heartbeats_sent_before_it_took_effect():
    w = ControlWatch()
    w.update({3: V("AUTO", last_heartbeat=1.0)}, 1.0)
    w.operator_release(3)
    assert w.released(3)
    # Still AUTO while the command is on its way (a loaded link: seconds): nothing changes.
    assert w.update({3: V("AUTO", last_heartbeat=2.0)}, 2.0) == []
    assert w.update({3: V("AUTO", last_heartbeat=3.0)}, 3.0) == []
    w.operator_answered(3, 3.5)
    assert w.update({3: V("LOITER", last_heartbeat=4.0)}, 4.0) == []     # the hold, not a change of its own
    [back] = w.update({3: V("AUTO", last_heartbeat=6.0)}, 6.0)          # resumed
    assert back.commandable and back.why == "back in AUTO"


def test_a_refused_operator_hold_comes_back_at_once():
    w = ControlWatch()
    w.update({3: V("AUTO", last_heartbeat=1.0)}, 1.0)
    w.operator_release(3)
    w.operator_answered(3, 2.0)
    [back] = w.update({3: V("AUTO", last_heartbeat=2.5)}, 2.5)
    assert back.commandable
