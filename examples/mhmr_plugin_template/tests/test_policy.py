"""The trusted_nearest policy passes mhmr's conformance kit, and prefers trust."""
import numpy as np

from allocator.testing import check_allocation_policy
from mhmr_common.protocol import AgentState, Poi, WorldSnapshot

from mhmr_ewma.policy import trusted_nearest


def test_conformance():
    check_allocation_policy(trusted_nearest)


def test_the_more_trusted_agent_gets_the_poi_even_when_farther():
    poi = Poi(id=0, x=10.0, y=0.0, attribute=0, complexity=1, difficulty=0.5)
    agents = (AgentState(0, 9.0, 0.0, (0.5, 0.5, 0.5)), AgentState(1, 0.0, 0.0, (0.5, 0.5, 0.5)))
    trust = np.full((2, 3, 3), 0.5)
    trust[1, 0, 0] = 0.9
    choice = trusted_nearest(free=[0, 1], candidates=[poi], trust=trust, is_blocked=lambda a, p: False,
                             snapshot=WorldSnapshot(run=0, step=0, terrain="flat", pois=(poi,), agents=agents))
    assert choice == {1: 0}
