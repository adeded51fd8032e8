"""One study through the local process pool and through a Dask cluster on this host.

    source scripts/env.sh
    python bench/study_engines.py [--spec config/studies/paper.yaml] [key=a,b ...] [--workers 2]

Starts a scheduler and ``--workers`` single-threaded workers bound to
127.0.0.1 on a free port (no dashboards), runs the study into a temporary
folder with ``--engine local --jobs W`` and with ``--engine dask``, and prints
episodes/s of each and their ratio, and whether both wrote the same
per_run.csv. The cluster is stopped at the end. On one host the pool should
win (Dask ships every chunk and its rows over TCP); a cluster pays off when it
has more cores than this machine: the ratio times (cluster cores / local cores).
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HOST = "127.0.0.1"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind((HOST, 0))
        return sock.getsockname()[1]


def run(args: list[str]) -> float:
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "mhmr_bringup.cli", *args], cwd=REPO, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"mhmr {' '.join(args)} failed: {proc.stderr.strip()}")
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--spec", default=str(REPO / "config" / "studies" / "paper.yaml"))
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("overrides", nargs="*", default=["team=2h2r,5h5r", "runs=10"])
    args = parser.parse_args()
    dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
    if dask is None:
        sys.exit("no 'dask' command: pip install -r requirements.txt")
    port = free_port()
    address = f"tcp://{HOST}:{port}"
    procs = [subprocess.Popen([dask, "scheduler", "--host", HOST, "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    procs += [subprocess.Popen([dask, "worker", address, "--host", HOST, "--nthreads", "1", "--no-nanny",
                                "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True) for _ in range(args.workers)]
    try:
        from distributed import Client
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(args.workers, timeout=120)
        with tempfile.TemporaryDirectory() as tmp:
            common = ["study", "run", args.spec, *args.overrides, "--no-figures", "--no-progress"]
            t_local = run([*common, "--out", f"{tmp}/local", "--jobs", str(args.workers)])
            t_dask = run([*common, "--out", f"{tmp}/dask", "--engine", "dask", "--address", address])
            episodes = sum(1 for _ in open(f"{tmp}/local/per_run.csv")) - 1
            same = Path(f"{tmp}/local/per_run.csv").read_bytes() == Path(f"{tmp}/dask/per_run.csv").read_bytes()
        print(f"load average {os.getloadavg()[0]:.2f}; {episodes} episodes, {args.workers} workers each "
              f"(wall time of the whole command: config checks and result files included)")
        print(f"{'engine':8s} {'wall s':>8s} {'episodes/s':>11s}")
        print(f"{'local':8s} {t_local:8.2f} {episodes / t_local:11.1f}")
        print(f"{'dask':8s} {t_dask:8.2f} {episodes / t_dask:11.1f}")
        print(f"dask / local episodes/s: {t_local / t_dask:.2f}; same per_run.csv: {'yes' if same else 'NO'}")
        return 0 if same else 1
    finally:
        for proc in procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)


if __name__ == "__main__":
    sys.exit(main())
