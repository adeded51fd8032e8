"""Poses reported by a robot (``pose_source: odom``): what the core accepts and
what it does with them (World.check_pose, report_pose, apply)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mhmr_common.config import load_config
from mhmr_common.protocol import ActionKind, AgentAction, Event
from mhmr_common.team import build_team
from mhmr_world.core import World


@pytest.fixture
def world():
    cfg = load_config("2h2r", "ect", {"team": {"terrain": "obstacle_dense"}})
    w = World(cfg, 3, 0)
    ugv = next(s.index for s in build_team(cfg) if s.name == "ugv_1")
    w.use_reported_poses([ugv])
    return w, ugv


def free_way(w, i, reach):
    """A unit direction from agent i along which every point up to ``reach`` m is free."""
    x, y = w.pos[i]
    for angle in np.linspace(0, 2 * math.pi, 32, endpoint=False):
        ux, uy = math.cos(angle), math.sin(angle)
        if all(w._free(x + ux * d, y + uy * d) for d in np.linspace(0.1, reach, 30)):
            return ux, uy
    raise AssertionError("no free direction around the start")


def waits(w):
    return [AgentAction(w.step, i, ActionKind.WAIT) for i in range(len(w.specs))]


def test_each_kind_of_bad_pose_is_named(world):
    w, ugv = world
    x, y = w.pos[ugv]
    row, col = np.argwhere(w.obstacles)[0]
    assert w.check_pose(ugv, float("nan"), y)[0] == "not a number"
    assert w.check_pose(ugv, x, math.inf)[0] == "not a number"
    assert w.check_pose(ugv, -0.5, y)[0] == "off the map"
    assert w.check_pose(ugv, x, w.map_size + 1)[0] == "off the map"
    assert w.check_pose(ugv, col + 0.5, row + 0.5)[0] == "inside an obstacle"
    ux, uy = free_way(w, ugv, 1.6)
    assert w.check_pose(ugv, x + 1.6 * ux, y + 1.6 * uy)[0] == "too fast"  # a UGV moves 1.5 m per step here
    assert w.check_pose(ugv, x + 1.5 * ux, y + 1.5 * uy) is None


def test_a_uav_may_report_a_pose_above_an_obstacle():
    cfg = load_config("2h2r", "ect", {"team": {"terrain": "obstacle_dense"}})
    w = World(cfg, 3, 0)
    uav = next(s.index for s in build_team(cfg) if s.kind == "uav")
    row, col = np.argwhere(w.obstacles)[0]
    # obstacles do not stop a UAV (it may still be too far from its last pose)
    assert (w.check_pose(uav, col + 0.5, row + 0.5) or ("accepted",))[0] != "inside an obstacle"


def test_accepted_pose_is_the_position_after_the_step_and_counts_as_distance(world):
    w, ugv = world
    x, y = w.pos[ugv]
    ux, uy = free_way(w, ugv, 1.0)
    there = (x + ux, y + uy)
    assert w.report_pose(ugv, *there) is None
    actions = waits(w)
    actions[ugv] = AgentAction(0, ugv, ActionKind.MOVE, 0)
    w.apply(actions)
    assert tuple(w.pos[ugv]) == there and w.last_event[ugv] == Event.MOVED
    assert w.distance[ugv] == pytest.approx(1.0) and tuple(w.trajectory[-1][ugv]) == there
    # no report: a MOVE goes nowhere (the world does not simulate a reported agent)
    actions = waits(w)
    actions[ugv] = AgentAction(1, ugv, ActionKind.MOVE, 0)
    w.apply(actions)
    assert tuple(w.pos[ugv]) == there and w.last_event[ugv] == Event.WASTED_MOVE


def test_a_rejected_pose_keeps_the_last_accepted_and_widens_the_next_limit(world):
    w, ugv = world
    x, y = w.pos[ugv]
    assert w.report_pose(ugv, float("nan"), y)[0] == "not a number"
    w.apply(waits(w))
    assert tuple(w.pos[ugv]) == (x, y)
    # two steps since the start pose: up to 3 m is believable now
    ux, uy = free_way(w, ugv, 2.9)
    there = (x + 2.9 * ux, y + 2.9 * uy)
    assert w.report_pose(ugv, *there) is None
    w.apply(waits(w))                      # a WAITing robot that moved anyway is where it says
    assert tuple(w.pos[ugv]) == there and w.last_event[ugv] == Event.WAITED
