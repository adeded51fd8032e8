"""The policy conformance kit (allocator.testing): both built-ins pass it,
and each rule it states catches a policy that breaks it."""
from __future__ import annotations

import itertools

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


_calls = itertools.count()


def changes_its_mind(*, free, candidates, is_blocked, **_):
    """Keeps state between calls: the same step gets another answer next time."""
    options = [poi.id for poi in candidates if not is_blocked(free[0], poi.id)]
    return {free[0]: options[next(_calls) % 2]} if len(options) >= 2 else {}


def crashes(**_):
    raise KeyError("trust")


@pytest.mark.parametrize("policy, message", [
    (everyone_takes_the_first, "(one agent per POI)"),
    (ignores_blocks, "a pair blocked after a refusal or failure"),
    (picks_done_pois, "which is not on offer"),
    (changes_its_mind, "the same step gave"),
    (crashes, "raised KeyError"),
])
def test_the_kit_names_the_rule_a_policy_breaks(policy, message):
    with pytest.raises(ConformanceError) as err:
        check_allocation_policy(policy)
    assert message in str(err.value)
