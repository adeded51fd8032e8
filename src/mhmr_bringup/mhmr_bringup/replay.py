"""``mhmr replay run.mcap``: what a recording holds, and publishing it again.

The summary needs no ROS: the MCAP file carries every schema, so messages are
decoded with ``mcap_ros2`` from the file alone. ``--publish`` re-publishes the
recorded CDR bytes unchanged (no decode/re-encode) on a ROS domain of this
host, with the recorded gaps between messages (receive times) divided by
``--rate``; latched topics (/world/pois, /world/episode, /episode/metrics,
/mhmr/heartbeat) are published transient_local as in the live system.
"""
from __future__ import annotations

import math
import os
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from mhmr_common import names
from mhmr_common.config import ConfigError

LATCHED_TOPICS = (names.WORLD_POIS, names.EPISODE_CONTROL, names.EPISODE_METRICS, names.HEARTBEAT)
#: default wait after creating the publishers, so subscribers can match first
DISCOVERY_S = 1.0


@dataclass
class RecordingSummary:
    path: Path
    topics: dict[str, str] = field(default_factory=dict)      # topic -> type
    counts: Counter = field(default_factory=Counter)
    wall_start_ns: int = 0
    wall_end_ns: int = 0
    sim_start_ns: int | None = None
    sim_end_ns: int | None = None
    episodes: list[dict] = field(default_factory=list)        # EpisodeMetrics as dicts
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def wall_duration_s(self) -> float:
        return (self.wall_end_ns - self.wall_start_ns) / 1e9 if self.counts else 0.0

    @property
    def sim_duration_s(self) -> float | None:
        if self.sim_start_ns is None or self.sim_end_ns is None:
            return None
        return (self.sim_end_ns - self.sim_start_ns) / 1e9


def _open(path: str | Path):
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"recording {str(path)!r} does not exist (want a .mcap file written by mhmr run --record)")
    return path


def _fields(msg) -> dict:
    """A decoded mcap_ros2 message (dynamic class) as a plain dict."""
    out = {}
    for slot in getattr(msg, "__slots__", ()):
        value = getattr(msg, slot)
        out[slot] = _fields(value) if hasattr(value, "__slots__") else value
    return out


def summarize_recording(path: str | Path) -> RecordingSummary:
    """Topics, types, counts, wall and sim time span, and each episode's metrics."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = _open(path)
    summary = RecordingSummary(path)
    decoders = DecoderFactory()
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[decoders])
            for record in reader.iter_metadata():
                summary.metadata[record.name] = dict(record.metadata)
            info = reader.get_summary()
            if info is not None:
                for channel in info.channels.values():
                    schema = info.schemas.get(channel.schema_id)
                    summary.topics[channel.topic] = schema.name if schema else "?"
            first = True
            for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
                summary.topics.setdefault(channel.topic, schema.name if schema else "?")
                summary.counts[channel.topic] += 1
                if first:
                    summary.wall_start_ns, first = message.log_time, False
                summary.wall_end_ns = message.log_time
                if channel.topic == names.CLOCK:
                    ns = decoded.clock.sec * 1_000_000_000 + decoded.clock.nanosec
                    summary.sim_start_ns = ns if summary.sim_start_ns is None else min(summary.sim_start_ns, ns)
                    summary.sim_end_ns = ns if summary.sim_end_ns is None else max(summary.sim_end_ns, ns)
                elif channel.topic == names.EPISODE_METRICS:
                    row = _fields(decoded)
                    row.pop("header", None)
                    if not any(e["run"] == row["run"] for e in summary.episodes):
                        summary.episodes.append(row)
    except (McapError, ValueError, OSError) as exc:
        raise ConfigError(f"{path}: not a readable MCAP recording ({exc})") from None
    return summary


def format_summary(summary: RecordingSummary) -> str:
    lines = [f"recording   {summary.path}"]
    info = summary.metadata.get("mhmr")
    if info:
        lines.append("team        " + ", ".join(f"{k} {v}" for k, v in info.items()))
    sim = summary.sim_duration_s
    lines.append(f"messages    {sum(summary.counts.values())} on {len(summary.topics)} topics")
    lines.append(f"wall time   {summary.wall_duration_s:.3f} s")
    lines.append("sim time    " + ("n/a (no /clock)" if sim is None else f"{sim:.3f} s "
                                  f"({summary.sim_start_ns / 1e9:.3f} .. {summary.sim_end_ns / 1e9:.3f})"))
    width = max([len(t) for t in summary.topics] + [5])
    type_width = max([len(t) for t in summary.topics.values()] + [4])
    lines.append("")
    lines.append(f"{'topic':{width}s}  {'type':{type_width}s}  count")
    for topic in sorted(summary.topics):
        lines.append(f"{topic:{width}s}  {summary.topics[topic]:{type_width}s}  {summary.counts.get(topic, 0)}")
    lines.append("")
    lines.append(f"episodes    {len(summary.episodes)}")
    keys = ("success_rate", "steps", "mean_completion_time_s", "error_rate", "total_distance_m", "collisions",
            "trust_overrides")
    for episode in summary.episodes:
        values = ", ".join(f"{k} {_short(episode.get(k))}" for k in keys if k in episode)
        lines.append(f"  run {episode['run']} ({episode.get('model', '?')}, {episode.get('team', '?')}, "
                     f"{episode.get('terrain', '?')}, seed {episode.get('seed', '?')}): {values}")
    return "\n".join(lines)


def _short(value) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.4g}"
    return str(value)


# ----------------------------------------------------------------------------- publishing

def publish_recording(path: str | Path, domain: int, rate: float = 1.0, topics: list[str] | None = None,
                      log=print, wait_s: float = DISCOVERY_S) -> Counter:
    """Re-publish the recorded CDR bytes on ``domain``; returns counts per topic."""
    from mcap.reader import make_reader

    from mhmr_common.ros_env import ros_environment
    if not (rate > 0 and math.isfinite(rate)):
        raise ConfigError(f"--rate must be a positive number (got {rate})")
    path = _open(path)
    for key, value in ros_environment(domain).items():  # before rclpy reads the environment
        if value == "":
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from .ros_tools import import_type

    sent: Counter = Counter()
    rclpy.init(args=[])
    node = rclpy.create_node(f"mhmr_replay_{os.getpid()}")
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            info = reader.get_summary()
            if info is None:
                raise ConfigError(f"{path}: has no summary section (was the recording finished?)")
            publishers = {}
            for channel in info.channels.values():
                if topics and channel.topic not in topics:
                    continue
                schema = info.schemas[channel.schema_id]
                latched = channel.topic in LATCHED_TOPICS
                qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100 if not latched else 1,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
                publishers[channel.id] = (channel.topic, node.create_publisher(import_type(schema.name),
                                                                              channel.topic, qos))
            if topics:
                missing = sorted(set(topics) - {t for t, _ in publishers.values()})
                if missing:
                    raise ConfigError(f"--topics: not in the recording: {', '.join(missing)}")
            log(f"replaying {path} on ROS_DOMAIN_ID={domain} at {rate:g}x ({len(publishers)} topics)")
            _spin_for(node, wait_s)
            started = time.monotonic()
            first_ns = None
            for _, channel, message in reader.iter_messages(log_time_order=True):
                if channel.id not in publishers:
                    continue
                if first_ns is None:
                    first_ns = message.log_time
                due = started + (message.log_time - first_ns) / 1e9 / rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                topic, publisher = publishers[channel.id]
                publisher.publish(message.data)  # bytes: published as serialized CDR
                sent[topic] += 1
            from rclpy.duration import Duration
            for _, publisher in publishers.values():  # let reliable writers deliver the tail
                publisher.wait_for_all_acked(Duration(seconds=2.0))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    log(f"published {sum(sent.values())} messages on {len(sent)} topics")
    return sent


def _spin_for(node, seconds: float) -> None:
    import rclpy
    end = time.monotonic() + seconds
    while time.monotonic() < end and rclpy.ok():
        rclpy.spin_once(node, timeout_sec=min(0.05, max(0.0, end - time.monotonic())))


def cmd_replay(args) -> int:
    if not args.publish:
        print(format_summary(summarize_recording(args.recording)))
        return 0
    from mhmr_common.ros_env import free_domain_id, release_domain_id
    summarize_recording(args.recording)  # a bad file fails before anything starts
    own = args.domain is None
    domain = free_domain_id() if own else args.domain
    try:
        publish_recording(args.recording, domain, args.rate, args.topics,
                          log=lambda text: print(f"mhmr: {text}", file=sys.stderr), wait_s=args.wait)
    finally:
        if own:
            release_domain_id(domain)
    return 0
