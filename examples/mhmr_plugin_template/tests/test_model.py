"""The EWMA model passes mhmr's conformance kit, and does what it says."""
import pytest

from mhmr_common.protocol import TaskOutcome
from trust_server.models.base import TaskInfo
from trust_server.testing import check_trust_model, kit_team

from mhmr_ewma.model import EwmaSuccess


def test_conformance_with_the_defaults():
    check_trust_model(EwmaSuccess)


def test_conformance_with_other_parameters():
    check_trust_model(EwmaSuccess, {"rate": 1.0, "initial": 0.0})


def outcome(agent: int, attribute: int, success: bool) -> TaskOutcome:
    return TaskOutcome(step=0, agent=agent, poi_id=0, attribute=attribute, complexity=1, difficulty=0.5,
                       performance=0.9 if success else 0.1, success=success, x=0.0, y=0.0)


def test_an_observed_success_moves_trust_by_rate_toward_one():
    model = EwmaSuccess({"rate": 0.2, "initial": 0.5}, kit_team(2, 2))
    model.observe(outcome(agent=2, attribute=1, success=True), observers=[0])
    task = TaskInfo(attribute=1, complexity=1, difficulty=0.5)
    assert model.trust(0, 2, task) == pytest.approx(0.5 + 0.2 * (1.0 - 0.5))
    assert model.trust(1, 2, task) == 0.5                        # human 1 did not see it
    assert model.trust(0, 2, TaskInfo(0, 1, 0.5)) == 0.5          # another attribute
