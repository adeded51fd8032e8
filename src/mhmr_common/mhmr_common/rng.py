"""Randomness as a pure function of (seed, run, stream, step) (SPEC section 2).

No component draws from a generator whose position depends on what happened
before: set-up draws come from their own (seed, run, stream, what) generator,
and per-step draws from a *step table*, one row per step, made once per
episode from (seed, run, stream). Row k is the draw of step k whatever order
messages arrived in, which is what makes the ROS mode reproduce the batch
engine exactly. (A table costs one generator per stream and episode instead
of one per step: building a PCG64 from a SeedSequence is the slow part.)
"""
from __future__ import annotations

import numpy as np

#: Stream ids. Agents use ``AGENT_STREAM_BASE + agent index``.
WORLD_STREAM = 0
TRUST_STREAM = 1
ALLOCATOR_STREAM = 2
SETUP_STREAM = 3          # episode set-up: POIs, obstacles, skill jitter, start poses
AGENT_STREAM_BASE = 1000

#: ``step`` value used for draws that belong to the episode as a whole.
EPISODE_STEP = 2**32 - 1


def generator(seed: int, run: int, stream: int, step: int) -> np.random.Generator:
    """A fresh PCG64 generator for exactly this (seed, run, stream, step)."""
    for name, value in (("seed", seed), ("run", run), ("stream", stream), ("step", step)):
        # SeedSequence splits big integers into 32-bit words, so keys >= 2**32
        # could alias other key tuples: keep each key to one word
        if int(value) != value or not 0 <= value < 2**32:
            raise ValueError(f"rng {name} must be an integer in [0, 2**32) (got {value!r})")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), int(run), int(stream), int(step)])))


def agent_stream(agent_index: int) -> int:
    return AGENT_STREAM_BASE + int(agent_index)


def step_table(seed: int, run: int, stream: int, steps: int, width: int, normal: bool = False) -> np.ndarray:
    """Per-step draws of one stream, shape (steps, width): row k belongs to step k.

    Uniform on [0, 1) by default, standard normal with ``normal=True``.
    """
    rng = generator(seed, run, stream, EPISODE_STEP)
    return rng.standard_normal((steps, width)) if normal else rng.random((steps, width))
