"""What a restarted world node resumes from: the world core's state after a step.

The world core (``core.World``) is rebuilt from (config, seed, run) by its
constructor, which derives the obstacles, POIs, start poses, skills, the
noise table and the planner: randomness is a pure function of the step
(SPEC section 2). What changes while an episode runs is everything else in
the object. ``world_state`` takes exactly that: the object's attributes minus
the ones the constructor derives and that never change (``DERIVED``) and
minus two that are not state (``NOT_STATE``: a per-step trace for figures and
a cache). ``restore_world`` builds a fresh World and puts the state back.

Taking "all but" rather than a list of fields means a field added to the core
later is saved without anyone remembering to. Pure Python and numpy: no rclpy.
"""
from __future__ import annotations

from typing import Any

from .core import World

#: attributes World's constructor derives from (config, seed, run) and never changes
DERIVED = frozenset({"cfg", "specs", "obstacles", "planner", "_noise", "_speed", "_ground", "_same_layer_pairs",
                     "map_size", "resolution", "cells", "max_steps", "step_duration_s", "task_radius",
                     "collision_radius", "noise_sd", "success_threshold", "skill_learning", "seed", "run"})
#: not state: ``trajectory`` is a trace for the batch engine's figures (it grows
#: every step; the world node never reads it), ``_agent_records`` a cache of the
#: last snapshot's records
NOT_STATE = frozenset({"trajectory", "_agent_records"})


def world_state(world: World) -> dict[str, Any]:
    """The attributes of ``world`` that a step can change (not copied: pickle
    them before the world moves on)."""
    return {name: value for name, value in vars(world).items() if name not in DERIVED and name not in NOT_STATE}


def restore_world(cfg: dict, seed: int, run: int, state: dict[str, Any]) -> World:
    """A World of (cfg, seed, run) in the state ``world_state`` took."""
    world = World(cfg, seed, run)
    unknown = set(state) - set(vars(world))
    if unknown:
        raise ValueError(f"world checkpoint has fields this world does not: {', '.join(sorted(unknown))}")
    for name, value in state.items():
        setattr(world, name, value)
    world.trajectory = [world.pos.copy()]
    world._agent_records = [None] * len(world.specs)
    return world
