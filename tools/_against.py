"""What the benchmarks that time this checkout's code against a git revision's share: the
module as it was at the revision, loaded beside this checkout's, and the summary of the
times (``ms`` and ``ms_against`` per row, ``same`` where the two agreed)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np

REPO = Path(__file__).resolve().parent.parent


def module_at(rev: str, relpath: str, tool: str) -> ModuleType:
    """The module at ``relpath`` (inside the repository) as it was at git revision ``rev``,
    under a name of its own; exits with one line when git cannot show it."""
    src = subprocess.run(
        ["git", "-C", str(REPO), "show", f"{rev}:{relpath}"], capture_output=True, text=True
    )
    if src.returncode != 0:
        raise SystemExit(f"{tool}: cannot read {relpath} at {rev}: {src.stderr.strip()}")
    name = f"{Path(relpath).stem}_at_rev"
    path = Path(tempfile.mkdtemp(prefix=f"{tool}_")) / f"{name}.py"
    path.write_text(src.stdout)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def best_of(repeats: int, run: Callable, prepare: Callable[[], tuple] = tuple):
    """The least wall time (ms) of ``repeats`` calls of ``run(*prepare())``, ``prepare``
    untimed (fresh inputs for a call that changes them), and the last call's output."""
    best, out = float("inf"), None
    for _ in range(repeats):
        args = prepare()
        t = time.perf_counter()
        out = run(*args)
        best = min(best, time.perf_counter() - t)
    return best * 1e3, out


def print_table(rows: list[dict], columns: list[tuple[str, str, int]], against: str | None):
    """One line a row: its ``columns`` (key, header, width), its time, and with ``against``
    the time at that revision and whether the two agreed."""
    head = f"{columns[0][1]:<{columns[0][2]}}" + "".join(f" {h:>{w}}" for _, h, w in columns[1:])
    head += f" {'ms':>8}"
    if against is not None:
        head += f" {'ms ' + against[:10]:>14} {'same':>5}"
    print(head)
    for r in rows:
        key, _, width = columns[0]
        line = f"{r[key]:<{width}}" + "".join(f" {r[k]:>{w}}" for k, _, w in columns[1:])
        line += f" {r['ms']:>8.1f}"
        if against is not None:
            line += f" {r['ms_against']:>14.1f} {str(r['same']):>5}"
        print(line)


def summarise(rows: list[dict], noun: str, against: str | None) -> dict:
    """Count, median and mean of the rows' ``ms``; with ``against``, the same of
    ``ms_against``, the ratio of the totals and how many rows were ``same``."""
    ms = np.array([r["ms"] for r in rows])
    summary = {
        noun: len(rows),
        "median_ms": round(float(np.median(ms)), 1),
        "mean_ms": round(float(ms.mean()), 1),
    }
    if against is not None:
        ms_a = np.array([r["ms_against"] for r in rows])
        summary.update(
            against=against,
            median_ms_against=round(float(np.median(ms_a)), 1),
            mean_ms_against=round(float(ms_a.mean()), 1),
            ratio=round(float(ms.sum() / ms_a.sum()), 3),
            same=sum(r["same"] for r in rows),
        )
    return summary


def print_summary(summary: dict, noun: str, what: str) -> None:
    """The summary's closing lines (``what``: what 'the same' compares)."""
    print(f"{summary[noun]} {noun}: median {summary['median_ms']} ms, mean {summary['mean_ms']} ms")
    if "against" in summary:
        rev = summary["against"]
        print(
            f"at {rev}: median {summary['median_ms_against']} ms, mean "
            f"{summary['mean_ms_against']} ms; ratio of the totals (this / {rev}) "
            f"{summary['ratio']}; the same {what} in {summary['same']} of {summary[noun]}"
        )
