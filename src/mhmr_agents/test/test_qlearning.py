"""Hand-checked tests of the tabular Q-learning agent core (SPEC section 4)."""
from __future__ import annotations

import json
import pickle
from collections import Counter

import numpy as np
import pytest

from mhmr_agents.core import Decision, QAgent
from mhmr_common.config import load_config
from mhmr_common.protocol import (ActionKind, AgentSpec, AgentState, AttemptDecision, Event, Poi, WorldSnapshot,
                                  agent_view)

MOVE, PERFORM, WAIT = ActionKind.MOVE, ActionKind.PERFORM, ActionKind.WAIT
SPEC = AgentSpec(0, "human_1", "human", 1.0, 10.0)
SKILLS = (0.5, 0.5, 0.5)


def make_cfg(**agents):
    return load_config("2h2r", "notrust", overrides={"agents": agents} if agents else None)


def make_agent(seed=7, run=0, spec=SPEC, **agents) -> QAgent:
    return QAgent(make_cfg(**agents), spec, seed, run)


def me(x=0.0, y=0.0, skills=SKILLS, **kw) -> AgentState:
    return AgentState(index=0, x=float(x), y=float(y), skills=skills, **kw)


def poi(x=0.0, y=12.0, attribute=0, complexity=1, difficulty=0.5, **kw) -> Poi:
    return Poi(0, float(x), float(y), attribute, complexity, difficulty, **kw)


def snap(step, agent, pois=None, others=()) -> WorldSnapshot:
    return WorldSnapshot(run=0, step=step, terrain="flat", pois=tuple(pois if pois is not None else [poi()]),
                         agents=(agent,) + tuple(others))


# ====================================================================== state

def test_q_table_shape_from_buckets():
    a = make_agent()
    # distance: 3 edges -> 4 buckets + no-target = 5; trust: 2 edges -> 3; complexity 1..3 + none = 4;
    # skill match: 2 edges -> 3 + no-target = 4; 3 actions
    assert a.q.shape == (5, 3, 4, 4, 3)
    assert (a.q == 0.0).all()  # initial_q 0


@pytest.mark.parametrize("value, bucket", [
    (0.0, 0), (2.0, 0),          # on the first edge: still bucket 0 (within the task radius)
    (2.0001, 1), (10.0, 1),      # (2, 10]
    (10.5, 2), (30.0, 2),        # (10, 30]
    (30.0001, 3), (1000.0, 3),   # open-ended
])
def test_distance_bucket_edges(value, bucket):
    assert QAgent._bucket(np.array([2.0, 10.0, 30.0]), value) == bucket


@pytest.mark.parametrize("value, bucket", [(0.0, 0), (0.33, 0), (0.34, 1), (0.66, 1), (0.67, 2), (1.0, 2)])
def test_trust_bucket_edges(value, bucket):
    assert QAgent._bucket(np.array([0.33, 0.66]), value) == bucket


def test_state_with_a_target():
    a = make_agent(skill_match_buckets=[-0.25, 0.25])
    trust = np.full((1, 3, 3), 0.1)
    trust[0, 2, 1] = 0.66  # (agent 0, resource, complexity 2)
    s = snap(0, me(0.0, 0.0, skills=(0.0, 0.0, 0.5)), [poi(3.0, 4.0, attribute=2, complexity=2, difficulty=0.75)])
    # distance hypot(3, 4) = 5 -> (2, 10] = 1; trust 0.66 -> on the 2nd edge = 1;
    # complexity 2 -> index 1; match 0.5 - 0.75 = -0.25 -> on the first edge = 0
    assert a.state(s, 0, trust) == (1, 1, 1, 0)
    # without a trust table trust is 0.5 -> (0.33, 0.66] = 1
    assert a.state(s, 0, None) == (1, 1, 1, 0)


@pytest.mark.parametrize("skill, match_bucket", [(0.75, 1), (1.0, 2)])  # 0.25 -> edge -> 1; 0.5 -> 2
def test_skill_match_bucket(skill, match_bucket):
    a = make_agent(skill_match_buckets=[-0.25, 0.25])
    s = snap(0, me(skills=(skill, 0.0, 0.0)), [poi(difficulty=0.5)])
    assert a.state(s, 0, None)[3] == match_bucket


@pytest.mark.parametrize("poi_id, done", [(-1, False), (3, False), (0, True)])
def test_state_without_a_usable_target(poi_id, done):
    a = make_agent()
    s = snap(0, me(), [poi(done=done)])
    # no target: distance 3 + 1 = 4, complexity 3, skill match 2 + 1 = 3; trust 0.5 -> 1
    assert a.state(s, poi_id, None) == (4, 1, 3, 3)
    # with a table, the trust bucket is that of the agent's mean trust: 0.9 -> 2, 0.2 -> 0
    assert a.state(s, poi_id, np.full((1, 3, 3), 0.9))[1] == 2
    table = np.full((2, 3, 3), 0.9)
    table[0] = 0.2
    assert a.state(s, poi_id, table)[1] == 0


# ====================================================================== rewards

REWARDS = {"success_per_complexity": 2.0, "failure": -0.5, "move": -0.01, "wasted_move": -0.1,
           "invalid_perform": -0.3, "wait": -0.02, "refused": -0.05}


@pytest.mark.parametrize("event, expected", [
    (Event.FAILED, -0.5), (Event.MOVED, -0.01), (Event.WASTED_MOVE, -0.1), (Event.WAITED, -0.02),
    (Event.INVALID_PERFORM, -0.3), (Event.REFUSED, -0.05),
    (Event.NONE, None), (Event.PERFORMING, None), (Event.LOST, None),
])
def test_reward_per_event(event, expected):
    a = make_agent(rewards=REWARDS)
    assert a.reward(event, 1) == expected


@pytest.mark.parametrize("complexity", [1, 2, 3])
def test_success_reward_scales_with_complexity(complexity):
    a = make_agent(rewards=REWARDS)
    # 2.0 per complexity unit
    assert a.reward(Event.SUCCEEDED, complexity) == 2.0 * complexity


@pytest.mark.parametrize("last_event_poi, expected", [(0, 3), (1, 1), (-1, 1), (7, 1)])
def test_the_view_carries_the_complexity_of_the_last_events_poi(last_event_poi, expected):
    # an unknown POI (none, or out of range) counts as complexity 1
    s = snap(0, me(last_event=Event.SUCCEEDED, last_event_poi=last_event_poi), [poi(complexity=3), poi(complexity=1)])
    assert agent_view(s, 0, 0, None).reward_complexity == expected


# ====================================================================== TD update

def test_td_update_over_a_scripted_sequence():
    a = make_agent(epsilon=0.0)  # alpha 0.1, gamma 0.9, greedy
    assert (a.alpha, a.gamma) == (0.1, 0.9)
    target = poi(0.0, 12.0, complexity=1, difficulty=0.5)  # skill 0.5 -> match 0.0 -> bucket 1
    s0 = (2, 1, 0, 1)  # 12 m -> (10, 30] = 2; trust 0.5 -> 1; complexity 1 -> 0
    s1 = (1, 1, 0, 1)  # 9 m -> (2, 10] = 1
    s3 = (0, 1, 0, 1)  # 1 m -> [0, 2] = 0
    s4 = (4, 1, 3, 3)  # POI done: no-target state
    a.q[s0 + (MOVE,)] = 0.5
    a.q[s1 + (PERFORM,)] = 0.2
    a.q[s3 + (PERFORM,)] = 0.4
    expected = a.q.copy()

    d = a.decide(snap(0, me(0.0, 0.0)), 0, None)  # first decision: nothing to learn yet
    assert (d.action, d.needs_trust_check) == (MOVE, False)
    assert (a.q == expected).all()

    d = a.decide(snap(1, me(0.0, 3.0, last_event=Event.MOVED, last_event_poi=0)), 0, None)
    # r = -0.01; max Q(s1) = 0.2; td = -0.01 + 0.9*0.2 - 0.5 = -0.33; Q(s0,MOVE) = 0.5 - 0.033 = 0.467
    expected[s0 + (MOVE,)] = 0.467
    assert a.q == pytest.approx(expected)
    assert (d.action, d.needs_trust_check) == (PERFORM, False)  # 9 m: out of reach, no trust check

    d = a.decide(snap(2, me(0.0, 3.0, last_event=Event.INVALID_PERFORM, last_event_poi=0)), 0, None)
    # r = -0.3; s' = s1, max Q(s1) = 0.2; td = -0.3 + 0.18 - 0.2 = -0.32; Q(s1,P) = 0.2 - 0.032 = 0.168
    expected[s1 + (PERFORM,)] = 0.168
    assert a.q == pytest.approx(expected)
    assert d.action == PERFORM  # Q(s1) = [0, 0.168, 0]

    d = a.decide(snap(3, me(0.0, 11.0, last_event=Event.INVALID_PERFORM, last_event_poi=0)), 0, None)
    # r = -0.3; max Q(s3) = 0.4; td = -0.3 + 0.36 - 0.168 = -0.108; Q(s1,P) = 0.168 - 0.0108 = 0.1572
    expected[s1 + (PERFORM,)] = 0.1572
    assert a.q == pytest.approx(expected)
    assert (d.action, d.needs_trust_check) == (PERFORM, True)  # 1 m: within reach

    a.decide(snap(4, me(0.0, 11.0, last_event=Event.SUCCEEDED, last_event_poi=0), [replace_done(target)]), 0, None)
    # r = 1.0 * complexity 1; max Q(s4) = 0; td = 1 + 0 - 0.4 = 0.6; Q(s3,P) = 0.4 + 0.06 = 0.46
    expected[s3 + (PERFORM,)] = 0.46
    assert a.q == pytest.approx(expected)
    assert a.state(snap(4, me(), [replace_done(target)]), 0, None) == s4


def replace_done(p: Poi) -> Poi:
    return Poi(p.id, p.x, p.y, p.attribute, p.complexity, p.difficulty, done=True)


def test_no_update_for_events_without_reward():
    a = make_agent(epsilon=0.0)
    a.decide(snap(0, me()), 0, None)
    before = a.q.copy()
    a.decide(snap(1, me(last_event=Event.NONE)), 0, None)
    assert (a.q == before).all()


# ====================================================================== epsilon-greedy

def test_epsilon_zero_picks_the_argmax():
    a = make_agent(epsilon=0.0)
    s = snap(0, me())
    a.q[a.state(s, 0, None)] = [0.1, 0.3, 0.2]
    for k in range(50):
        assert a.decide(snap(k, me()), 0, None).action == PERFORM


def test_epsilon_one_is_random_whatever_q_says():
    # 600 decisions need an episode of 600 steps (one exploration row per step)
    cfg = load_config("2h2r", "notrust", overrides={"agents": {"epsilon": 1.0}, "world": {"max_steps": 600}})
    a = QAgent(cfg, SPEC, 7, 0)
    a.q[a.state(snap(0, me()), 0, None)] = [0.0, 0.0, 100.0]
    counts = Counter(a.decide(snap(k, me()), 0, None).action for k in range(600))
    # uniform over 3 actions: about 200 each
    assert set(counts) == {MOVE, PERFORM, WAIT}
    assert all(140 < n < 260 for n in counts.values()), counts


def test_ties_are_broken_reproducibly_by_the_agent_stream():
    def actions(seed, run=0, q=None):
        a = make_agent(seed=seed, run=run, epsilon=0.0)
        if q is not None:
            a.q[a.state(snap(0, me()), 0, None)] = q
        return [a.decide(snap(k, me()), 0, None).action for k in range(60)]

    all_tied = actions(7)
    assert actions(7) == all_tied                 # same (seed, run, stream, step): same choices
    assert set(all_tied) == {MOVE, PERFORM, WAIT}  # every tied action gets picked
    assert actions(8) != all_tied and actions(7, run=1) != all_tied
    two_tied = actions(7, q=[0.5, 0.5, 0.0])
    assert set(two_tied) == {MOVE, PERFORM}       # never the lower-valued WAIT


def test_agents_with_different_indices_draw_from_different_streams():
    # all-zero Q: every choice is a tie, broken by the agent's own stream 1000 + index
    a = QAgent(make_cfg(epsilon=0.0), SPEC, 7, 0)
    b = QAgent(make_cfg(epsilon=0.0), AgentSpec(1, "human_2", "human", 1.0, 10.0), 7, 0)
    c = QAgent(make_cfg(epsilon=0.0), SPEC, 7, 0)
    twin = me()
    two = AgentState(index=1, x=0.0, y=0.0, skills=SKILLS)
    acts_a = [a.decide(snap(k, twin, others=[two]), 0, None).action for k in range(40)]
    acts_c = [c.decide(snap(k, twin, others=[two]), 0, None).action for k in range(40)]
    acts_b = [b.decide(snap(k, twin, others=[two]), 0, None).action for k in range(40)]
    assert acts_a == acts_c
    assert acts_a != acts_b


# ====================================================================== trust check and finish

def _forced(action, target: Poi, agent=None, others=()):
    """An agent whose Q makes ``action`` the greedy choice in the state of ``target``."""
    a = make_agent(epsilon=0.0)
    s = snap(0, agent or me(0.0, 0.0), [target], others)
    a.q[a.state(s, 0, None) + (int(action),)] = 1.0
    return a, s


@pytest.mark.parametrize("target, action, expected", [
    (poi(0.0, 2.0), PERFORM, True),                  # exactly 2 m: within reach, pending, free
    (poi(0.0, 2.5), PERFORM, False),                 # out of reach
    (poi(0.0, 1.0, done=True), PERFORM, False),      # done
    (poi(0.0, 1.0, performer=1), PERFORM, False),    # someone else is on it
    (poi(0.0, 1.0), MOVE, False),                    # not a PERFORM
    (poi(0.0, 1.0), WAIT, False),
])
def test_needs_trust_check(target, action, expected):
    a, s = _forced(action, target)
    d = a.decide(s, 0, None)
    assert d.action == action
    assert d.needs_trust_check is expected


def test_no_trust_check_without_target():
    a = make_agent(epsilon=0.0)
    s = snap(0, me(), [poi(0.0, 1.0)])
    a.q[a.state(s, -1, None) + (PERFORM,)] = 1.0
    d = a.decide(s, -1, None)
    assert (d.action, d.needs_trust_check) == (PERFORM, False)


def test_finish_applies_a_refusal():
    a, s = _forced(PERFORM, poi(0.0, 1.0))
    d = a.decide(s, 0, None)
    no = AttemptDecision(attempt=False, trust=0.2, threshold=0.5, reason="low trust")
    yes = AttemptDecision(attempt=True, trust=0.9, threshold=0.5)
    refused = a.finish(d, no)
    assert (refused.step, refused.agent, refused.kind, refused.poi_id, refused.refused) == (0, 0, WAIT, 0, True)
    ok = a.finish(d, yes)
    assert (ok.kind, ok.poi_id, ok.refused) == (PERFORM, 0, False)
    assert a.finish(d, None).kind == PERFORM
    # a reply to a decision that needed no check changes nothing
    unchecked = Decision(0, PERFORM, 0, needs_trust_check=False)
    assert (a.finish(unchecked, no).kind, a.finish(unchecked, no).refused) == (PERFORM, False)


def test_refusal_is_learned_from_with_the_refused_reward():
    a, s = _forced(PERFORM, poi(0.0, 1.0))
    sp = a.state(s, 0, None)
    a.decide(s, 0, None)
    a.decide(snap(1, me(last_event=Event.REFUSED, last_event_poi=0), [poi(0.0, 1.0)]), 0, None)
    # r = -0.05; s' = sp with max Q = 1.0; td = -0.05 + 0.9 - 1.0 = -0.15; Q = 1.0 - 0.015 = 0.985
    assert a.q[sp + (PERFORM,)] == pytest.approx(0.985)


# ====================================================================== busy and lost

def test_busy_agent_waits_and_learns_only_when_the_performance_ends():
    target = poi(0.0, 1.0, complexity=3, difficulty=0.7)
    a, s = _forced(PERFORM, target)
    sp = a.state(s, 0, None)  # (0, 1, 2, 0): 1 m; trust 0.5; complexity 3; 0.5 - 0.7 = -0.2 -> 0
    assert sp == (0, 1, 2, 0)
    a.q[sp + (MOVE,)] = 0.3
    d = a.decide(s, 0, None)
    assert d.action == PERFORM and d.needs_trust_check
    before = a.q.copy()
    for k, left in ((1, 2), (2, 1)):
        busy = me(0.0, 0.0, performing_poi=0, busy_steps_left=left, last_event=Event.PERFORMING,
                  last_event_poi=0)
        d = a.decide(snap(k, busy, [replace_performer(target)]), 0, None)
        assert (d.action, d.poi_id, d.busy, d.needs_trust_check) == (WAIT, 0, True, False)
        assert (a.q == before).all()
    ended = me(0.0, 0.0, last_event=Event.SUCCEEDED, last_event_poi=0)
    a.decide(snap(3, ended, [replace_done(target)]), 0, None)
    # r = 1.0 * 3 = 3.0; s' = no-target (all 0); td = 3.0 + 0 - 1.0 = 2.0; Q = 1.0 + 0.2 = 1.2
    before[sp + (PERFORM,)] = 1.2
    assert a.q == pytest.approx(before)


def replace_performer(p: Poi) -> Poi:
    return Poi(p.id, p.x, p.y, p.attribute, p.complexity, p.difficulty, performer=0)


def test_lost_agent_waits_and_forgets_its_pending_transition():
    a, s = _forced(PERFORM, poi(0.0, 1.0))
    a.decide(s, 0, None)
    assert a.state_dict()["pending"] is not None
    d = a.decide(snap(1, me(lost=True, last_event=Event.LOST)), 0, None)
    assert (d.action, d.busy, d.needs_trust_check) == (WAIT, True, False)
    assert a.state_dict()["pending"] is None


# ====================================================================== persistence

def test_state_dict_round_trip():
    a, s = _forced(PERFORM, poi(0.0, 1.0))
    a.decide(s, 0, None)
    a.decide(snap(1, me(last_event=Event.INVALID_PERFORM, last_event_poi=0), [poi(0.0, 1.0)]), 0, None)
    raw = a.state_dict()
    sd = pickle.loads(pickle.dumps(raw))  # what an agent node's checkpoint does
    a_before = a.q.copy()
    b = make_agent(epsilon=0.0)
    b.load_state_dict(sd)
    assert (b.q == a.q).all()
    assert b.state_dict()["pending"] == a.state_dict()["pending"]
    # JSON works too, through lists
    c = make_agent(epsilon=0.0)
    c.load_state_dict(json.loads(json.dumps({**a.state_dict(), "q": a.q.tolist()})))
    assert (c.q == a.q).all()
    nxt = snap(2, me(last_event=Event.WAITED, last_event_poi=0), [poi(0.0, 1.0)])
    da, db = a.decide(nxt, 0, None), b.decide(nxt, 0, None)
    assert da == db
    assert (b.q == a.q).all()
    assert (a.q != a_before).any() and (raw["q"] == a_before).all()  # a state dict is a copy


def test_shape_mismatches_are_rejected():
    a = make_agent()
    with pytest.raises(ValueError):
        a.load_state_dict({"q": np.zeros((2, 2)).tolist(), "pending": None})
    with pytest.raises(ValueError):
        QAgent(make_cfg(), SPEC, 7, 0, q_table=np.zeros((5, 3, 4, 4, 2)))
    table = np.full((5, 3, 4, 4, 3), 0.25)
    assert QAgent(make_cfg(), SPEC, 7, 0, q_table=table).q is table  # carry_q: the table is shared
