"""Authenticated task outcomes: only the world may change trust.

Trust changes only through ``/world/task_outcomes``, so a node that publishes
there can make any agent look perfect. The orchestrator therefore creates a
random key per run (``new_key_file``, mode 0600, in the run directory) and
hands its path to the world and the trust server only. The world signs every
TaskOutcomes message with HMAC-SHA256 over ``canonical_outcomes`` (run, step,
sequence and every field of every outcome) and numbers the messages of a run
1, 2, 3, ...; the trust server (``OutcomeVerifier``) drops a message whose
signature is missing or wrong, or whose sequence is not above the last one it
accepted in that run (a replay).

Pure Python (hmac, hashlib, json): no rclpy, no message types.
"""
from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
from dataclasses import astuple
from pathlib import Path
from typing import Iterable, Sequence

from .config import ConfigError
from .protocol import TaskOutcome

KEY_BYTES = 32
#: a shorter key is a mistake, not a key
MIN_KEY_BYTES = 16
SIGNATURE_BYTES = hashlib.sha256().digest_size

#: reasons a message is rejected (OutcomeVerifier.check)
UNSIGNED, BAD_SIGNATURE, REPLAYED = "unsigned", "bad signature", "replayed or old sequence"


def new_key_file(path: str | os.PathLike) -> Path:
    """Write a fresh random key to ``path`` (mode 0600, created exclusively:
    never through a file or link someone else put there); returns the path.
    A key left by an earlier run in the same place is replaced."""
    path = Path(path)
    try:
        path.unlink()
    except FileNotFoundError:
        pass
    fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    with os.fdopen(fd, "wb") as handle:
        handle.write(secrets.token_bytes(KEY_BYTES))
    return path


def read_key_file(path: str | os.PathLike, what: str = "outcome_key_file") -> bytes:
    """The key in ``path``; ConfigError naming ``what`` when it is unusable."""
    try:
        key = Path(path).read_bytes()
    except OSError as exc:
        raise ConfigError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    if len(key) < MIN_KEY_BYTES:
        raise ConfigError(f"{what}: {path} holds {len(key)} bytes; a key needs at least {MIN_KEY_BYTES}")
    return key


def canonical_outcomes(run: int, step: int, sequence: int, outcomes: Iterable[TaskOutcome],
                       agent_ids: Sequence[str] = ()) -> bytes:
    """The bytes that are signed: JSON of run, step, sequence, every field of
    every outcome (floats as ``repr``, i.e. bit-exact) and the performers' names."""
    record = {"run": int(run), "step": int(step), "sequence": int(sequence),
              "outcomes": [list(astuple(o)) for o in outcomes], "agent_ids": list(agent_ids)}
    return json.dumps(record, sort_keys=True, separators=(",", ":"), allow_nan=True).encode()


def sign(key: bytes, run: int, step: int, sequence: int, outcomes: Iterable[TaskOutcome],
         agent_ids: Sequence[str] = ()) -> bytes:
    """HMAC-SHA256 of ``canonical_outcomes``."""
    return hmac.new(key, canonical_outcomes(run, step, sequence, outcomes, agent_ids), hashlib.sha256).digest()


def verify(key: bytes, signature: bytes, run: int, step: int, sequence: int, outcomes: Iterable[TaskOutcome],
           agent_ids: Sequence[str] = ()) -> bool:
    """True when ``signature`` is the HMAC of this content (constant-time compare)."""
    return hmac.compare_digest(bytes(signature), sign(key, run, step, sequence, outcomes, agent_ids))


class OutcomeVerifier:
    """The trust server's gate: signature first, then replay protection.

    ``check`` returns None for a message to accept (and remembers its
    sequence) or the reason to reject it; rejections are counted per reason.
    A verifier without a key (authentication off) accepts everything.
    """

    def __init__(self, key: bytes | None):
        self.key = key or None
        self.last_sequence: dict[int, int] = {}
        self.rejected: dict[str, int] = {}

    @property
    def enabled(self) -> bool:
        return self.key is not None

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def check(self, signature: bytes, run: int, step: int, sequence: int, outcomes: Iterable[TaskOutcome],
              agent_ids: Sequence[str] = ()) -> str | None:
        if self.key is None:
            return None
        reason = None
        if len(signature) == 0:
            reason = UNSIGNED
        elif not verify(self.key, signature, run, step, sequence, outcomes, agent_ids):
            reason = BAD_SIGNATURE
        elif sequence <= self.last_sequence.get(int(run), 0):
            reason = REPLAYED
        if reason is None:
            self.last_sequence[int(run)] = int(sequence)
        else:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
        return reason

    def summary(self) -> str:
        """e.g. "3 rejected (unsigned 1, bad signature 1, replayed or old sequence 1)"."""
        parts = ", ".join(f"{reason} {count}" for reason, count in sorted(self.rejected.items()))
        return f"{self.rejected_total} rejected" + (f" ({parts})" if parts else "")
