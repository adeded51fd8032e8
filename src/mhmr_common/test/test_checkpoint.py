"""mhmr_common.checkpoint: durable per-run state that survives SIGKILL."""
import os
import signal
import subprocess
import sys
import time

import numpy as np

from mhmr_common.checkpoint import Checkpoint, open_checkpoint


def test_save_then_load_round_trips_numpy_and_keeps_only_the_latest_step(tmp_path):
    cp = Checkpoint(tmp_path / "a.sqlite")
    q = np.arange(12.0).reshape(3, 4)
    cp.save(0, 5, {"q": q, "pending": ((1, 2), 0)})
    cp.save(0, 6, {"q": q * 2, "pending": None})
    cp.save(1, 0, {"q": q})
    step, state = cp.load(0)
    assert step == 6 and state["pending"] is None
    np.testing.assert_array_equal(state["q"], q * 2)
    assert cp.load(1)[0] == 0
    assert cp.load(2) is None
    cp.close()
    # another connection (a restarted process) sees the same
    again = Checkpoint(tmp_path / "a.sqlite")
    assert again.load(0)[0] == 6
    assert again._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_open_checkpoint_is_off_without_a_directory_and_names_files_by_node(tmp_path):
    assert open_checkpoint("", "/uav_1/agent") is None
    cp = open_checkpoint(str(tmp_path / "state"), "/uav_1/agent")
    assert cp.path == tmp_path / "state" / "uav_1.agent.sqlite"


def test_a_sigkilled_writer_leaves_a_readable_checkpoint(tmp_path):
    path = tmp_path / "k.sqlite"
    writer = subprocess.Popen([sys.executable, "-c", (
        "import sys, numpy as np\n"
        "from mhmr_common.checkpoint import Checkpoint\n"
        f"cp = Checkpoint({str(path)!r})\n"
        "step = 0\n"
        "while True:\n"
        "    cp.save(0, step, {'q': np.full(2000, float(step))})\n"
        "    if step == 50: print('50', flush=True)\n"
        "    step += 1\n")], stdout=subprocess.PIPE, env=os.environ)
    assert writer.stdout.readline().strip() == b"50"
    time.sleep(0.2)
    writer.send_signal(signal.SIGKILL)
    writer.wait()
    step, state = Checkpoint(path).load(0)
    assert step >= 50
    assert np.all(state["q"] == float(step))  # the state of that very step, not a torn mix


def test_latest_is_the_highest_run(tmp_path):
    checkpoint = Checkpoint(tmp_path / "world.sqlite")
    assert checkpoint.latest() is None
    checkpoint.save(0, 499, {"ended": True})
    checkpoint.save(1, 3, {"x": 1})
    checkpoint.save(1, 4, {"x": 2})
    assert checkpoint.latest() == (1, 4, {"x": 2})
