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
    reg.update(1.0, [(1, 0)], [[2650.0, 210.0]], np.zeros((1, 2)))
    assert g.gate(1.0, 300.0) == 300.0
    # Its track dies; a successor 500 m off is not taken for it (the fixed gate again).
    reg.update(2.0, [], np.zeros((0, 2)), np.zeros((0, 2)))
    reg.update(3.0, [(3, 0)], [[2150.0, 210.0]], np.zeros((1, 2)))
    assert reg.label_of(0) is None


def test_competing_tracks_go_to_the_nearest_seed_in_units_of_their_gates():
    # Two tracks between seeds 1 and 2, each nearer its own seed: each takes that seed's id.
    reg = _registry(seeds_sigma_m=[150.0] * 3, seeds_sigma_v=[0.0] * 3)
    reg.update(1.0, [(1, 0), (1, 1)], [[2700.0, 900.0], [2700.0, 700.0]], np.zeros((2, 2)))
    assert reg.ids_by_label() == {(1, 0): 2, (1, 1): 1}
