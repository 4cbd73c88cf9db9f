"""A vehicle's geofence set up by the ground station against scripted vehicles: the whole
fence when it fits, the largest rectangles that fit when the vehicle's storage is small,
and a mission flown without one when the vehicle refuses fences."""

from __future__ import annotations

import numpy as np

from gcs.live.fence_setup import MAX_ATTEMPTS, set_up_fence
from gcs.mavlink import MavlinkHub
from gcs.missions.fence import FENCE_EXCLUSION, FENCE_INCLUSION
from planner.fence import obstacle_blocks
from planner.frames import GridGeometry
from planner.geodesy import LocalFrame
from planner.grid import OccupancyGrid

from gcsmav_fakes import FakeVehicle, m
from gcsmav_helpers import ORIGIN, free_port_base

FRAME = LocalFrame(ORIGIN["lat"], ORIGIN["lon"], 0.0)


def _grid():
    b = np.zeros((12, 16), dtype=bool)
    rng = np.random.default_rng(5)
    b[rng.random(b.shape) < 0.12] = True     # scattered cells: many rectangles
    b[1:6, 2:10] = False
    b[2:5, 3:9] = True                       # and a building, clear of them
    return OccupancyGrid(GridGeometry(0.0, 0.0, 50.0, *b.shape), b)


class FenceVehicle(FakeVehicle):
    """Stores a fence of at most ``capacity`` items; ``refuse``: answers MAV_MISSION_UNSUPPORTED."""

    def __init__(self, port, *, capacity=10_000, refuse=False, **kw):
        super().__init__(port, **kw)
        self.capacity, self.refuse = capacity, refuse
        self.counts: list[int] = []

    mtype = 0

    def _request(self, seq):
        self.send(m.MAVLink_mission_request_int_message(255, 190, seq, self.mtype))

    def _ack(self, code, mission_type=0, target=(255, 190)):
        self.send(m.MAVLink_mission_ack_message(target[0], target[1], code, self.mtype))

    def handle(self, msg):
        if msg.get_type() in ("MISSION_COUNT", "MISSION_REQUEST_LIST"):
            self.mtype = int(msg.mission_type)
        if msg.get_type() == "MISSION_COUNT":
            self.counts.append(int(msg.count))
            if self.refuse:
                self._ack(m.MAV_MISSION_UNSUPPORTED, 1)
                return
            if msg.count > self.capacity:
                self._ack(m.MAV_MISSION_NO_SPACE, 1)
                return
        if msg.get_type() == "MISSION_REQUEST_LIST":
            self.send(m.MAVLink_mission_count_message(255, 190, len(self.stored), self.mtype))
            return
        if msg.get_type() == "MISSION_REQUEST_INT" and self._upload is None:
            it = self.stored[msg.seq]
            self.send(m.MAVLink_mission_item_int_message(255, 190, it.seq, it.frame, it.command, it.current,
                                                         it.autocontinue, it.param1, it.param2, it.param3,
                                                         it.param4, it.x, it.y, it.z, self.mtype))
            return
        super().handle(msg)


def _setup(**kw):
    port = free_port_base(1)
    grid = _grid()
    with MavlinkHub([f"udpin:127.0.0.1:{port}"]) as hub, FenceVehicle(port, **kw) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        out = set_up_fence(hub, 7, FRAME, grid, timeout_s=20.0)
        return out, fake, grid


def test_the_whole_fence_is_uploaded_checked_and_enabled():
    out, fake, grid = _setup()
    n = len(obstacle_blocks(grid))
    assert out.result == "ENABLED" and out.kept == n and out.left_out == 0 and out.vertices == 4 + 4 * n
    assert fake.counts == [out.vertices] and out.uploads == 1
    cmds = [it.command for it in fake.stored]
    assert cmds[:4] == [FENCE_INCLUSION] * 4 and cmds[4:] == [FENCE_EXCLUSION] * (4 * n)
    assert {it.param1 for it in fake.stored} == {4.0}
    # No parameters on this vehicle: enabled by command.
    assert [x.param1 for _, x in fake.of_type("COMMAND_LONG") if x.command == m.MAV_CMD_DO_FENCE_ENABLE] == [1.0]
    assert "enabled by MAV_CMD_DO_FENCE_ENABLE" in out.detail


def test_a_small_fence_store_keeps_the_largest_rectangles_that_fit_and_says_what_is_left_out():
    capacity = 60                                   # 14 rectangles (4 + 4 x 14 = 60)
    out, fake, grid = _setup(capacity=capacity)
    n = len(obstacle_blocks(grid))
    assert n > 14
    assert out.result == "ENABLED" and out.vertices <= capacity
    assert out.kept >= 12 and out.kept + out.left_out == n      # within a few of the most that fit
    assert len(fake.stored) == out.vertices and out.uploads <= MAX_ATTEMPTS
    assert f"left out: {out.left_out} rectangles" in out.detail
    # Largest first: the first exclusion on board is the largest block (the building's).
    big = obstacle_blocks(grid)[0]
    assert big == obstacle_blocks(grid)[0] and big.n_cells == 18
    corners = FRAME.xy_to_latlon(grid.geometry.block_corners(big.row0, big.col0, big.row1, big.col1))
    assert [(it.x, it.y) for it in fake.stored[4:8]] == [(round(a * 1e7), round(b * 1e7)) for a, b in corners]


def test_a_vehicle_refusing_fences_gets_none_and_is_not_asked_forever():
    out, fake, _ = _setup(refuse=True)
    assert out.result == "REFUSED" and "MAV_MISSION_UNSUPPORTED" in out.detail and "without a fence" in out.detail
    assert len(fake.counts) == 1 and not out.ok
