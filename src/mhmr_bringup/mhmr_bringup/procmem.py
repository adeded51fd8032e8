"""Memory of the processes of a team, read from /proc (Linux only, stdlib only).

Three numbers per process, in KiB as the kernel gives them:

- **RSS**: resident pages mapped by the process, shared ones counted in full.
  A team is ~23 Python processes that map the same interpreter, numpy, rclpy
  and Fast DDS libraries (and Fast DDS's shared-memory segments), so summing
  RSS over the team counts those pages ~23 times.
- **PSS** (proportional set size): each resident page divided by the number of
  processes that map it. PSS adds up to the team's real footprint, so it is the
  fair number per process when many processes share libraries.
- **USS** (unique set size, Private_Clean + Private_Dirty): pages only this
  process maps. A leak in a Python process (objects kept alive) grows its
  private anonymous memory, so USS and PSS grow with it; PSS also moves a
  little when *other* processes start or stop sharing a page.

PSS and USS come from ``/proc/<pid>/smaps_rollup`` (Linux >= 4.14, readable
for processes of the same user); where it is missing or unreadable only RSS is
known (``/proc/<pid>/status``) and the others are None. A process that has
exited (no /proc entry, or a zombie without memory) reads as None.

    start = sample_team(team)        # {child name: Memory | None}
    ...
    print(format_table(start, sample_team(team)))

"MB" in the tables is MiB (2**20 bytes), like the kernel's "kB" is KiB.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

PROC = Path("/proc")

#: the fields ``Memory`` has, in the order tables show them by default
FIELDS = ("pss", "uss", "rss")


@dataclass(frozen=True)
class Memory:
    pid: int
    rss_kb: int
    pss_kb: int | None = None
    uss_kb: int | None = None

    def kb(self, field: str) -> int | None:
        if field not in FIELDS:
            raise ValueError(f"memory field must be one of {', '.join(FIELDS)} (got {field!r})")
        return getattr(self, f"{field}_kb")

    def mb(self, field: str) -> float | None:
        value = self.kb(field)
        return None if value is None else value / 1024.0


def _kb_fields(text: str) -> dict[str, int]:
    """``Name:   123 kB`` lines -> {Name: 123}; other lines (the rollup's address
    header, status's non-size fields) are skipped."""
    out: dict[str, int] = {}
    for line in text.splitlines():
        name, sep, rest = line.partition(":")
        parts = rest.split()
        if sep and len(parts) == 2 and parts[1] == "kB" and parts[0].isdigit():
            out[name.strip()] = int(parts[0])
    return out


def _read(path: Path) -> str | None:
    try:
        return path.read_text()
    # ProcessLookupError: the process died between open and read
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None


def read_memory(pid: int, proc: Path = PROC) -> Memory | None:
    """The memory of ``pid`` now, or None if it has exited."""
    rollup = _read(proc / str(pid) / "smaps_rollup")
    fields = _kb_fields(rollup) if rollup else {}
    if "Rss" in fields and "Pss" in fields:
        uss = fields.get("Private_Clean", 0) + fields.get("Private_Dirty", 0)
        return Memory(pid, fields["Rss"], fields["Pss"], uss)
    status = _read(proc / str(pid) / "status")
    rss = _kb_fields(status).get("VmRSS") if status else None
    # a zombie still has a status file but no VmRSS: it holds no memory any more
    return None if rss is None else Memory(pid, rss)


def sample_team(team) -> dict[str, Memory | None]:
    """{child name: Memory | None} for every child of ``team``
    (a ``mhmr_bringup.orchestrator.Team``), in the team's order. A child that
    was never started or has exited is None: its pid may already belong to
    another process, so it is not read."""
    out: dict[str, Memory | None] = {}
    for child in team.children:
        popen = child.popen
        alive = popen is not None and popen.poll() is None
        out[child.name] = read_memory(popen.pid) if alive else None
    return out


def growth_mb(start: Mapping[str, Memory | None], end: Mapping[str, Memory | None],
              field: str = "pss") -> dict[str, float | None]:
    """{name: end - start in MB} for every name in ``start``; None where either
    sample is missing or lacks ``field``."""
    out: dict[str, float | None] = {}
    for name, before in start.items():
        after = end.get(name)
        a = before.mb(field) if before is not None else None
        b = after.mb(field) if after is not None else None
        out[name] = None if a is None or b is None else b - a
    return out


def format_table(start: Mapping[str, Memory | None], end: Mapping[str, Memory | None],
                 fields: Sequence[str] = ("pss", "rss")) -> str:
    """A plain-text table: one row per process, for each of ``fields`` its start
    MB, end MB and growth MB; "exited" where a process was gone, "n/a" where
    the kernel did not give that number. The total row sums PSS and USS only:
    summed RSS counts the shared libraries once per process and means nothing."""
    names = list(start) + [n for n in end if n not in start]
    header = ["process"] + [f"{f.upper()} {col}" for f in fields for col in ("start MB", "end MB", "growth MB")]
    rows: list[list[str]] = []

    def cell(mem: Memory | None, field: str) -> str:
        if mem is None:
            return "exited"
        value = mem.mb(field)
        return "n/a" if value is None else f"{value:.1f}"

    totals = {f: [0.0, 0.0, 0.0] for f in fields}
    complete = {f: True for f in fields}
    for name in names:
        before, after = start.get(name), end.get(name)
        row = [name]
        for f in fields:
            a = before.mb(f) if before is not None else None
            b = after.mb(f) if after is not None else None
            row += [cell(before, f), cell(after, f), "-" if a is None or b is None else f"{b - a:+.1f}"]
            if a is None or b is None:
                complete[f] = False
            else:
                totals[f][0] += a
                totals[f][1] += b
                totals[f][2] += b - a
        rows.append(row)
    total = ["total"]
    for f in fields:
        if f in ("pss", "uss") and complete[f]:
            a, b, g = totals[f]
            total += [f"{a:.1f}", f"{b:.1f}", f"{g:+.1f}"]
        else:
            total += ["", "", ""]
    rows.append(total)

    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
    lines = ["  ".join(h.ljust(w) if i == 0 else h.rjust(w) for i, (h, w) in enumerate(zip(header, widths)))]
    lines.append("  ".join("-" * w for w in widths))
    for r in rows:
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
    return "\n".join(lines)


def pids_with_argument(text: str, proc: Path = PROC) -> list[int]:
    """Pids of live processes (other than this one) with ``text`` in their
    command line, e.g. a run directory every child of a Team is given."""
    found: list[int] = []
    needle = text.encode()
    for entry in proc.iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes()
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
        # empty for zombies and kernel threads: nothing left running there
        if needle in cmdline:
            found.append(int(entry.name))
    return sorted(found)
