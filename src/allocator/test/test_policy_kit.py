"""The policy conformance kit (allocator.testing): both built-ins pass it,
and each rule it states catches a policy that breaks it."""
from __future__ import annotations

import random

import pytest

from allocator.core import POLICIES
from allocator.testing import ConformanceError, check_allocation_policy
from mhmr_common.config import POLICIES as BUILTIN_POLICIES


def test_both_builtin_policies_are_registered_by_entry_point():
    assert BUILTIN_POLICIES == ("nearest_unclaimed", "trust_weighted")


@pytest.mark.parametrize("name", BUILTIN_POLICIES)
def test_every_builtin_policy_passes_the_kit(name):
    check_allocation_policy(POLICIES[name], name=name)


def everyone_takes_the_first(*, free, candidates, **_):
    return {agent: candidates[0].id for agent in free}


def ignores_blocks(*, free, candidates, **_):
    return {agent: poi.id for agent, poi in zip(free, candidates)}


def picks_done_pois(*, free, snapshot, **_):
    done = [p.id for p in snapshot.pois if p.done]
    return {free[0]: done[0]} if done else {}


def picks_at_random(*, free, candidates, **_):
    rng = random.Random()                    # own generator, but unseeded: not deterministic
    return {free[0]: rng.choice(candidates).id}


def crashes(**_):
    raise KeyError("trust")


@pytest.mark.parametrize("policy, message", [
    (everyone_takes_the_first, "(one agent per POI)"),
    (ignores_blocks, "a pair blocked after a refusal or failure"),
    (picks_done_pois, "which is not on offer"),
    (picks_at_random, "the same step gave"),
    (crashes, "raised KeyError"),
])
def test_the_kit_names_the_rule_a_policy_breaks(policy, message):
    with pytest.raises(ConformanceError) as err:
        check_allocation_policy(policy)
    assert message in str(err.value)
