"""A listed target's stated start spread (``[[targets]] sigma_pos_m``, ``sigma_vel``) widens
its gate until a track is bound to it: a target that starts 430 m from its nominal
position (2.9 sigma at 150 m per axis, as on paper-random) keeps its id and its priority
instead of becoming a found target."""

import numpy as np
import pytest

from gcs.brain.identity import SEED_GATE_SIGMAS, TargetRegistry

BOUNDS = (-5000.0, -5000.0, 5000.0, 5000.0)
NOMINAL = [[2700.0, 200.0], [2700.0, 600.0], [2700.0, 1000.0]]


def _registry(**spread):
    return TargetRegistry(NOMINAL, np.zeros((3, 2)), [0.0, 0.0, 0.0], t0=0.0, gate_m=300.0, confirm_scans=3,
                          drop_scans=3, bounds=BOUNDS, **spread)


def test_a_target_far_from_its_nominal_start_keeps_its_id_when_its_spread_is_stated():
    tracks = [(1, 0), (1, 1), (1, 2)]
    xy = [[2604.0, 259.0], [2641.0, 765.0], [2299.0, 834.0]]   # paper-random seed 1: the third 434 m off
    plain = _registry()
    plain.update(1.0, tracks, xy, np.zeros((3, 2)))
    assert plain.label_of(2) is None and plain.ids_by_label()[(1, 2)] == 3      # a new, found id
    wide = _registry(seeds_sigma_m=[150.0] * 3, seeds_sigma_v=[4.0] * 3)
    wide.update(1.0, tracks, xy, np.zeros((3, 2)))
    assert wide.ids_by_label() == {(1, 0): 0, (1, 1): 1, (1, 2): 2}


def test_the_wide_gate_is_the_seeds_and_ends_once_a_track_is_bound():
    reg = _registry(seeds_sigma_m=[150.0] * 3, seeds_sigma_v=[4.0] * 3)
    g = reg._targets[0]
    assert g.gate(0.0, 300.0) == pytest.approx(SEED_GATE_SIGMAS * 150.0)
    assert g.gate(30.0, 300.0) == pytest.approx(SEED_GATE_SIGMAS * np.hypot(150.0, 120.0))
    for t in (1.0, 2.0, 3.0):                 # held for confirm_scans scans: established
        reg.update(t, [(1, 0)], [[2650.0, 210.0]], np.zeros((1, 2)))
    assert g.gate(3.0, 300.0) == 300.0
    # Its track dies; a successor 500 m off is not taken for it (the fixed gate again).
    reg.update(4.0, [], np.zeros((0, 2)), np.zeros((0, 2)))
    reg.update(5.0, [(3, 0)], [[2150.0, 210.0]], np.zeros((1, 2)))
    assert reg.label_of(0) is None


def test_a_first_track_that_held_the_id_for_less_than_confirm_scans_gives_the_seed_back():
    # Held for one scan, then gone: the target is at its nominal position with its stated
    # spread again, so the next track 500 m off takes it, where an established one would not.
    reg = _registry(seeds_sigma_m=[150.0] * 3, seeds_sigma_v=[4.0] * 3)
    g = reg._targets[0]
    reg.update(1.0, [(1, 0)], [[2650.0, 210.0]], np.zeros((1, 2)))
    reg.update(2.0, [], np.zeros((0, 2)), np.zeros((0, 2)))
    np.testing.assert_array_equal(g.predicted(2.0), NOMINAL[0])
    assert g.gate(2.0, 300.0) == pytest.approx(SEED_GATE_SIGMAS * np.hypot(150.0, 8.0))
    reg.update(3.0, [(3, 0)], [[2200.0, 210.0]], np.zeros((1, 2)))
    assert reg.label_of(0) == (3, 0)


def test_a_label_that_jumps_out_of_its_gate_is_matched_again():
    # paper-random seed 12: label (0, 2) took target 1's detections first (nearer seed 2's
    # nominal position than seed 1's), then jumped 335 m in a second onto target 2, and
    # target 1 went on under a new label. Each id ends on its own target's track.
    reg = _registry(seeds_sigma_m=[150.0] * 3, seeds_sigma_v=[4.0] * 3)
    reg.update(1.0, [(0, 2)], [[2684.0, 838.0]], np.zeros((1, 2)))
    assert reg.ids_by_label() == {(0, 2): 2}
    reg.update(2.0, [(0, 2)], [[2585.0, 1158.0]], np.zeros((1, 2)))
    assert reg.ids_by_label() == {(0, 2): 2} and reg.relabelled == 1     # back on seed 2, not a found id
    reg.update(3.0, [(0, 2), (3, 1)], [[2582.0, 1160.0], [2668.0, 849.0]], np.zeros((2, 2)))
    assert reg.ids_by_label() == {(0, 2): 2, (3, 1): 1}
    # Within the gate the same label is simply followed (no relabelling).
    reg.update(4.0, [(0, 2), (3, 1)], [[2570.0, 1170.0], [2665.0, 856.0]], np.zeros((2, 2)))
    assert reg.ids_by_label() == {(0, 2): 2, (3, 1): 1} and reg.relabelled == 1


def test_competing_tracks_go_to_the_nearest_seed_in_units_of_their_gates():
    # Two tracks between seeds 1 and 2, each nearer its own seed: each takes that seed's id.
    reg = _registry(seeds_sigma_m=[150.0] * 3, seeds_sigma_v=[0.0] * 3)
    reg.update(1.0, [(1, 0), (1, 1)], [[2700.0, 900.0], [2700.0, 700.0]], np.zeros((2, 2)))
    assert reg.ids_by_label() == {(1, 0): 2, (1, 1): 1}


def test_listed_targets_being_acquired_are_bound_jointly_by_their_stated_spread():
    # paper-random seed 12: target 1's track appears first, nearer seed 2's nominal position
    # (162 m) than its own (238 m), and takes id 2; a scan later target 2's track appears
    # 195 m from seed 2. Bound jointly, each goes to its own seed (the least sum of squared
    # distances in units of the gates); kept first-come, target 2 becomes a found target.
    t1, t2 = [2684.0, 838.0], [2585.0, 1158.0]
    first = _registry(seeds_sigma_m=[150.0] * 3, seeds_sigma_v=[4.0] * 3)
    joint = _registry(seeds_sigma_m=[150.0] * 3, seeds_sigma_v=[4.0] * 3, acquire_s=20.0)
    for reg in (first, joint):
        reg.update(1.0, [(1, 0)], [t1], np.zeros((1, 2)))
        assert reg.ids_by_label() == {(1, 0): 2}
        reg.update(2.0, [(1, 0), (2, 0)], [t1, t2], np.zeros((2, 2)))
    assert first.ids_by_label() == {(1, 0): 2, (2, 0): 3}
    assert joint.ids_by_label() == {(1, 0): 1, (2, 0): 2} and joint.rebound == 1   # id 2 changed track
    assert joint.found() == [] and joint.live(2.0)[0] == (0, 1, 2)
    # After the window the first track within the gate keeps the id, as before.
    late = _registry(seeds_sigma_m=[150.0] * 3, seeds_sigma_v=[4.0] * 3, acquire_s=1.5)
    late.update(1.0, [(1, 0)], [t1], np.zeros((1, 2)))
    late.update(2.0, [(1, 0), (2, 0)], [t1, t2], np.zeros((2, 2)))
    assert late.ids_by_label() == {(1, 0): 2, (2, 0): 3} and late.rebound == 0


def test_a_found_target_whose_track_a_listed_one_takes_is_dropped_unreported():
    # A track far from every nominal position (beyond all gates) is a found target; once
    # it comes within seed 2's gate while seed 2 is being acquired, seed 2 takes it back.
    reg = _registry(seeds_sigma_m=[150.0] * 3, seeds_sigma_v=[0.0] * 3, acquire_s=20.0)
    for t in (1.0, 2.0, 3.0):
        reg.update(t, [(1, 0)], [[2700.0, 1700.0]], np.zeros((1, 2)))
    assert reg.ids_by_label() == {(1, 0): 3} and [f[0] for f in reg.found()] == [3]
    reg.update(4.0, [(1, 0)], [[2700.0, 1400.0]], np.zeros((1, 2)))
    assert reg.ids_by_label() == {(1, 0): 2} and reg.found() == [] and reg.found_dropped == 1
    assert 3 not in reg.live(4.0)[0]


def test_targets_with_no_stated_spread_keep_their_first_track():
    # Without a stated spread a moving target's distance from its nominal position says
    # nothing of who is who: first come, first bound, as without the joint binding.
    reg = _registry(acquire_s=20.0)
    reg.update(1.0, [(1, 0)], [[2700.0, 850.0]], np.zeros((1, 2)))
    reg.update(2.0, [(1, 0), (2, 0)], [[2700.0, 850.0], [2700.0, 1100.0]], np.zeros((2, 2)))
    assert reg.ids_by_label() == {(1, 0): 2, (2, 0): 3} and reg.rebound == 0
