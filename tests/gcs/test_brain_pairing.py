"""Agent-target confusion (issue 17 part 2): the tracker pair with what the brain knows.

A hand-made scene: one agent flies in over a stationary target and circles so that it
passes over the target every 20 s, 72 scans. The pair as it was lets the agent's track take
the target's detections on every seed; with the pairing (joint exclusion, known count,
known speed, re-acquisition) it does not. With every part off the pair is the old one, bit
for bit.
"""

import numpy as np
import pytest

from gcs.brain import BrainConfig
from gcs.brain.identity import AgentRegistry
from gcs.brain.trackers import PairingConfig, TrackerPair
from tracker import BirthComponent, GLMBConfig
from tracker.metrics import CrossSwapCounter

BOUNDS = (-1000.0, -1000.0, 1000.0, 1000.0)
SPEED = 25.0
FULL = PairingConfig(joint_exclusion=True, known_count=True, agent_speed=True, agent_rebirth=True)


def agent_path(n_scans: int) -> np.ndarray:
    """Straight in from the west over the target at the origin, then circles of 80 m radius
    centred 80 m north of it (over the target once every 20 s); (n_scans, 2) m, 1 scan/s."""
    r = 80.0
    xy = []
    for k in range(n_scans):
        if k < 12:
            xy.append((-300.0 + SPEED * k, 0.0))
        else:
            ang = (k - 12) * SPEED / r
            xy.append((r * np.sin(ang), r - r * np.cos(ang)))
    return np.array(xy)


def scene(seed: int, pairing, *, n_scans=72, clutter=5.0, telemetry=False):
    """Run the pair on the scene; returns (swap counter, per-scan estimates, agent path)."""
    rng = np.random.default_rng(seed)
    agents = GLMBConfig(sigma_accel=8.0, clutter_rate=clutter, births=(BirthComponent(-300.0, 0.0),))
    targets = GLMBConfig(sigma_accel=1.0, clutter_rate=clutter, births=(BirthComponent(0.0, 0.0),))
    pair = TrackerPair(agents, targets, bounds=BOUNDS, rng=np.random.default_rng([seed, 1]))
    a = agent_path(n_scans)
    target = np.array([[0.0, 0.0]])
    swaps = CrossSwapCounter()
    out = []
    for k in range(n_scans):
        objs = np.vstack([a[k:k + 1], target])
        hit = rng.random(2) < 0.95
        det = objs[hit] + 10.0 * rng.standard_normal((int(hit.sum()), 2))
        det = np.vstack([det, rng.uniform(-1000.0, 1000.0, (rng.poisson(clutter), 2))])
        det = det[rng.permutation(det.shape[0])]
        kw = {} if pairing is None else {"pairing": pairing, "agent_speeds": np.array([SPEED])}
        if telemetry:
            kw["agent_positions"] = a[k:k + 1]
            kw["agent_fresh"] = np.array([True])
        ae, te = pair.step(float(k), det, **kw)
        swaps.update({e.label: e.position for e in ae}, {e.label: e.position for e in te}, a[k:k + 1], target)
        out.append((ae, te))
    return swaps, out, a


def agent_error(out, a, first=12):
    """Mean distance (m) of the nearest agent estimate to the agent, and scans without one."""
    err = [min(np.hypot(*(e.position - a[k])) for e in ae) if ae else np.nan for k, (ae, _) in enumerate(out)]
    err = np.array(err[first:])
    return float(np.nanmean(err)), int(np.sum(np.isnan(err)))


SEEDS = range(6)


def test_circling_agent_old_pair_swaps_new_one_does_not():
    old = [scene(s, None)[0] for s in SEEDS]
    new = [scene(s, FULL)[0] for s in SEEDS]
    assert all(c.swaps["first"] >= 1 for c in old)        # the agent's track on the target
    assert sum(c.total for c in old) >= 12
    assert all(c.swaps["first"] == 0 for c in new)
    assert sum(c.total for c in new) <= 1


def test_circling_agent_tracked_as_well_or_better():
    for s in SEEDS:
        _, out_old, a = scene(s, None)
        _, out_new, _ = scene(s, FULL)
        e_old, _ = agent_error(out_old, a)
        e_new, gaps = agent_error(out_new, a)
        assert e_new < 15.0 and gaps <= 6
        assert e_new < e_old + 3.0


def test_telemetry_update_holds_the_agent_track_on_the_agent():
    # Telemetry alone holds the agent's track on the agent; a second label can still take
    # the target's detections, which the known count (one agent) removes.
    for s in range(3):
        swaps, out, a = scene(s, PairingConfig(telemetry_update=True, telemetry_sigma_m=2.0), telemetry=True)
        err, gaps = agent_error(out, a)
        assert err < 2.0 and gaps == 0
        swaps, out, a = scene(s, PairingConfig(telemetry_update=True, telemetry_sigma_m=2.0, known_count=True),
                              telemetry=True)
        err, gaps = agent_error(out, a)
        assert err < 2.0 and gaps == 0 and swaps.total == 0
        assert max(len(ae) for ae, _ in out) == 1


@pytest.mark.parametrize("telemetry", [False, True])
def test_pairing_off_is_the_old_pair_bit_for_bit(telemetry):
    for s in range(2):
        _, ref, _ = scene(s, None, telemetry=telemetry, n_scans=40)
        for off in (PairingConfig(),):
            _, got, _ = scene(s, off, telemetry=telemetry, n_scans=40)
            for (ae0, te0), (ae1, te1) in zip(ref, got):
                for xs, ys in ((ae0, ae1), (te0, te1)):
                    assert [e.label for e in xs] == [e.label for e in ys]
                    for x, y in zip(xs, ys):
                        np.testing.assert_array_equal(x.mean, y.mean)
                        np.testing.assert_array_equal(x.cov, y.cov)
                        assert x.existence == y.existence


def test_known_count_caps_the_agent_tracks():
    for s in range(3):
        _, out, _ = scene(s, PairingConfig(known_count=True, agent_rebirth=True), clutter=20.0)
        assert max(len(ae) for ae, _ in out) <= 1


def test_pairing_config_validation():
    assert not PairingConfig().any and FULL.any
    for bad in ({"joint_exclusion": 1}, {"claim_gate_probability": 1.0}, {"telemetry_sigma_m": 0.0},
                {"agent_speed_sigma_mps": -1.0}, {"agent_speed_min_fraction": 1.0}, {"rebirth_r_max": 0.0},
                {"rebirth_after_scans": -1}, {"claim_speed_fraction": 0.0}, {"telemetry_gate_m": float("inf")}):
        with pytest.raises(ValueError):
            PairingConfig(**bad)
    with pytest.raises(ValueError):
        BrainConfig(pairing="yes")
    pair = TrackerPair(GLMBConfig(), GLMBConfig(), bounds=BOUNDS, rng=np.random.default_rng(0))
    with pytest.raises(ValueError):
        pair.step(0.0, np.zeros((0, 2)), pairing=FULL, agent_positions=np.zeros((2, 2)), agent_fresh=np.ones(3, bool))


def test_registry_reach_finds_an_agent_whose_track_was_lost():
    def registry():
        reg = AgentRegistry(np.array([[0.0, 0.0]]), np.array([np.pi / 2]), np.array([SPEED]), t0=0.0, gate_m=150.0)
        reg.update(0.0, [(0, 0)], np.array([[0.0, 0.0]]), np.array([[SPEED, 0.0]]), fresh_s=2.0)
        reg.update(1.0, [(0, 0)], np.array([[25.0, 0.0]]), np.array([[SPEED, 0.0]]), fresh_s=2.0)
        return reg
    # The track is lost at t = 1; the agent turned back and a new track appears 8 s later
    # at (-50, 60): 275 m from where its old track carried forward would be.
    for reach, bound in ((False, False), (True, True)):
        reg = registry()
        reg.update(2.0, [], np.zeros((0, 2)), np.zeros((0, 2)), fresh_s=2.0, reach=reach)
        reg.update(9.0, [(8, 0)], np.array([[-50.0, 60.0]]), np.array([[-SPEED, 0.0]]), fresh_s=2.0, reach=reach)
        assert (reg._agents[0].label == (8, 0)) is bound
    # Reach is bounded by the distance the agent can have flown.
    reg = registry()
    reg.update(2.0, [], np.zeros((0, 2)), np.zeros((0, 2)), fresh_s=2.0, reach=True)
    reg.update(3.0, [(3, 0)], np.array([[-400.0, 0.0]]), np.array([[-SPEED, 0.0]]), fresh_s=2.0, reach=True)
    assert reg._agents[0].label is None


def test_brain_config_pairing_default_and_journal_form():
    import dataclasses

    from gcs.brain.trackers import PAIRING_DEFAULT
    assert BrainConfig().pairing == PAIRING_DEFAULT and not PAIRING_DEFAULT.joint_exclusion
    # A journal records the config with dataclasses.asdict: the dict converts back.
    again = BrainConfig(**dataclasses.asdict(BrainConfig()))
    assert again == BrainConfig()
    with pytest.raises(ValueError):
        BrainConfig(pairing={"no_such_field": True})
