"""Signed agent messages: an agent is who holds its key, not whoever uses its topic.

Threat: any process on the team's domain can publish ``/<agent>/action`` or
call ``should_attempt_task`` in any agent's name. A rogue node could steer a
teammate (its actions would count instead of the teammate's), learn or use up
another agent's decisions, or claim an agent's place in the team. Once robots
of other stacks join the team (external agents), a topic name proves nothing.

So the orchestrator gives every agent its own random key (``new_agent_keys``:
``<run dir>/keys/<agent>.key``, mode 0600, handed to that agent's process
only; an external agent's integrator is given the file). The agent signs, with
HMAC-SHA256, the canonical bytes of each of its messages: every action, every
READY heartbeat and every should_attempt_task request. The world holds every
agent's key and checks actions and READYs (``AgentVerifier``); the trust
server holds them too and checks requests. A message is rejected when it is

- ``unsigned``: no signature at all;
- ``bad signature``: not made with the key of the agent it is for;
- ``wrong agent``: a genuine message of another agent (uav_1's action on
  ``/uav_2/action``);
- ``replayed or old sequence``: its sequence number was already used, or is
  older than the replay window (``ReplayWindow``) allows.

Sequence numbers are per agent, strictly increasing over all its signed
messages (one counter for actions, READYs and requests; each kind has its own
window at its verifier). A re-sent message is signed again with a fresh
number. Our agent node uses ``max(previous + 1, wall-clock microseconds)``,
so a restarted process starts above anything it sent before.

Not protected: confidentiality (a listener on the domain still reads every
message and reply; that needs DDS Security) and a process that holds the key
(two processes with one agent's key are that agent to the world).

The canonical bytes are ASCII, ``key=value`` fields in a fixed order joined by
single spaces, after a tag that names the kind (docs/agent_contract.md, "Keys
and signatures", has the exact format for integrators in other languages).
Pure Python (hmac, hashlib, re): no rclpy, no message types.
"""
from __future__ import annotations

import hashlib
import hmac
import os
import re
import time
from pathlib import Path
from typing import Iterable

from .auth import BAD_SIGNATURE, REPLAYED, UNSIGNED, new_key_file, read_key_file

WRONG_AGENT = "wrong agent"
#: every reason AgentVerifier rejects a message for
REJECTIONS = (UNSIGNED, BAD_SIGNATURE, WRONG_AGENT, REPLAYED)
#: the reply reason of a should_attempt_task request that failed the check
UNAUTHENTICATED = "unauthenticated"
#: how far behind the highest sequence seen an unseen one is still accepted
WINDOW = 64
KEYS_DIR = "keys"

#: a ROS name token (agent id) and a fully qualified node name: nothing that could break a field apart
_ID = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_NODE = re.compile(r"(/[A-Za-z][A-Za-z0-9_]*)+\Z")


# ----------------------------------------------------------------- key files
def agent_key_path(keys_dir: str | os.PathLike, agent_id: str) -> Path:
    return Path(keys_dir) / f"{agent_id}.key"


def new_agent_keys(keys_dir: str | os.PathLike, agent_ids: Iterable[str]) -> dict[str, Path]:
    """A fresh random key per agent in ``keys_dir`` (created 0700; files 0600,
    created exclusively); agent id -> path."""
    keys_dir = Path(keys_dir)
    keys_dir.mkdir(mode=0o700, exist_ok=True)
    os.chmod(keys_dir, 0o700)
    return {agent_id: new_key_file(agent_key_path(keys_dir, agent_id)) for agent_id in agent_ids}


def read_agent_keys(keys_dir: str | os.PathLike, agent_ids: Iterable[str]) -> dict[str, bytes]:
    """agent id -> key, from ``keys_dir``; ConfigError naming the file when one is unusable."""
    return {agent_id: read_key_file(agent_key_path(keys_dir, agent_id), what="agent_key_dir")
            for agent_id in agent_ids}


# ----------------------------------------------------------------- canonical bytes
def _token(value: str, pattern: re.Pattern, field: str) -> str:
    if not isinstance(value, str) or not pattern.match(value):
        raise ValueError(f"{field}: {value!r} is not a ROS name")
    return value


def _int(value, field: str) -> int:
    if isinstance(value, bool) or int(value) != value:
        raise ValueError(f"{field}: {value!r} is not an integer")
    return int(value)


def canonical_action(run: int, step: int, sequence: int, agent: int, agent_id: str, action: int, poi_id: int,
                     refused: bool) -> bytes:
    """e.g. ``mhmr-action-v1 run=0 step=41 sequence=17 agent=2 agent_id=uav_1 action=1 poi_id=7 refused=0``."""
    return (f"mhmr-action-v1 run={_int(run, 'run')} step={_int(step, 'step')} sequence={_int(sequence, 'sequence')} "
            f"agent={_int(agent, 'agent')} agent_id={_token(agent_id, _ID, 'agent_id')} "
            f"action={_int(action, 'action')} poi_id={_int(poi_id, 'poi_id')} refused={int(bool(refused))}").encode()


def canonical_ready(run: int, node: str, contract_version: int, sequence: int) -> bytes:
    """e.g. ``mhmr-ready-v1 run=0 node=/uav_1/agent contract_version=2 sequence=18``."""
    return (f"mhmr-ready-v1 run={_int(run, 'run')} node={_token(node, _NODE, 'node')} "
            f"contract_version={_int(contract_version, 'contract_version')} "
            f"sequence={_int(sequence, 'sequence')}").encode()


def canonical_request(run: int, step: int, sequence: int, agent_id: str, poi_id: int) -> bytes:
    """e.g. ``mhmr-attempt-v1 run=0 step=41 sequence=19 agent_id=uav_1 poi_id=7``."""
    return (f"mhmr-attempt-v1 run={_int(run, 'run')} step={_int(step, 'step')} sequence={_int(sequence, 'sequence')} "
            f"agent_id={_token(agent_id, _ID, 'agent_id')} poi_id={_int(poi_id, 'poi_id')}").encode()


def sign(key: bytes, canonical: bytes) -> bytes:
    """HMAC-SHA256 of canonical bytes (32 bytes)."""
    return hmac.new(key, canonical, hashlib.sha256).digest()


def _valid(key: bytes | None, signature: bytes, canonical: bytes | None) -> bool:
    return key is not None and canonical is not None and hmac.compare_digest(bytes(signature), sign(key, canonical))


class SequenceCounter:
    """An agent's sequence numbers: ``max(previous + 1, wall-clock microseconds)``,
    strictly increasing, and above what an earlier process of the agent sent."""

    def __init__(self, clock=time.time_ns):
        self._clock = clock
        self.last = 0

    def next(self) -> int:
        self.last = max(self.last + 1, self._clock() // 1000)
        return self.last


# ----------------------------------------------------------------- replay window
class ReplayWindow:
    """The anti-replay window of RFC 4303 (IPsec ESP), section 3.4.3: a number
    above the highest seen is accepted; one within ``size`` below it is accepted
    once; anything older is rejected. Sequence numbers start at 1."""

    def __init__(self, size: int = WINDOW):
        self.size = int(size)
        self.highest = 0
        self.bits = 0       # bit i set: highest - i was seen

    def accept(self, sequence: int) -> bool:
        """True (and remembered) for a number not seen before and not too old."""
        sequence = int(sequence)
        if sequence <= 0:
            return False
        if sequence > self.highest:
            shift = sequence - self.highest
            self.bits = ((self.bits << shift) | 1) & ((1 << self.size) - 1) if shift < self.size else 1
            self.highest = sequence
            return True
        offset = self.highest - sequence
        if offset >= self.size or self.bits >> offset & 1:
            return False
        self.bits |= 1 << offset
        return True

    def state(self) -> tuple[int, int]:
        return self.highest, self.bits

    @classmethod
    def from_state(cls, state: tuple[int, int], size: int = WINDOW) -> "ReplayWindow":
        window = cls(size)
        window.highest, window.bits = int(state[0]), int(state[1])
        return window


class AgentVerifier:
    """The world's (actions, READYs) or the trust server's (requests) gate.

    ``check_*`` return None for a message to accept (its sequence is then
    used up) or the reason to reject it. One replay window per (kind, run,
    agent). Without keys (signing off) everything is accepted. ``state_dict``
    is what a restarted node must restore so a replay stays a replay.
    """

    def __init__(self, keys: dict[str, bytes] | None, window: int = WINDOW):
        self.keys = dict(keys) if keys else None
        self.window = window
        self.windows: dict[tuple[str, int, str], ReplayWindow] = {}

    @property
    def enabled(self) -> bool:
        return self.keys is not None

    def _check(self, kind: str, run: int, agent_id: str, sequence: int, signature: bytes, canonical,
               claimed: str | None = None) -> str | None:
        """``canonical``: a callable giving the message's bytes (it may raise
        ValueError on a malformed field: then no key can have signed it)."""
        if self.keys is None:
            return None
        if len(signature) == 0:
            return UNSIGNED
        try:
            data = canonical()
        except (ValueError, TypeError):
            data = None
        if not _valid(self.keys.get(agent_id), signature, data):
            if claimed is not None and claimed != agent_id and claimed in self.keys:
                try:
                    if _valid(self.keys[claimed], signature, canonical()):
                        return WRONG_AGENT
                except (ValueError, TypeError):
                    pass
            return BAD_SIGNATURE
        window = self.windows.setdefault((kind, int(run), agent_id), ReplayWindow(self.window))
        return None if window.accept(sequence) else REPLAYED

    def check_action(self, topic_agent: str, run: int, step: int, sequence: int, agent: int, agent_id: str,
                     action: int, poi_id: int, refused: bool, signature: bytes) -> str | None:
        """An action that came on ``topic_agent``'s topic: it must be that agent's own."""
        return self._check("action", run, topic_agent, sequence, signature,
                           lambda: canonical_action(run, step, sequence, agent, agent_id, action, poi_id, refused),
                           claimed=agent_id)

    def check_ready(self, agent_id: str, run: int, node: str, contract_version: int, sequence: int,
                    signature: bytes) -> str | None:
        return self._check("ready", run, agent_id, sequence, signature,
                           lambda: canonical_ready(run, node, contract_version, sequence))

    def check_request(self, agent_id: str, run: int, step: int, sequence: int, poi_id: int,
                      signature: bytes) -> str | None:
        return self._check("request", run, agent_id, sequence, signature,
                           lambda: canonical_request(run, step, sequence, agent_id, poi_id))

    def forget_run(self, run: int) -> None:
        """Drop the windows of runs before ``run`` (a finished run's cannot matter)."""
        self.windows = {key: w for key, w in self.windows.items() if key[1] >= run}

    def state_dict(self) -> dict:
        return {key: window.state() for key, window in self.windows.items()}

    def load_state_dict(self, state: dict) -> None:
        self.windows = {key: ReplayWindow.from_state(value, self.window) for key, value in state.items()}


class AgentSigner:
    """An agent's side: sign its messages with its key and fresh sequence numbers.
    Without a key (signing off) signatures are empty."""

    def __init__(self, key: bytes | None, counter: SequenceCounter | None = None):
        self.key = key or None
        self.counter = counter or SequenceCounter()

    def action(self, run: int, step: int, agent: int, agent_id: str, action: int, poi_id: int,
               refused: bool) -> tuple[int, bytes]:
        sequence = self.counter.next()
        if self.key is None:
            return sequence, b""
        return sequence, sign(self.key, canonical_action(run, step, sequence, agent, agent_id, action, poi_id, refused))

    def ready(self, run: int, node: str, contract_version: int) -> tuple[int, bytes]:
        sequence = self.counter.next()
        if self.key is None:
            return sequence, b""
        return sequence, sign(self.key, canonical_ready(run, node, contract_version, sequence))

    def request(self, run: int, step: int, agent_id: str, poi_id: int) -> tuple[int, bytes]:
        sequence = self.counter.next()
        if self.key is None:
            return sequence, b""
        return sequence, sign(self.key, canonical_request(run, step, sequence, agent_id, poi_id))
