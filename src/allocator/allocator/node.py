"""Allocator node: the team's task board (SPEC section 7).

For step k it waits for ``/world/state`` k and ``/trust/state`` k and then
publishes ``/allocator/assignments`` k, once, before any agent acts (agents
wait for it). Assignments are a pure function of the board and those two
messages, so the ROS mode allocates exactly as the batch engine does.
"""
from __future__ import annotations

import sys

from mhmr_interfaces.msg import Assignments, EpisodeControl, TrustState, WorldState

from mhmr_common import convert, names
from mhmr_common.ros_glue import LATCHED_QOS, STEP_QOS, TeamNode, sim_stamp, spin_nodes, use_sim_time
from mhmr_common.team import build_team

from .core import Allocator


class AllocatorNode(TeamNode):
    def __init__(self):
        super().__init__(names.ALLOCATOR_NODE)
        use_sim_time(self)
        self.specs = build_team(self.cfg)
        self.pub = self.create_publisher(Assignments, names.ASSIGNMENTS, STEP_QOS)
        self.exit_publishers = [self.pub]
        self.create_subscription(WorldState, names.WORLD_STATE, self._on_state, STEP_QOS)
        self.create_subscription(TrustState, names.TRUST_STATE, self._on_trust, STEP_QOS)
        self.create_subscription(EpisodeControl, names.EPISODE_CONTROL, self._on_control, LATCHED_QOS)
        self.core = Allocator(self.cfg, self.specs)
        self.run: int | None = None
        self.wall_timer(0.05, self._announce)

    def _on_control(self, msg: EpisodeControl) -> None:
        if msg.command == EpisodeControl.COMMAND_STOP:
            self.finish(0)
        elif msg.command == EpisodeControl.COMMAND_RESET and msg.run != self.run:
            self.run = int(msg.run)
            self.core.reset()
            self.states: dict[int, WorldState] = {}
            self.trust: dict[int, TrustState] = {}
            self.next_step = 0
            self.new_run()

    def _announce(self) -> None:
        missing = ["an EpisodeControl RESET on " + names.EPISODE_CONTROL] if self.run is None else []
        missing += self.unmatched([(self.pub, self.agent_readers)])
        self.report_readiness(self.run, missing)

    def _on_state(self, msg: WorldState) -> None:
        if msg.run == self.run and not msg.done:
            self.run_started = True
            self.states[msg.step] = msg
            self._advance()

    def _on_trust(self, msg: TrustState) -> None:
        if msg.run == self.run:
            self.trust[msg.step] = msg
            self._advance()

    def _advance(self) -> None:
        while self.next_step in self.states and self.next_step in self.trust:
            k = self.next_step
            snapshot = convert.world_state_from_msg(self.states.pop(k))
            table = convert.trust_table_from_msg(self.trust.pop(k), len(self.specs))
            assignments = self.core.assign(snapshot, table)
            self.pub.publish(convert.assignments_to_msg(assignments, self.specs, self.run, k,
                                                        sim_stamp(k, self.step_duration_s)))
            self.next_step = k + 1
        for buffer in (self.states, self.trust):  # a final (done) trust state has no assignment to wait for
            for old in [s for s in buffer if s < self.next_step]:
                del buffer[old]


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_nodes(lambda: [AllocatorNode()], args))


if __name__ == "__main__":
    main()
