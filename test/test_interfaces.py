"""mhmr_interfaces: generated messages import, round-trip through CDR, mirror the
protocol enums; ShouldAttemptTask works across two processes (SPEC section 8)."""
from __future__ import annotations

import json

import pytest

from mhmr_common import protocol


ROUND_TRIP = r'''
import json, os
from geometry_msgs.msg import Point
from rclpy.serialization import serialize_message, deserialize_message
from mhmr_interfaces import msg as M, srv as S

def rt(m):
    data = serialize_message(m)
    back = deserialize_message(data, type(m))
    assert back == m, (type(m).__name__, m, back)
    return len(data)

sizes = {}
poi = M.Poi(id=7, position=Point(x=1.5, y=-2.0), attribute=M.Poi.ATTRIBUTE_HAZARD,
            complexity=M.Poi.COMPLEXITY_COMPLEX, difficulty=0.75, done=False, performer=-1)
agent = M.AgentState(index=3, name="uav_1", kind=M.AgentState.KIND_UAV,
                     position=Point(x=10.0, y=20.0), speed_mps=2.5, sensing_range_m=15.0,
                     supervisor=0, skills=[0.1, 0.5, 0.9], target_poi=7, performing_poi=-1,
                     busy_steps_left=2, lost=False, last_event=M.AgentState.EVENT_REFUSED,
                     last_event_poi=7, distance_m=123.25)
ws = M.WorldState(step=5, run=2, terrain="rough", done=False, pois=[poi, poi], agents=[agent])
ws.header.frame_id = "map"
ws.header.stamp.sec = 5
sizes["WorldState"] = rt(ws)
sizes["AgentAction"] = rt(M.AgentAction(run=1, step=2, agent=3, agent_id="uav_1",
                                        action=M.AgentAction.ACTION_PERFORM, poi_id=7, refused=True))
out = M.TaskOutcome(step=4, agent=3, agent_id="uav_1", poi_id=7, attribute=1, complexity=3,
                    difficulty=0.75, performance=0.25, success=False, position=Point(x=1.5, y=-2.0))
sizes["TaskOutcomes"] = rt(M.TaskOutcomes(run=1, step=4, outcomes=[out], sequence=2**40,
                                          signature=list(range(32))))
est = M.TrustEstimate(agent=3, agent_id="uav_1", trust=0.6, pooled_by_task=[0.1 * i for i in range(9)],
                      direct_observations=4, facet_names=["ability", "integrity"], facets=[0.5, 0.7])
sizes["TrustState"] = rt(M.TrustState(run=1, step=4, model="ect", estimates=[est, est]))
sizes["Assignments"] = rt(M.Assignments(run=1, step=4, assignments=[
    M.Assignment(agent=0, agent_id="human_1", poi_id=-1), M.Assignment(agent=3, agent_id="uav_1", poi_id=7)]))
view = M.AgentView(run=1, step=4, agent=agent, poi_id=7, has_target=True, target=poi, trust=0.625,
                   reward_complexity=3)
view.header.frame_id = "map"
sizes["AgentView"] = rt(view)
em = M.EpisodeMetrics(run=1, seed=2**63 + 5, model="ect", team="5h5r", terrain="flat")
for i, name in enumerate(n for n in em.get_fields_and_field_types() if em.get_fields_and_field_types()[n] == "double"):
    setattr(em, name, 0.5 + i)
sizes["EpisodeMetrics"] = rt(em)
sizes["EpisodeControl"] = rt(M.EpisodeControl(command=M.EpisodeControl.COMMAND_START, run=3, seed=9,
                                              config_yaml="world:\n  steps: 10\n"))
sizes["Heartbeat"] = rt(M.Heartbeat(node="/world", run=1, step=9))
sizes["Request"] = rt(S.ShouldAttemptTask.Request(agent_id="uav_1", poi_id=7, step=3))
sizes["Response"] = rt(S.ShouldAttemptTask.Response(attempt=False, trust=0.2, threshold=0.5,
                       reason="trust below threshold", better_agent="human_1", errors=["x"]))

consts = {
    "attribute": [M.Poi.ATTRIBUTE_SURVIVOR, M.Poi.ATTRIBUTE_HAZARD, M.Poi.ATTRIBUTE_RESOURCE],
    "complexity": [M.Poi.COMPLEXITY_SIMPLE, M.Poi.COMPLEXITY_MEDIUM, M.Poi.COMPLEXITY_COMPLEX],
    "kind": [M.AgentState.KIND_HUMAN, M.AgentState.KIND_UAV, M.AgentState.KIND_UGV],
}
consts["event"] = {name[len("EVENT_"):]: getattr(M.AgentState, name)
                   for name in dir(M.AgentState) if name.startswith("EVENT_")}
consts["action"] = {name[len("ACTION_"):]: getattr(M.AgentAction, name)
                    for name in dir(M.AgentAction) if name.startswith("ACTION_")}
consts["command"] = [M.EpisodeControl.COMMAND_RESET, M.EpisodeControl.COMMAND_START,
                     M.EpisodeControl.COMMAND_STOP]
fields = {name: getattr(M, name).get_fields_and_field_types() for name in
          ["Poi", "AgentState", "WorldState", "AgentAction", "TaskOutcome", "TaskOutcomes",
           "TrustEstimate", "TrustState", "Assignment", "Assignments", "AgentView", "EpisodeMetrics",
           "EpisodeControl", "Heartbeat"]}
fields["ShouldAttemptTask_Request"] = S.ShouldAttemptTask.Request.get_fields_and_field_types()
fields["ShouldAttemptTask_Response"] = S.ShouldAttemptTask.Response.get_fields_and_field_types()
print(json.dumps({"sizes": sizes, "consts": consts, "fields": fields}))
os._exit(0)
'''


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """Run the round-trip script once in a child with the built environment."""
    import os
    import subprocess
    import sys

    path = tmp_path_factory.mktemp("interfaces") / "round_trip.py"
    path.write_text(ROUND_TRIP)
    proc = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ), stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, (
        "generated mhmr_interfaces did not import or round-trip (did scripts/setup build "
        f"install/?):\n{proc.stdout}\n{proc.stderr[-4000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.timeout(90)
def test_every_message_round_trips_through_cdr(generated):
    assert set(generated["sizes"]) >= {"WorldState", "TaskOutcomes", "TrustState", "EpisodeMetrics",
                                        "Request", "Response"}
    assert all(size > 0 for size in generated["sizes"].values())


@pytest.mark.timeout(90)
def test_constants_equal_protocol_enums(generated):
    consts = generated["consts"]
    assert consts["attribute"] == list(range(len(protocol.ATTRIBUTES)))
    assert consts["complexity"] == list(protocol.COMPLEXITIES)
    assert consts["kind"] == list(range(len(protocol.KINDS)))
    assert consts["event"] == {e.name: e.value for e in protocol.Event}
    assert consts["action"] == {a.name: a.value for a in protocol.ActionKind}
    assert consts["command"] == [0, 1, 2]


@pytest.mark.timeout(90)
def test_fields_mirror_protocol_records(generated):
    fields = generated["fields"]
    assert fields["Poi"] == {
        "id": "uint32", "position": "geometry_msgs/Point", "attribute": "uint8",
        "complexity": "uint8", "difficulty": "double", "done": "boolean", "performer": "int32"}
    agent = fields["AgentState"]
    assert agent["skills"] == "double[3]" and agent["position"] == "geometry_msgs/Point"
    assert agent["last_event"] == "uint8" and agent["supervisor"] == "int32"
    assert fields["WorldState"]["header"] == "std_msgs/Header"
    assert fields["WorldState"]["pois"] == "sequence<mhmr_interfaces/Poi>"
    assert fields["TaskOutcomes"]["signature"] == "sequence<uint8>"
    assert fields["TrustEstimate"]["pooled_by_task"] == "double[9]"
    assert fields["AgentView"]["agent"] == "mhmr_interfaces/AgentState"
    assert fields["AgentView"]["target"] == "mhmr_interfaces/Poi"
    metrics = fields["EpisodeMetrics"]
    for name in ("success_rate", "mean_completion_time_s", "allocation_efficiency",
                 "throughput", "collisions_per_step", "trust_overrides", "failed_attempts"):
        assert metrics[name] == "double", name
    assert metrics["seed"] == "uint64"
    assert fields["ShouldAttemptTask_Request"] == {
        "agent_id": "string", "poi_id": "uint32", "step": "uint32", "run": "uint32", "sequence": "uint64",
        "signature": "sequence<uint8>"}
    # signed agent messages (docs/agent_contract.md, "Keys and signatures")
    for msg in ("AgentAction", "Heartbeat"):
        assert fields[msg]["sequence"] == "uint64" and fields[msg]["signature"] == "sequence<uint8>", msg
    assert fields["ShouldAttemptTask_Response"] == {
        "attempt": "boolean", "trust": "double", "threshold": "double", "reason": "string",
        "better_agent": "string", "errors": "sequence<string>"}
    # Every protocol record field has a counterpart (positions become geometry_msgs/Point).
    import dataclasses
    for record, msg in ((protocol.Poi, "Poi"), (protocol.TaskOutcome, "TaskOutcome"),
                        (protocol.AgentAction, "AgentAction"), (protocol.Assignment, "Assignment"),
                        (protocol.AgentView, "AgentView")):
        for f in dataclasses.fields(record):
            if msg == "Assignment" and f.name == "step":
                assert "step" in fields["Assignments"]  # carried once per step
                continue
            name = {"x": "position", "y": "position", "kind": "action", "me": "agent"}.get(f.name, f.name)
            assert name in fields[msg], f"{msg} lacks {f.name}"


SERVER = r'''
import os, sys, rclpy
from rclpy.node import Node
from mhmr_interfaces.srv import ShouldAttemptTask

class Server(Node):
    def __init__(self):
        super().__init__("trust_server")
        self.create_service(ShouldAttemptTask, "should_attempt_task", self.answer)

    def answer(self, request, response):
        response.attempt = request.poi_id % 2 == 0
        response.trust = 0.25 if not response.attempt else 0.75
        response.threshold = 0.5
        response.reason = f"{request.agent_id} asked about POI {request.poi_id} at step {request.step}"
        response.better_agent = "" if response.attempt else "human_1"
        if request.agent_id == "nobody":
            response.errors = ["unknown agent_id 'nobody'"]
        return response

rclpy.init()
node = Server()
print("ready", flush=True)
try:
    rclpy.spin(node)
except BaseException:
    pass
os._exit(0)
'''

CLIENT = r'''
import json, os, time, rclpy
from mhmr_interfaces.srv import ShouldAttemptTask
rclpy.init()
node = rclpy.create_node("agent_client")
client = node.create_client(ShouldAttemptTask, "/trust_server/should_attempt_task")
t0 = time.monotonic()
if not client.wait_for_service(timeout_sec=60.0):
    print(json.dumps({"error": "service not found"})); os._exit(1)
found = time.monotonic() - t0
answers = []
for agent_id, poi in (("uav_1", 4), ("uav_1", 5), ("nobody", 2)):
    future = client.call_async(ShouldAttemptTask.Request(agent_id=agent_id, poi_id=poi, step=3))
    rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
    r = future.result()
    answers.append(None if r is None else {"attempt": r.attempt, "trust": r.trust,
        "threshold": r.threshold, "reason": r.reason, "better_agent": r.better_agent,
        "errors": list(r.errors)})
print(json.dumps({"found_s": found, "answers": answers}), flush=True)
os._exit(0)
'''


@pytest.mark.timeout(150)
def test_should_attempt_task_across_processes(ros_env, spawn, run_python, line_waiter):
    server = spawn(SERVER, "--ros-args", "-r", "__ns:=/trust_server", env=ros_env)
    line_waiter(server, "ready", timeout=60)
    proc = run_python(CLIENT, env=ros_env, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    print(f"service discovered in {result['found_s']:.2f} s")
    yes, no, bad = result["answers"]
    assert yes == {"attempt": True, "trust": 0.75, "threshold": 0.5,
                   "reason": "uav_1 asked about POI 4 at step 3", "better_agent": "", "errors": []}
    assert no["attempt"] is False and no["better_agent"] == "human_1" and no["trust"] == 0.25
    assert bad["errors"] == ["unknown agent_id 'nobody'"]
