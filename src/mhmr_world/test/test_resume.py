"""mhmr_world.resume: a world rebuilt from its state after step k goes on exactly
as the one that never stopped (the world node's checkpoint, issue: world restart)."""
from __future__ import annotations

import pickle

import pytest

from mhmr_common.config import load_config
from mhmr_lab.episode import Episode
from mhmr_world.resume import DERIVED, NOT_STATE, restore_world, world_state


@pytest.mark.parametrize("team,model", [("2h2r", "ect"), ("10h10r", "guo_yang")])
def test_a_world_restored_mid_episode_ends_with_the_same_metrics(team, model):
    cfg = load_config(team, model, {"world": {"max_steps": 120}})
    reference = Episode(cfg, 3, 1)
    while not reference.world.done:
        reference.step()
    reference.finish()

    episode = Episode(cfg, 3, 1)
    restored_at = set()
    while not episode.world.done:
        episode.step()
        if episode.world.step in (1, 7, 40, 41, 90):   # includes steps inside multi-step tasks
            blob = pickle.dumps(world_state(episode.world))
            episode.world = restore_world(cfg, 3, 1, pickle.loads(blob))
            restored_at.add(episode.world.step)
    episode.finish()
    assert restored_at == {1, 7, 40, 41, 90}
    assert repr(episode.world.metrics()) == repr(reference.world.metrics())


def test_the_state_leaves_out_only_what_the_constructor_derives():
    cfg = load_config("2h2r", "ect")
    episode = Episode(cfg, 1, 0)
    episode.step()
    state = world_state(episode.world)
    assert set(state) | DERIVED | NOT_STATE == set(vars(episode.world))
    assert {"step", "pos", "pois", "counters", "calibration", "skills", "busy"} <= set(state)
    with pytest.raises(ValueError, match="fields this world does not: bogus"):
        restore_world(cfg, 1, 0, {**state, "bogus": 1})
