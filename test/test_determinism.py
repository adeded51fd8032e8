"""Determinism across the world and agent cores (SPEC section 2).

Randomness is a pure function of (seed, run, stream, step): the same keys give
the same numbers, so the same seed and run give a byte-identical episode set-up
and identical scripted episodes; another seed or run gives another episode.
Only mhmr_common, mhmr_world and mhmr_agents are used here.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from mhmr_agents.core import QAgent
from mhmr_common import rng as rngs
from mhmr_common.config import load_config
from mhmr_common.protocol import ActionKind, AgentAction
from mhmr_world.core import World

KEYS = (11, 2, 3, 4)


# ====================================================================== rng.generator

def draws(*keys, n=8):
    return rngs.generator(*keys).random(n).tolist()


def test_same_keys_same_numbers():
    assert draws(*KEYS) == draws(*KEYS)
    g1, g2 = rngs.generator(*KEYS), rngs.generator(*KEYS)
    assert g1.normal(size=5).tolist() == g2.normal(size=5).tolist()
    assert g1.integers(0, 1000, size=5).tolist() == g2.integers(0, 1000, size=5).tolist()


def test_generator_is_fresh_on_every_call():
    g = rngs.generator(*KEYS)
    g.random(100)  # using one generator does not advance the next one of the same keys
    assert draws(*KEYS) == np.random.Generator(np.random.PCG64(np.random.SeedSequence(list(KEYS)))).random(8).tolist()


@pytest.mark.parametrize("position", range(4))
def test_any_key_changed_gives_different_numbers(position):
    base = draws(*KEYS)
    for delta in (1, 2, 1000):
        keys = list(KEYS)
        keys[position] += delta
        assert draws(*keys) != base, keys


def test_keys_are_not_interchangeable():
    # (seed, run) = (1, 2) and (2, 1) are different episodes, and so on for every pair of keys
    assert draws(1, 2, 3, 4) != draws(2, 1, 3, 4)
    assert draws(1, 2, 3, 4) != draws(1, 2, 4, 3)
    assert draws(1, 2, 3, 4) != draws(1, 3, 2, 4)
    assert draws(0, 0, 0, 1) != draws(0, 0, 0, 0)
    assert draws(0, 0, 0, 0) != draws(0, 0, 0, rngs.EPISODE_STEP)


@pytest.mark.parametrize("keys", [(-1, 0, 0, 0), (0, -1, 0, 0), (0, 0, -1, 0), (0, 0, 0, -1)])
def test_negative_keys_are_rejected(keys):
    with pytest.raises(ValueError, match=r"must be an integer in \[0, 2\*\*32\)"):
        rngs.generator(*keys)


def test_non_integer_keys_are_rejected_integral_floats_accepted():
    with pytest.raises(ValueError, match="step"):
        rngs.generator(0, 0, 0, 1.5)
    assert draws(1.0, 2, 3, 4) == draws(1, 2, 3, 4)
    assert draws(np.int64(1), 2, 3, 4) == draws(1, 2, 3, 4)


def test_large_keys_are_rejected_rather_than_aliased():
    # SeedSequence splits a key >= 2**32 into 32-bit words: 2**32 + 5 -> [5, 1] and
    # 7 * 2**32 + 1 -> [1, 7], so both tuples below would become [5, 1, 7, 8, 9]
    for keys in ((2**32 + 5, 7, 8, 9), (5, 7 * 2**32 + 1, 8, 9)):
        with pytest.raises(ValueError, match=r"2\*\*32"):
            rngs.generator(*keys)
    rngs.generator(2**32 - 1, 0, 0, 0)  # the largest one-word key is fine


def test_stream_ids_are_distinct():
    fixed = {rngs.WORLD_STREAM, rngs.TRUST_STREAM, rngs.ALLOCATOR_STREAM, rngs.SETUP_STREAM}
    assert len(fixed) == 4
    # agent i -> 1000 + i, clear of the fixed streams
    assert [rngs.agent_stream(i) for i in (0, 1, 19)] == [1000, 1001, 1019]
    assert not fixed & {rngs.agent_stream(i) for i in range(100)}


# ====================================================================== World set-up

def cfg_for(team="10h10r", **world):
    return load_config(team, "notrust", overrides={"world": world} if world else None)


def setup_bytes(w: World) -> dict[str, bytes]:
    pois = np.array([(p.id, p.x, p.y, p.attribute, p.complexity, p.difficulty) for p in w.pois])
    return {"pois": pois.tobytes(), "obstacles": w.obstacles.tobytes(), "skills": w.skills.tobytes(),
            "starts": w.pos.tobytes()}


def test_same_seed_and_run_give_byte_identical_setup():
    cfg = cfg_for()  # obstacle-dense: obstacles, planner, 20 agents
    a, b = World(cfg, 5, 3), World(cfg, 5, 3)
    assert a.obstacles.any()
    assert setup_bytes(a) == setup_bytes(b)
    assert a.snapshot() == b.snapshot()


@pytest.mark.parametrize("other", [(6, 3), (5, 4)])
def test_different_seed_or_run_gives_a_different_setup(other):
    cfg = cfg_for()
    a, b = setup_bytes(World(cfg, 5, 3)), setup_bytes(World(cfg, *other))
    for part in ("pois", "obstacles", "skills", "starts"):
        assert a[part] != b[part], part


def test_setup_draws_do_not_shift_each_other():
    # POIs, obstacles, starts and skills come from separate generators: asking for more POIs
    # changes nothing else, and the first POIs are the same ones
    a, b = World(cfg_for(poi_count=10), 5, 3), World(cfg_for(poi_count=12), 5, 3)
    for part in ("obstacles", "skills", "starts"):
        assert setup_bytes(a)[part] == setup_bytes(b)[part], part
    assert a.pois == b.pois[:10]


# ====================================================================== scripted episodes

def nearest_policy(w: World) -> list[AgentAction]:
    """Each agent heads for its nearest pending POI and performs it when in reach."""
    s = w.snapshot()
    pending = [p for p in s.pois if not p.done]
    actions = []
    for a in s.agents:
        if not pending:
            actions.append(AgentAction(s.step, a.index, ActionKind.WAIT, -1))
            continue
        p = min(pending, key=lambda p: (math.hypot(p.x - a.x, p.y - a.y), p.id))
        kind = ActionKind.PERFORM if math.hypot(p.x - a.x, p.y - a.y) <= w.task_radius else ActionKind.MOVE
        actions.append(AgentAction(s.step, a.index, kind, p.id))
    return actions


def run_scripted(cfg, seed, run, steps=150):
    w = World(cfg, seed, run)
    outcomes = []
    while not w.done and w.step < steps:
        outcomes.extend(w.apply(nearest_policy(w)))
    return w, outcomes


def same_metrics(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        (math.isnan(a[k]) and math.isnan(b[k])) or a[k] == b[k] for k in a)


@pytest.mark.parametrize("team", ["2h2r", "5h5r", "10h10r"])
def test_same_seed_same_scripted_episode(team):
    cfg = cfg_for(team)  # default noise 0.1: the outcomes are random but keyed
    (w1, o1), (w2, o2) = run_scripted(cfg, 9, 1), run_scripted(cfg, 9, 1)
    assert o1 == o2 and len(o1) > 0
    assert np.array(w1.trajectory).tobytes() == np.array(w2.trajectory).tobytes()
    assert w1.skills.tobytes() == w2.skills.tobytes()
    assert same_metrics(w1.metrics(), w2.metrics())


def test_different_seed_or_run_gives_a_different_episode():
    cfg = cfg_for("5h5r")
    w, o = run_scripted(cfg, 9, 1)
    for seed, run in ((10, 1), (9, 2)):
        w2, o2 = run_scripted(cfg, seed, run)
        assert np.array(w.trajectory).tobytes() != np.array(w2.trajectory).tobytes()
        assert o != o2


def run_q_episode(cfg, seed, run, steps=120):
    """World + Q-learning agents (epsilon 0.1), every PERFORM allowed."""
    w = World(cfg, seed, run)
    agents = [QAgent(cfg, spec, seed, run) for spec in w.specs]
    while not w.done and w.step < steps:
        s = w.snapshot()
        actions = []
        for agent in agents:
            nearest = min((p for p in s.pois if not p.done),
                          key=lambda p: (math.hypot(p.x - s.agents[agent.spec.index].x,
                                                    p.y - s.agents[agent.spec.index].y), p.id))
            actions.append(agent.finish(agent.decide(s, nearest.id, None), None))
        w.apply(actions)
    return w, agents


def test_same_seed_same_q_learning_episode():
    cfg = cfg_for("2h2r")
    (w1, a1), (w2, a2) = run_q_episode(cfg, 4, 0), run_q_episode(cfg, 4, 0)
    assert np.array(w1.trajectory).tobytes() == np.array(w2.trajectory).tobytes()
    assert same_metrics(w1.metrics(), w2.metrics())
    for x, y in zip(a1, a2):
        assert x.q.tobytes() == y.q.tobytes()
        assert x.state_dict()["pending"] == y.state_dict()["pending"]
    assert any((x.q != 0).any() for x in a1)  # the agents did learn something
    w3, a3 = run_q_episode(cfg, 5, 0)
    assert np.array(w1.trajectory).tobytes() != np.array(w3.trajectory).tobytes()
