"""A node's durable state: the latest checkpoint of each run, in SQLite.

Every stateful node (trust server, allocator, agent) saves what it needs to
resume after each step it publishes, and a restarted process loads the latest
one of its run and carries on from there (issue: faults). Not a core and not
ROS glue: plain sqlite3 and pickle.

- WAL mode with ``synchronous=OFF``: a commit is a write into the OS page
  cache, never an fsync. What this guards against is a crashed or killed
  process, and a SIGKILL can only lose the commit in flight, never corrupt the
  file (the next open rolls the log forward). It does not guard against the
  machine losing power, which ends the run anyway. Measured here (a 13 KB
  Q-table per commit): NORMAL took 59 us a commit on average and up to 5-6 ms
  when the log was checkpointed with an fsync; OFF 32 us, at worst 0.2 ms. In
  a lockstep, one agent's 6 ms stall is the whole team's.
- One row per run, replaced every step: the file stays small however long
  the episode (a history per step would be 500 Q-tables per agent per run).
- The state is pickled (numpy arrays included). The files live in the run
  directory, which the orchestrator creates private (0700): only this user's
  own processes can write what a node will unpickle.
"""
from __future__ import annotations

import os
import pickle
import sqlite3
from pathlib import Path
from typing import Any

_SCHEMA = """CREATE TABLE IF NOT EXISTS checkpoint (
    run   INTEGER PRIMARY KEY,   -- episode index
    step  INTEGER NOT NULL,      -- the last step whose output this state produced
    state BLOB    NOT NULL       -- pickle of the node's state dict
)"""


class Checkpoint:
    """``save(run, step, state)`` after each step; ``load(run)`` on restart."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # one connection per process, used from the executor's thread only
        self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=OFF")
        self._db.execute(_SCHEMA)

    def save(self, run: int, step: int, state: dict[str, Any]) -> None:
        blob = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
        self._db.execute("INSERT OR REPLACE INTO checkpoint (run, step, state) VALUES (?, ?, ?)",
                         (int(run), int(step), blob))

    def load(self, run: int) -> tuple[int, dict[str, Any]] | None:
        """(step, state) of the latest save of ``run``; None if there is none."""
        row = self._db.execute("SELECT step, state FROM checkpoint WHERE run = ?", (int(run),)).fetchone()
        return None if row is None else (int(row[0]), pickle.loads(row[1]))

    def latest(self) -> tuple[int, int, dict[str, Any]] | None:
        """(run, step, state) of the latest save of the highest run; None if there is none."""
        row = self._db.execute("SELECT run, step, state FROM checkpoint ORDER BY run DESC LIMIT 1").fetchone()
        return None if row is None else (int(row[0]), int(row[1]), pickle.loads(row[2]))

    def close(self) -> None:
        self._db.close()


def open_checkpoint(directory: str, node_name: str) -> Checkpoint | None:
    """The checkpoint of ``node_name`` (e.g. ``/uav_1/agent``) under ``directory``;
    None when checkpointing is off (empty directory)."""
    if not directory:
        return None
    file_name = node_name.strip("/").replace("/", ".") + ".sqlite"
    return Checkpoint(Path(directory) / file_name)
