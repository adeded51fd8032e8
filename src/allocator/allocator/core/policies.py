"""Allocation policies, registered by name (SPEC section 7; config allocator.policy).

A policy matches free agents to candidate POIs for one step. It is called as::

    policy(free=[agent indices, ascending], candidates=[Poi, ascending id],
           snapshot=WorldSnapshot, specs=(AgentSpec, ...), trust=array (n, 3, 3),
           is_blocked=callable(agent, poi_id) -> bool,
           ground_speed_factor=float, min_travel_time_s=float) -> {agent: poi_id}

and must be deterministic: no randomness, ties broken by index / id.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

from mhmr_common.protocol import AgentSpec, Poi, WorldSnapshot

Policy = Callable[..., dict[int, int]]


def distance_m(snapshot: WorldSnapshot, agent: int, poi: Poi) -> float:
    """Straight-line distance from an agent to a POI."""
    state = snapshot.agents[agent]
    return math.hypot(poi.x - state.x, poi.y - state.y)


def nearest_unclaimed(*, free: list[int], candidates: list[Poi], snapshot: WorldSnapshot,
                      is_blocked: Callable[[int, int], bool], **_: object) -> dict[int, int]:
    """Paper default: each pending, unclaimed POI goes to its nearest free agent.

    Greedy over all (free agent, POI) pairs by Euclidean distance (ties: lower
    agent index, then lower POI id), each agent and POI used once. Letting
    agents choose in index order instead would hand every POI to the humans,
    who come first, and leave robots idle whenever POIs are fewer than agents.
    """
    pairs = sorted((distance_m(snapshot, agent, poi), agent, poi.id)
                   for agent in free for poi in candidates if not is_blocked(agent, poi.id))
    choice: dict[int, int] = {}
    taken: set[int] = set()
    for _, agent, poi_id in pairs:
        if agent not in choice and poi_id not in taken:
            choice[agent] = poi_id
            taken.add(poi_id)
    return choice


def travel_time_s(spec: AgentSpec, distance: float, ground_speed_factor: float) -> float:
    """Distance over speed; ground agents (humans, UGVs) are slowed by the terrain."""
    speed = spec.speed_mps * (ground_speed_factor if spec.layer == "ground" else 1.0)
    return distance / speed


def suitability_matrix(free: list[int], candidates: list[Poi], snapshot: WorldSnapshot,
                       specs: tuple[AgentSpec, ...], trust: np.ndarray, ground_speed_factor: float,
                       min_travel_time_s: float) -> np.ndarray:
    """suitability[i, j] = trust x skill / max(travel time, min_travel_time_s)
    for free agent i and candidate POI j (SPEC section 7)."""
    out = np.zeros((len(free), len(candidates)))
    for i, agent in enumerate(free):
        skills = snapshot.agents[agent].skills
        for j, poi in enumerate(candidates):
            time_s = travel_time_s(specs[agent], distance_m(snapshot, agent, poi), ground_speed_factor)
            out[i, j] = (trust[agent, poi.attribute, poi.complexity - 1] * skills[poi.attribute]
                         / max(time_s, min_travel_time_s))
    return out


def trust_weighted(*, free: list[int], candidates: list[Poi], snapshot: WorldSnapshot,
                   specs: tuple[AgentSpec, ...], trust: np.ndarray, is_blocked: Callable[[int, int], bool],
                   ground_speed_factor: float, min_travel_time_s: float, **_: object) -> dict[int, int]:
    """Maximise total suitability over free agents x candidate POIs as an
    assignment problem (``scipy.optimize.linear_sum_assignment``).

    Blocked pairs get a penalty below any sum of real suitabilities, so the
    solver first maximises the number of unblocked pairs; any blocked pair it
    is still forced to pick (rectangular problems) is dropped.
    """
    value = suitability_matrix(free, candidates, snapshot, specs, trust, ground_speed_factor, min_travel_time_s)
    blocked = np.array([[is_blocked(agent, poi.id) for poi in candidates] for agent in free], dtype=bool)
    if blocked.all():
        return {}
    penalty = -(1.0 + float(value[~blocked].sum()))
    value[blocked] = penalty
    rows, cols = linear_sum_assignment(value, maximize=True)
    return {free[i]: candidates[j].id for i, j in zip(rows, cols) if not blocked[i, j]}


POLICIES: dict[str, Policy] = {
    "nearest_unclaimed": nearest_unclaimed,
    "trust_weighted": trust_weighted,
}


def get_policy(name: str) -> Policy:
    try:
        return POLICIES[name]
    except KeyError:
        raise ValueError(f"allocator.policy: unknown policy '{name}' (allowed: {', '.join(POLICIES)})") from None
