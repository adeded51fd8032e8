"""``mhmr replay``: the summary of a recording, and re-publishing it on a domain.

A small recording is made in a child process with the recorder's own writer
(CDR bytes from rclpy's serializer, as the recorder receives them): 20 steps of
/clock, /world/state and one pose, plus one /episode/metrics. Publishing goes
onto a fresh, reserved domain, heard by a plain rclpy subscriber process.
"""
from __future__ import annotations

import pytest

pytest.importorskip("mcap_ros2")

STEPS = 20

MAKE_RECORDING = r"""
import sys
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from mhmr_interfaces.msg import EpisodeMetrics, WorldState
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from mhmr_bringup.recorder import McapRecording

steps = int(sys.argv[2])
rec = McapRecording(sys.argv[1], metadata={"mhmr": {"team": "2h2r", "model": "ect", "terrain": "flat"}})
for topic, type_name in (("/clock", "rosgraph_msgs/msg/Clock"), ("/world/state", "mhmr_interfaces/msg/WorldState"),
                         ("/uav_1/pose", "geometry_msgs/msg/PoseStamped"),
                         ("/episode/metrics", "mhmr_interfaces/msg/EpisodeMetrics")):
    rec.add_channel(topic, type_name)
wall = 1_700_000_000_000_000_000
for k in range(steps + 1):
    stamp = Time(sec=k, nanosec=0)
    log = wall + k * 20_000_000          # 20 ms apart: 0.4 s of wall time in all
    rec.write("/clock", serialize_message(Clock(clock=stamp)), log, k * 10**9)
    state = WorldState(step=k, run=4, terrain="flat")
    state.header.stamp = stamp
    rec.write("/world/state", serialize_message(state), log, k * 10**9)
    pose = PoseStamped()
    pose.header.stamp = stamp
    pose.pose.position.x = float(k)
    rec.write("/uav_1/pose", serialize_message(pose), log, k * 10**9)
metrics = EpisodeMetrics(run=4, seed=3, model="ect", team="2h2r", terrain="flat", success_rate=0.7, steps=float(steps))
rec.write("/episode/metrics", serialize_message(metrics), wall + (steps + 1) * 20_000_000, steps * 10**9)
rec.close()
print("OK")
"""

# the real CLI once `replay` is wired into it, else the same sub-command from viz_cli
MHMR = r"""
import argparse, sys
from mhmr_bringup import cli
if "replay" in cli.COMMANDS:
    sys.exit(cli.main(sys.argv[1:]))
from mhmr_bringup import viz_cli
parser = argparse.ArgumentParser(prog="mhmr")
viz_cli.add_parsers(parser.add_subparsers(dest="command", required=True))
args = parser.parse_args(sys.argv[1:])
try:
    sys.exit(viz_cli.COMMANDS[args.command](args))
except cli.ConfigError as exc:
    print(f"mhmr: error: {exc}", file=sys.stderr)
    sys.exit(2)
"""

SUBSCRIBER = r"""
import rclpy
from geometry_msgs.msg import PoseStamped
from mhmr_interfaces.msg import EpisodeMetrics, WorldState
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node("replay_listener")
steps = []
def on_state(msg):
    steps.append(msg.step)
    print(f"STATE {msg.step} {msg.run}", flush=True)
def on_metrics(msg):
    print(f"METRICS {msg.run} {msg.success_rate}", flush=True)
reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
node.create_subscription(WorldState, "/world/state", on_state, reliable)
node.create_subscription(EpisodeMetrics, "/episode/metrics", on_metrics, latched)
print("LISTENING", flush=True)
try:
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.1)
except KeyboardInterrupt:
    pass
"""


@pytest.fixture
def recording(tmp_path, ros_env, run_python):
    path = tmp_path / "small.mcap"
    done = run_python(MAKE_RECORDING, str(path), str(STEPS), env=ros_env, timeout=60)
    assert done.returncode == 0 and "OK" in done.stdout, done.stderr[-3000:]
    return path


def test_summary_lists_topics_durations_and_episodes(recording, ros_env, run_python):
    done = run_python(MHMR, "replay", str(recording), env=ros_env, timeout=60)
    assert done.returncode == 0, done.stderr[-3000:]
    out = done.stdout
    assert "team 2h2r, model ect, terrain flat" in out
    assert f"messages    {3 * (STEPS + 1) + 1} on 4 topics" in out
    assert f"sim time    {STEPS:.3f} s" in out
    assert "wall time   0.420 s" in out
    for line in ("/clock", "/world/state", "/uav_1/pose"):
        row = next(r for r in out.splitlines() if r.startswith(line + " "))
        assert row.split()[-1] == str(STEPS + 1)
    assert "mhmr_interfaces/msg/WorldState" in out and "geometry_msgs/msg/PoseStamped" in out
    assert "episodes    1" in out
    assert "run 4 (ect, 2h2r, flat, seed 3): success_rate 0.7, steps 20" in out


def test_summary_of_a_missing_or_broken_file_is_one_error(tmp_path, ros_env, run_python):
    done = run_python(MHMR, "replay", str(tmp_path / "nope.mcap"), env=ros_env, timeout=60)
    assert done.returncode == 2 and "does not exist" in done.stderr
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"not an mcap file at all")
    done = run_python(MHMR, "replay", str(broken), env=ros_env, timeout=60)
    assert done.returncode == 2 and "not a readable MCAP recording" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.timeout(120)
def test_publish_reaches_a_plain_subscriber(recording, ros_env, spawn, run_python, line_waiter):
    listener = spawn(SUBSCRIBER, env=ros_env)
    line_waiter(listener, "LISTENING", timeout=30)
    domain = ros_env["ROS_DOMAIN_ID"]
    done = run_python(MHMR, "replay", str(recording), "--publish", "--domain", domain, "--rate", "4",
                      "--wait", "8", env=ros_env, timeout=90)
    assert done.returncode == 0, done.stderr[-3000:]
    assert f"on ROS_DOMAIN_ID={domain} at 4x" in done.stderr
    assert f"published {3 * (STEPS + 1) + 1} messages on 4 topics" in done.stderr
    seen = line_waiter(listener, f"STATE {STEPS} 4", timeout=30)
    got = [int(line.split()[1]) for line in seen if line.startswith("STATE ")]
    assert got == list(range(got[0], STEPS + 1)) and len(got) >= STEPS // 2, got
    line_waiter(listener, "METRICS 4 0.7", timeout=30)


def test_bad_options_name_the_option(recording, ros_env, run_python):
    done = run_python(MHMR, "replay", str(recording), "--publish", "--rate", "0", env=ros_env, timeout=60)
    assert done.returncode == 2 and "--rate must be a positive number" in done.stderr
    assert "Traceback" not in done.stderr
