"""``trusted_nearest``: the most trusted free agent first, the nearest POI next.

A small allocation policy to start from. It is called once per step with the
free agents and the POIs on offer (see ``allocator.core.policies`` for every
argument) and returns ``{agent: poi_id}``. It must be deterministic (ties
broken by index and id, no randomness) and may give each POI to one agent
only, never a blocked pair: the allocator checks this every step.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from mhmr_common.protocol import Poi, WorldSnapshot


def trusted_nearest(*, free: list[int], candidates: list[Poi], snapshot: WorldSnapshot, trust: np.ndarray,
                    is_blocked: Callable[[int, int], bool], **_: object) -> dict[int, int]:
    """Greedy over (free agent, POI) pairs: highest trust on the POI's task
    (``trust[agent, attribute, complexity - 1]``) first, then shortest
    distance, then lower agent index and POI id; each agent and POI once."""
    pairs = []
    for agent in free:
        me = snapshot.agents[agent]
        for poi in candidates:
            if not is_blocked(agent, poi.id):
                trust_on_task = float(trust[agent, poi.attribute, poi.complexity - 1])
                pairs.append((-trust_on_task, math.hypot(poi.x - me.x, poi.y - me.y), agent, poi.id))
    choice: dict[int, int] = {}
    taken: set[int] = set()
    for _, _, agent, poi_id in sorted(pairs):
        if agent not in choice and poi_id not in taken:
            choice[agent] = poi_id
            taken.add(poi_id)
    return choice
