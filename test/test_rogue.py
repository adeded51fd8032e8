"""A rogue node cannot change trust: forged and replayed outcomes are rejected.

A 2H-2R team runs with authenticated outcomes (the orchestrator's default).
A separate plain-rclpy process on the same domain, which has no key, publishes
on ``/world/task_outcomes`` while the episode runs: unsigned claims that uav_1
succeeded at performance 1.0, the same claims with a made-up signature, and
replays of genuine messages it captured. The episode must still give exactly
the batch engine's metrics (trust never saw the forgeries) and the trust
server's log must count every rejected message.
"""
from __future__ import annotations

import json
import re

import pytest

from mhmr_lab.episode import run_episode
from mhmr_bringup.orchestrator import Team
from mhmr_common.config import load_config
from mhmr_common.ros_env import child_environment

SEED = 11
RATE_HZ = 15.0          # ~260 steps: long enough for the forger to act mid-episode
EPISODE_TIMEOUT_S = 240.0

FORGER = r'''
import json, os, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from rclpy.duration import Duration
from mhmr_interfaces.msg import EpisodeMetrics, TaskOutcome, TaskOutcomes

ROUNDS = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node("innocent_looking_node")
step_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
genuine = []
done = []
# the node hears its own forgeries too (frame "forged"): keep only the world's messages
node.create_subscription(TaskOutcomes, "/world/task_outcomes",
                         lambda m: genuine.append(m) if m.header.frame_id != "forged" else None, step_qos)
node.create_subscription(EpisodeMetrics, "/episode/metrics", lambda m: done.append(m), latched)
pub = node.create_publisher(TaskOutcomes, "/world/task_outcomes", step_qos)

def forged(step, signature):
    claim = TaskOutcome(step=step, agent=2, agent_id="uav_1", poi_id=0, attribute=0, complexity=3,
                        difficulty=0.9, performance=1.0, success=True)
    msg = TaskOutcomes(run=genuine[-1].run, step=step, outcomes=[claim] * 3,
                       sequence=genuine[-1].sequence + 1, signature=signature)
    msg.header.frame_id = "forged"
    return msg

sent = {"unsigned": 0, "bad_signature": 0, "replay": 0}
rounds = 0
deadline = time.monotonic() + 240.0
while rclpy.ok() and not done and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
    # forge mid-episode, once the trust server (and only it, or a recorder) listens
    if rounds < ROUNDS and len(genuine) >= 5 and pub.get_subscription_count() >= 1:
        nxt = genuine[-1].step + 1          # the step whose outcomes the trust server waits for
        pub.publish(forged(nxt, b""))
        pub.publish(forged(nxt, os.urandom(32)))
        pub.publish(genuine[len(genuine) // 2])   # a genuine message, already used: a replay
        sent["unsigned"] += 1; sent["bad_signature"] += 1; sent["replay"] += 1
        rounds += 1
        if rounds == ROUNDS:
            pub.wait_for_all_acked(Duration(seconds=10.0))
        time.sleep(0.1)
print(json.dumps({"sent": sent, "genuine_seen": len(genuine), "episode_done": bool(done),
                  "genuine_signed": [len(m.signature) == 32 for m in genuine]}), flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


@pytest.mark.timeout(300)
def test_forged_and_replayed_outcomes_change_nothing(tmp_path, spawn, line_waiter):
    cfg = load_config("2h2r", "ect")
    rounds = 10
    with Team(cfg, SEED, 0, 1, rate_hz=RATE_HZ, run_dir=tmp_path / "run") as team:
        assert team.outcome_key_file.exists()
        env = child_environment(team.domain)  # the team's domain, but no key
        env["PYTHONUNBUFFERED"] = "1"
        forger = spawn(FORGER, str(rounds), env=env)  # stopped by the fixture, pass or fail
        rows = team.wait(timeout_s=EPISODE_TIMEOUT_S)
        trust_log_path = team.child("trust_server").log_path
        output = "".join(line_waiter(forger, None, timeout=60.0))  # it ends once it has seen the metrics
    forger.wait(10)
    lines = [line for line in output.splitlines() if line.startswith("{")]
    assert forger.returncode == 0 and lines, output[-3000:]
    report = json.loads(lines[-1])
    assert report["genuine_seen"] >= 5 and report["sent"]["unsigned"] == rounds, report
    assert all(report["genuine_signed"]), "the world's outcomes should all be signed"
    sent = sum(report["sent"].values())

    # (a) trust was untouched: exactly the in-process episode
    assert rows[0] == run_episode(cfg, SEED, 0).row()

    # (b) the trust server counted (and said) every rejection
    log = trust_log_path.read_text(errors="replace")
    counts = [int(n) for n in re.findall(r"(\d+) rejected", log)]
    assert counts and max(counts) >= sent, f"sent {sent}; trust server log:\n{log[-3000:]}"
    for reason in ("unsigned", "bad signature", "replayed or old sequence"):
        assert reason in log, log[-3000:]


@pytest.mark.timeout(120)
def test_key_file_is_private_and_reaches_only_world_and_trust_server(tmp_path):
    team = Team(load_config("2h2r", "ect"), SEED, 0, 1, run_dir=tmp_path / "run")
    try:
        key = team.outcome_key_file
        assert key == tmp_path / "run" / "outcome.key"
        assert key.stat().st_mode & 0o777 == 0o600 and len(key.read_bytes()) == 32
        given = {c.name for c in team.plan() if any(str(key) in arg for arg in c.argv)}
        assert given == {"world", "trust_server"}
    finally:
        team.stop()  # nothing started; releases the domain
