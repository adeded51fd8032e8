"""Agent node: one human or robot choosing move / perform / wait (SPEC 4, 8).

Lives in its agent's namespace (``/uav_1``) and publishes on the relative
``action``. For step k it needs three inputs: ``/world/state`` k,
``/allocator/assignments`` k and ``/trust/state`` k; they arrive in any order,
so each is kept by step until all three are there. Before a PERFORM within
reach it calls ``/trust_server/should_attempt_task`` asynchronously and sends
its action from the reply's callback: no callback ever blocks.

``main`` runs one agent per process; ``main_single`` runs every agent of the
team in one process on one EventsExecutor (``--ros-args -p agents:=a,b,c``).
"""
from __future__ import annotations

import sys

import numpy as np
from mhmr_interfaces.msg import AgentAction as AgentActionMsg
from mhmr_interfaces.msg import Assignments, EpisodeControl, TrustState, WorldState
from mhmr_interfaces.srv import ShouldAttemptTask
from rcl_interfaces.msg import ParameterDescriptor

from mhmr_common import convert, names
from mhmr_common.protocol import AttemptDecision, WorldSnapshot
from mhmr_common.ros_glue import LATCHED_QOS, STEP_QOS, TeamNode, sim_stamp, spin_nodes, use_sim_time
from mhmr_common.team import build_team

from .core import Decision, QAgent


class AgentNode(TeamNode):
    def __init__(self, agent_id: str | None = None, own_inputs: bool = True, **kwargs):
        namespace = f"/{agent_id}" if agent_id else ""
        super().__init__(names.AGENT_NODE, namespace=namespace, **kwargs)
        use_sim_time(self)
        self.specs = build_team(self.cfg)
        by_name = {s.name: s for s in self.specs}
        name = self.get_namespace().strip("/")
        if name not in by_name:
            raise SystemExit(f"error: agent namespace /{name} is not in team {self.cfg['team']['name']} "
                             f"(allowed: {', '.join(by_name)})")
        self.spec = by_name[name]
        self.action_pub = self.create_publisher(AgentActionMsg, names.AGENT_ACTION, STEP_QOS)
        self.client = self.create_client(ShouldAttemptTask, names.SHOULD_ATTEMPT_TASK)
        self.exit_publishers = [self.action_pub]
        if own_inputs:
            TeamInputs(self, [self])
        self.create_subscription(EpisodeControl, names.EPISODE_CONTROL, self._on_control, LATCHED_QOS)
        self.run: int | None = None
        self.seed = 0
        self.core: QAgent | None = None
        self._reset_buffers()
        self.wall_timer(0.05, self._announce)

    def _reset_buffers(self) -> None:
        self.states: dict[int, WorldSnapshot] = {}
        self.assignments: dict[int, int] = {}
        self.trust: dict[int, np.ndarray] = {}
        self.acted = -1
        self.new_run()

    # ------------------------------------------------------------------ episode lifecycle
    def _on_control(self, msg: EpisodeControl) -> None:
        if msg.command == EpisodeControl.COMMAND_STOP:
            self.finish(0)
        elif msg.command == EpisodeControl.COMMAND_RESET and msg.run != self.run:
            q = self.core.q if (self.core is not None and self.cfg["agents"]["carry_q"]) else None
            self.run, self.seed = int(msg.run), int(msg.seed)
            self.core = QAgent(self.cfg, self.spec, self.seed, self.run, q)
            self._reset_buffers()

    def _announce(self) -> None:
        """READY once our action reaches the world and the trust server answers."""
        missing = ["an EpisodeControl RESET on " + names.EPISODE_CONTROL] if self.run is None else []
        missing += self.unmatched([(self.action_pub, 1)])
        if not self.client.service_is_ready():
            missing.append(f"service {names.SHOULD_ATTEMPT_TASK}")
        self.report_readiness(self.run, missing)

    # ------------------------------------------------------------------ inputs of step k
    def on_state(self, run: int, snapshot: WorldSnapshot) -> None:
        if run == self.run and not snapshot.done:
            self.run_started = True
            self.states[snapshot.step] = snapshot
            self._try_act(snapshot.step)

    def on_assignments(self, run: int, step: int, by_agent: dict[int, int]) -> None:
        if run == self.run and self.spec.index in by_agent:
            self.assignments[step] = by_agent[self.spec.index]
            self._try_act(step)

    def on_trust(self, run: int, step: int, table: np.ndarray) -> None:
        if run == self.run:
            self.trust[step] = table
            self._try_act(step)

    def _try_act(self, k: int) -> None:
        if k <= self.acted or k not in self.states or k not in self.assignments or k not in self.trust:
            return
        self.acted = k
        snapshot, poi_id, table = self.states.pop(k), self.assignments.pop(k), self.trust.pop(k)
        for buffer in (self.states, self.assignments, self.trust):  # drop anything older
            for old in [s for s in buffer if s < k]:
                del buffer[old]
        decision = self.core.decide(snapshot, poi_id, table)
        if not decision.needs_trust_check:
            self._send(decision, None)
            return
        request = ShouldAttemptTask.Request(agent_id=self.spec.name, poi_id=decision.poi_id, step=k)
        run = self.run
        self.client.call_async(request).add_done_callback(lambda future: self._on_reply(run, decision, future))

    def _on_reply(self, run: int, decision: Decision, future) -> None:
        if run != self.run:
            return
        reply = None
        try:
            r = future.result()
            reply = AttemptDecision(bool(r.attempt), r.trust, r.threshold, r.reason)
        except Exception as exc:  # a dead trust server must not kill the agent: act on the Q choice
            self.get_logger().warning(f"should_attempt_task failed ({exc}); acting without it")
        self._send(decision, reply)

    def _send(self, decision: Decision, reply: AttemptDecision | None) -> None:
        action = self.core.finish(decision, reply)
        self.action_pub.publish(convert.action_to_msg(action, self.run, self.spec.name,
                                                      sim_stamp(decision.step, self.step_duration_s)))


class TeamInputs:
    """The three per-step inputs, subscribed once and converted once, for every
    agent node of this process. With all agents in one process this turns 20
    deserialisations and conversions of each message into one."""

    def __init__(self, node: TeamNode, agents: list[AgentNode]):
        self.agents = agents
        self.n_agents = len(agents[0].specs)
        node.create_subscription(WorldState, names.WORLD_STATE, self._on_state, STEP_QOS)
        node.create_subscription(Assignments, names.ASSIGNMENTS, self._on_assignments, STEP_QOS)
        node.create_subscription(TrustState, names.TRUST_STATE, self._on_trust, STEP_QOS)

    def _on_state(self, msg: WorldState) -> None:
        snapshot = convert.world_state_from_msg(msg)
        for agent in self.agents:
            agent.on_state(int(msg.run), snapshot)

    def _on_assignments(self, msg: Assignments) -> None:
        by_agent = {int(a.agent): int(a.poi_id) for a in msg.assignments}
        for agent in self.agents:
            agent.on_assignments(int(msg.run), int(msg.step), by_agent)

    def _on_trust(self, msg: TrustState) -> None:
        table = convert.trust_table_from_msg(msg, self.n_agents)
        for agent in self.agents:
            agent.on_trust(int(msg.run), int(msg.step), table)


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_nodes(lambda: [AgentNode()], args))


def main_single(args: list[str] | None = None) -> None:
    """Every agent of the team in this one process (``-p agents:=human_1,uav_1``;
    empty = the whole team from the config)."""
    def make():
        from rclpy.node import Node
        probe = Node("agents_layout_probe")
        probe.declare_parameter("agents", "", ParameterDescriptor(description="comma-separated agent ids"))
        probe.declare_parameter("config_file", "")
        wanted = [a for a in probe.get_parameter("agents").value.split(",") if a]
        if not wanted:
            from mhmr_common.config import read_yaml
            wanted = [s.name for s in build_team(read_yaml(probe.get_parameter("config_file").value))]
        probe.destroy_node()
        agents = [AgentNode(agent_id, own_inputs=False) for agent_id in wanted]
        TeamInputs(agents[0], agents)
        return agents
    sys.exit(spin_nodes(make, args))


if __name__ == "__main__":
    main()
