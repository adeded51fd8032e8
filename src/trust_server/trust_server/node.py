"""Trust server node: pooled trust for the team and should_attempt_task (SPEC 6, 8).

For step k it waits for ``/world/task_outcomes`` of k-1 and ``/world/state`` k
(they arrive in either order), folds the outcomes in, and publishes
``/trust/state`` stamped k: the trust that every decision of step k uses.
``/trust_server/should_attempt_task`` requests for step k are answered from
that same state, so no answer depends on message timing. Bad requests
(unknown agent or POI, stale or future step) get a refusal with the reason;
the server keeps serving.

Outcomes are authenticated when ``outcome_key_file`` is set (the orchestrator
always sets it): a message with a missing or wrong HMAC, or a sequence not
above the last accepted one (a replay), is dropped before it can touch trust
or the step barrier, counted, and logged (a warning at most once a second,
with the running count, and a summary at the end of the run).
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import Point
from mhmr_interfaces.msg import EpisodeControl, TaskOutcomes, TrustState, WorldState
from mhmr_interfaces.srv import ShouldAttemptTask
from rcl_interfaces.msg import ParameterDescriptor
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from mhmr_common import auth, convert, names
from mhmr_common.ros_glue import HISTORY_QOS, LATCHED_QOS, STEP_QOS, TeamNode, sim_stamp, spin_nodes, use_sim_time
from mhmr_common.team import build_team

from .core import TrustServerCore


class TrustServerNode(TeamNode):
    def __init__(self):
        super().__init__(names.TRUST_SERVER_NODE)
        use_sim_time(self)
        self.specs = build_team(self.cfg)
        self.index_of = {s.name: s.index for s in self.specs}
        self.model = self.cfg["trust"]["model"]
        self.declare_parameter("outcome_key_file", "", ParameterDescriptor(
            description="file with the run's key that /world/task_outcomes must be signed with (set by the "
                        "orchestrator); empty = outcomes are not authenticated"))
        key_file = self.get_parameter("outcome_key_file").value
        self.verifier = auth.OutcomeVerifier(auth.read_key_file(key_file) if key_file else None)
        # with history: a restarted allocator catches up on the trust it missed
        self.state_pub = self.create_publisher(TrustState, names.TRUST_STATE, HISTORY_QOS)
        self.markers_pub = self.create_publisher(MarkerArray, names.TRUST_MARKERS, 10)
        self.exit_publishers = [self.state_pub]
        self.create_subscription(WorldState, names.WORLD_STATE, self._on_state, STEP_QOS)
        self.create_subscription(TaskOutcomes, names.TASK_OUTCOMES, self._on_outcomes, STEP_QOS)
        self.create_subscription(EpisodeControl, names.EPISODE_CONTROL, self._on_control, LATCHED_QOS)
        self.create_service(ShouldAttemptTask, names.SHOULD_ATTEMPT_TASK, self._on_should_attempt)
        self.core: TrustServerCore | None = None
        self.run: int | None = None
        self.readiness_timer(self._announce)

    def _on_control(self, msg: EpisodeControl) -> None:
        if msg.command == EpisodeControl.COMMAND_STOP:
            if self.verifier.rejected_total:
                self.get_logger().warning(f"task outcomes: {self.verifier.summary()} in total")
            self.finish(0)
        elif msg.command == EpisodeControl.COMMAND_RESET and msg.run != self.run:
            self.run = int(msg.run)
            self.core = TrustServerCore(self.cfg, self.specs, int(msg.seed), self.run)
            self.snapshot = None
            self.next_step = 0              # the step whose trust we publish next
            self.states: dict[int, WorldState] = {}
            self.outcomes: dict[int, TaskOutcomes] = {}
            self.new_run()

    def _announce(self) -> None:
        # the allocator reads /trust/state (and hands each agent its own trust in its view)
        missing = ["an EpisodeControl RESET on " + names.EPISODE_CONTROL] if self.run is None else []
        missing += self.unmatched([(self.state_pub, 1)])
        self.report_readiness(self.run, missing)

    def _on_state(self, msg: WorldState) -> None:
        if msg.run == self.run:
            self.run_started = True
            self.states[msg.step] = msg
            self._advance()

    def _on_outcomes(self, msg: TaskOutcomes) -> None:
        if not self._authentic(msg):
            return
        if msg.run == self.run:
            self.outcomes[msg.step] = msg
            self._advance()

    def _authentic(self, msg: TaskOutcomes) -> bool:
        """Only the world may change trust (mhmr_common.auth)."""
        reason = self.verifier.check(bytes(msg.signature), msg.run, msg.step, msg.sequence,
                                     convert.outcomes_from_msg(msg), [o.agent_id for o in msg.outcomes])
        if reason is None:
            return True
        self.get_logger().warning(
            f"rejected task outcomes (run {msg.run}, step {msg.step}, sequence {msg.sequence}): {reason}; "
            f"{self.verifier.summary()} so far", throttle_duration_sec=1.0)
        return False

    def _advance(self) -> None:
        """Publish trust k once state k and (for k > 0) outcomes k-1 are in."""
        while True:
            k = self.next_step
            if k not in self.states or (k > 0 and k - 1 not in self.outcomes):
                return
            state = convert.world_state_from_msg(self.states.pop(k))
            outcomes = convert.outcomes_from_msg(self.outcomes.pop(k - 1)) if k > 0 else ()
            try:
                self.core.observe(outcomes, state)
            except ValueError as exc:
                self.get_logger().error(f"step {k}: outcomes rejected: {exc}")
            self.snapshot = state
            self.next_step = k + 1
            stamp = sim_stamp(k, self.step_duration_s)
            n = len(self.specs)
            self.state_pub.publish(convert.trust_state_to_msg(
                self.core.trust_table(), self.core.overall_trust(), [self.core.facets(i) for i in range(n)],
                [self.core.direct_observations(i) for i in range(n)], self.specs, self.model, self.run, k, stamp))
            if self.markers_pub.get_subscription_count():  # only for someone watching (RViz, Foxglove)
                self.markers_pub.publish(self._markers(state, stamp))

    def _markers(self, state, stamp) -> MarkerArray:
        """A sphere per agent coloured red (low trust) to green (high), with a label."""
        overall = self.core.overall_trust()
        out = MarkerArray()
        for spec, agent in zip(self.specs, state.agents):
            t = float(overall[spec.index])
            for kind, marker_id in ((Marker.SPHERE, 2 * spec.index), (Marker.TEXT_VIEW_FACING, 2 * spec.index + 1)):
                m = Marker(ns="trust", id=marker_id, type=kind, action=Marker.ADD)
                m.header.stamp = stamp
                m.header.frame_id = names.MAP_FRAME
                m.pose.position = Point(x=agent.x, y=agent.y, z=3.0 if spec.layer == "air" else 1.0)
                m.pose.orientation.w = 1.0
                if kind == Marker.SPHERE:
                    m.scale.x = m.scale.y = m.scale.z = 1.5
                else:
                    m.pose.position.z += 1.5
                    m.scale.z = 1.2
                    m.text = f"{spec.name} {t:.2f}"
                m.color = ColorRGBA(r=1.0 - t, g=t, b=0.2, a=1.0)
                out.markers.append(m)
        return out

    def _on_should_attempt(self, request, response):
        if self.core is None or self.snapshot is None:
            response.attempt, response.reason = False, "not_ready"
            response.errors = ["the trust server has no episode yet"]
            return response
        agent = self.index_of.get(request.agent_id, -1)
        decision = self.core.should_attempt(agent, int(request.poi_id), int(request.step), self.snapshot)
        if agent < 0:
            decision_errors = [f"agent_id: unknown agent {request.agent_id!r} (allowed: {', '.join(self.index_of)})"]
        else:
            decision_errors = list(decision.errors)
        response.attempt = bool(decision.attempt)
        response.trust = float(decision.trust)
        response.threshold = float(decision.threshold)
        response.reason = decision.reason
        response.better_agent = self.specs[decision.better_agent].name if 0 <= decision.better_agent < len(self.specs) else ""
        response.errors = decision_errors
        return response


def main(args: list[str] | None = None) -> None:
    sys.exit(spin_nodes(lambda: [TrustServerNode()], args))


if __name__ == "__main__":
    main()
