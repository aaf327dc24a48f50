"""Episode benchmarks on Ray: every (scene, policy, seed) an episode, one Ray task each, the
results gathered as files and one table.

:func:`run_bench` starts (or joins, with ``address``) a Ray cluster, submits one task per
episode (each task writes its episode folder under ``DIR/episodes/<scene>/<policy>/seed<k>``
and returns its row), gathers the rows as they finish (a failed episode is reported with its
error and the others go on), and writes ``DIR/results.jsonl`` (one row per episode),
``DIR/table.md`` / ``table.csv`` (per scene and policy), ``DIR/bench.json`` and
``DIR/discovery_curve.png`` (the share discovered against pushes per object, per policy). Ray is an
optional dependency (``pip install 'gtsam-ip[bench]'``): without it :func:`import_ray` says
how to install it.
"""

from __future__ import annotations

import csv
import json
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gtsam_ip.errors import ConfigError, GtsamIpError

#: Columns of the table, in order: (key, heading).
COLUMNS = (
    ("scene", "scene"),
    ("policy", "policy"),
    ("episodes", "episodes"),
    ("failed", "failed"),
    ("objects", "objects"),
    ("discovered", "discovered"),
    ("discovered_share", "discovered %"),
    ("first_frame_discovered", "first frame alone"),
    ("fallen", "fell off"),
    ("purity", "purity"),
    ("pushes_per_object", "pushes / object"),
    ("grasps_attempted", "grasps tried"),
    ("grasps_succeeded", "grasps ok"),
    ("decision_ms_median", "decision ms median"),
    ("decision_ms_p95", "decision ms p95"),
    ("wall_s_per_interaction", "wall s / interaction"),
)


def import_ray():
    """The ``ray`` module, or a ConfigError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise ConfigError(
            "gtsam-ip bench runs its episodes on Ray, which is not installed: "
            "pip install 'gtsam-ip[bench]' (or: pip install ray)"
        ) from None
    return ray


@dataclass(frozen=True)
class EpisodeTask:
    """One episode of a benchmark."""

    scene: str  # a shipped scene's name or a scene file
    policy: str
    seed: int
    folder: str  # its folder under the benchmark's, relative
    max_pushes: int | None = None
    keep_bag: bool = False
    renderer: str = "auto"
    pipeline_config: str | None = None  # YAML file
    loop_config: str | None = None  # YAML file


def run_task(task: EpisodeTask) -> tuple[dict[str, Any], bytes]:
    """Run one episode (in a Ray worker, on any machine of the cluster, or here): its row
    (or the error it met) and its folder as a tar archive, which the driver unpacks (so
    the results gather on the driver's disk wherever the episode ran)."""
    import io
    import tarfile
    import tempfile

    # One BLAS thread per worker: set by run_bench's runtime_env before numpy loads.
    with tempfile.TemporaryDirectory(prefix="gtsam_ip_episode_") as tmp:
        folder = Path(tmp) / "episode"
        row = _run_into(task, folder)
        packed = io.BytesIO()
        if folder.is_dir():
            with tarfile.open(fileobj=packed, mode="w") as tar:
                tar.add(folder, arcname=".")
        return row, packed.getvalue()


def _run_into(task: EpisodeTask, folder: Path) -> dict[str, Any]:
    from gtsam_ip.interaction.config import load_interaction_config
    from gtsam_ip.interaction.run import run_episode
    from gtsam_ip.paths import SCENES_DIR, resolve_data_file
    from gtsam_ip.pipeline import load_config
    from gtsam_ip.sim.scene import load_scene

    row: dict[str, Any] = {"scene": task.scene, "policy": task.policy, "seed": task.seed}
    t0 = time.perf_counter()
    try:
        scene = load_scene(resolve_data_file(task.scene, SCENES_DIR, (".yaml", ".yml")))
        out = run_episode(
            scene,
            folder,
            policy=task.policy,
            seed=task.seed,
            pipeline_config=load_config(task.pipeline_config),
            interaction_config=load_interaction_config(task.loop_config, task.max_pushes),
            renderer=task.renderer,
            overwrite=True,
            keep_bag=task.keep_bag,
        )
    except Exception as exc:  # reported in the table; the other episodes go on
        known = isinstance(exc, GtsamIpError)
        row.update(
            error=f"{type(exc).__name__}: {exc}",
            traceback=None if known else traceback.format_exc(),
            wall_s=round(time.perf_counter() - t0, 2),
        )
        return row
    e, m = out["episode"], out["metrics"]
    objects = m.get("objects", [])
    found = [o for o in objects if o["discovered"]]
    row.update(
        folder=task.folder,
        end_reason=e["end_reason"],
        objects=len(objects),
        discovered=len(found),
        baseline_discovered=m.get("baseline_objects_discovered"),
        purities=[o["purity"] for o in found],
        pushes=e["pushes"],
        pushes_refused=e["pushes_refused"],
        grasps_attempted=e["grasps_attempted"],
        grasps_succeeded=e["grasps_succeeded"],
        decision_ms=_interaction_values(folder, "decision_ms", executed_only=False),
        wall_s_interactions=_interaction_values(folder, "wall_s", executed_only=True),
        false_splits=m.get("false_splits"),
        fallen=e.get("objects_fallen", []),
        discovery_pushes=discovery_pushes(folder, objects),
        wall_s=round(time.perf_counter() - t0, 2),
    )
    return row


def discovery_pushes(folder: Path, objects: list[dict[str, Any]]) -> list[int]:
    """Per discovered object of an episode (``objects``: the evaluation's), how many pushes
    had been made when the map that discovered it began (its ``map_created`` event's frame:
    a push at frame k is seen at frame k + 1); ascending."""
    began: dict[str, int] = {}
    for line in (folder / "events.jsonl").read_text().splitlines():
        e = json.loads(line)
        if e.get("event") == "map_created":
            began.setdefault(e["map"], int(e["frame"]))
    pushed = [
        int(d["frame"])
        for d in map(json.loads, (folder / "interactions.jsonl").read_text().splitlines())
        if d["kind"] == "push" and d["outcome"] != "refused"
    ]
    return sorted(
        sum(1 for f in pushed if f < began[o["map_id"]])
        for o in objects
        if o["discovered"] and o.get("map_id") in began
    )


def same_discovery(rows: list[dict[str, Any]], a: str, b: str) -> dict[str, Any]:
    """Pushes each of two policies needed for the same discovery: per (scene, seed) both ran,
    the pushes until the k-th object was discovered, k the fewer objects either discovered
    in that episode; summed over the episodes."""
    ok = {(r["scene"], r["seed"], r["policy"]): r for r in rows if "error" not in r}
    episodes = objects = pushes_a = pushes_b = 0
    for (scene, seed, policy), ra in sorted(ok.items()):
        rb = ok.get((scene, seed, b))
        if policy != a or rb is None:
            continue
        da, db = ra.get("discovery_pushes") or [], rb.get("discovery_pushes") or []
        k = min(len(da), len(db))
        if k == 0:
            continue
        episodes, objects = episodes + 1, objects + k
        pushes_a, pushes_b = pushes_a + da[k - 1], pushes_b + db[k - 1]
    return {
        "policies": [a, b],
        "episodes": episodes,
        "objects": objects,
        "pushes": {a: pushes_a, b: pushes_b},
    }


def discovery_curve(
    rows: list[dict[str, Any]], policy: str, step: float = 0.25, stop: float = 8.0
) -> tuple[np.ndarray, np.ndarray]:
    """The share of the objects discovered (over every episode of ``policy``) against the
    pushes made per object of the scene: ``(x, share)`` at every ``step`` up to ``stop``."""
    x = np.arange(0.0, stop + 1e-9, step)
    found = np.zeros(len(x))
    total = 0
    for r in rows:
        if r["policy"] != policy or "error" in r or not r["objects"]:
            continue
        total += r["objects"]
        at = np.asarray(r.get("discovery_pushes") or [], dtype=float) / r["objects"]
        found += (at[None, :] <= x[:, None] + 1e-9).sum(axis=1)
    return x, found / max(total, 1)


def comparisons(rows: list[dict[str, Any]], policies: list[str]) -> list[dict[str, Any]]:
    """:func:`same_discovery` of every policy that pushes against the paper's (``random``),
    when both ran."""
    if "random" not in policies:
        return []
    return [same_discovery(rows, p, "random") for p in policies if p not in ("none", "random")]


def format_comparison(c: dict[str, Any]) -> str:
    """One line of :func:`same_discovery`'s result."""
    a, b = c["policies"]
    return (
        f"for the same discovery ({c['objects']} objects over {c['episodes']} episodes, the "
        f"fewer either found in each): {a} {c['pushes'][a]} pushes, {b} {c['pushes'][b]}"
    )


def _interaction_values(folder: Path, key: str, executed_only: bool) -> list[float]:
    out = []
    for line in (folder / "interactions.jsonl").read_text().splitlines():
        d = json.loads(line)
        if executed_only and d["outcome"] == "refused":
            continue
        out.append(float(d[key]))
    return out


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The table's rows: per (scene, policy), over its seeds; then one row per policy over
    every scene ("all scenes")."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scene"], r["policy"]), []).append(r)
    out = [_aggregate(scene, policy, rs) for (scene, policy), rs in sorted(groups.items())]
    for policy in sorted({r["policy"] for r in rows}):
        out.append(_aggregate("all scenes", policy, [r for r in rows if r["policy"] == policy]))
    return out


def _aggregate(scene: str, policy: str, rows: list[dict]) -> dict[str, Any]:
    ok = [r for r in rows if "error" not in r]
    objects = sum(r["objects"] for r in ok)
    found = sum(r["discovered"] for r in ok)
    purities = [p for r in ok for p in r["purities"]]
    decisions = [v for r in ok for v in r["decision_ms"]]
    walls = [v for r in ok for v in r["wall_s_interactions"]]
    return {
        "scene": scene,
        "policy": policy,
        "episodes": len(rows),
        "failed": len(rows) - len(ok),
        "objects": objects,
        "discovered": found,
        "discovered_share": None if not objects else round(100.0 * found / objects, 1),
        # The first frame's segmentation alone, scored as the maps are: the `none` baseline.
        "first_frame_discovered": sum(int(r.get("baseline_discovered") or 0) for r in ok),
        # Objects the robot pushed or knocked off the table (ground truth).
        "fallen": sum(len(r.get("fallen") or []) for r in ok),
        "purity": None if not purities else round(float(np.mean(purities)), 4),
        "pushes_per_object": None
        if not objects
        else round(sum(r["pushes"] for r in ok) / objects, 2),
        "grasps_attempted": sum(r["grasps_attempted"] for r in ok),
        "grasps_succeeded": sum(r["grasps_succeeded"] for r in ok),
        "decision_ms_median": _pct(decisions, 50),
        "decision_ms_p95": _pct(decisions, 95),
        "wall_s_per_interaction": _pct(walls, 50, 2),
    }


def _pct(values: list[float], q: float, digits: int = 1) -> float | None:
    return None if not values else round(float(np.percentile(values, q)), digits)


def format_table(table: list[dict[str, Any]]) -> str:
    """The table as Markdown."""
    head = "| " + " | ".join(h for _, h in COLUMNS) + " |"
    rule = "|" + "|".join("---" for _ in COLUMNS) + "|"
    lines = [head, rule]
    for row in table:
        cells = []
        for key, _ in COLUMNS:
            v = row.get(key)
            cells.append("-" if v is None else (f"{v:g}" if isinstance(v, float) else str(v)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run_bench(
    scenes: list[str],
    policies: list[str],
    seeds: int,
    out: str | Path,
    *,
    address: str | None = None,
    workers: int | None = None,
    max_pushes: int | None = None,
    keep_bags: bool = False,
    renderer: str = "auto",
    pipeline_config: str | None = None,
    loop_config: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the benchmark (module docstring) into the existing folder ``out``; return
    ``{"rows", "table", "wall_s"}``. The files are written into ``out`` one after another:
    for an all-or-nothing result, pass a folder that is moved into place afterwards
    (``gtsam-ip bench`` passes :func:`gtsam_ip.io.atomic.atomic_output`'s)."""
    ray = import_ray()
    out = Path(out)
    tasks = [
        EpisodeTask(
            scene,
            policy,
            seed,
            f"episodes/{Path(scene).stem}/{policy}/seed{seed}",
            max_pushes,
            keep_bags,
            renderer,
            None if pipeline_config is None else str(pipeline_config),
            None if loop_config is None else str(loop_config),
        )
        for scene in scenes
        for policy in policies
        for seed in range(seeds)
    ]
    t0 = time.perf_counter()
    started = not ray.is_initialized()
    if started:
        kwargs: dict[str, Any] = dict(
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
            runtime_env={"env_vars": {"OPENBLAS_NUM_THREADS": "1"}},
        )
        try:
            if address:
                ray.init(address=address, **kwargs)
            else:
                ray.init(num_cpus=workers, **kwargs)
        except Exception as exc:  # Ray's own errors (connection, bad address) are not ours
            what = f"--address {address}: cannot join Ray" if address else "cannot start Ray"
            raise ConfigError(f"{what}: {type(exc).__name__}: {exc}") from None
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_task)
        pending = {remote.remote(t): t for t in tasks}
        rows = []
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            ref = done[0]
            task = pending.pop(ref)
            try:
                row, packed = ray.get(ref)
            except Exception as exc:  # the worker itself died
                row = {
                    "scene": task.scene,
                    "policy": task.policy,
                    "seed": task.seed,
                    "error": f"{type(exc).__name__}: {exc}",
                }
            else:
                try:
                    _unpack(packed, out / task.folder)
                except Exception as exc:  # the episode ran: keep its row, say its folder is lost
                    row["unpack_error"] = f"{type(exc).__name__}: {exc}"
            rows.append(row)
            if progress is not None:
                progress(_progress_line(row, len(rows), len(tasks), time.perf_counter() - t0))
    finally:
        if started:
            ray.shutdown()
    rows.sort(key=lambda r: (r["scene"], r["policy"], r["seed"]))
    table = summarise(rows)
    wall = time.perf_counter() - t0
    with (out / "results.jsonl").open("w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
    compared = comparisons(rows, policies)
    notes = "".join(f"\n- {format_comparison(c)}" for c in compared)
    (out / "table.md").write_text(format_table(table) + ("\n" + notes if notes else "") + "\n")
    with (out / "table.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow([k for k, _ in COLUMNS])
        for row in table:
            w.writerow([row.get(k) for k, _ in COLUMNS])
    doc = {
        "scenes": scenes,
        "policies": policies,
        "seeds": seeds,
        "episodes": len(tasks),
        "failed": sum("error" in r for r in rows),
        "wall_s": round(wall, 1),
        "table": table,
        "same_discovery": compared,
    }
    _plot_curves(rows, policies, out / "discovery_curve.png")
    (out / "bench.json").write_text(json.dumps(doc, indent=2) + "\n")
    return {"rows": rows, "table": table, "wall_s": wall, "same_discovery": compared}


def _plot_curves(rows: list[dict[str, Any]], policies: list[str], path: Path) -> None:
    from gtsam_ip.interaction.pictures import plot_discovery_curves

    curves = {p: discovery_curve(rows, p) for p in policies}
    plot_discovery_curves(curves, path, first_frame_share(rows))


def first_frame_share(rows: list[dict[str, Any]]) -> float | None:
    """The share of the objects the first frame's segmentation alone discovers (the ``none``
    baseline's figure; the same for every policy of a scene and seed), over the episodes of
    one policy; None without any."""
    policy = next((r["policy"] for r in rows if "error" not in r), None)
    mine = [r for r in rows if r["policy"] == policy and "error" not in r]
    objects = sum(r["objects"] for r in mine)
    if not objects:
        return None
    return sum(int(r.get("baseline_discovered") or 0) for r in mine) / objects


def _unpack(packed: bytes, folder: Path) -> None:
    import io
    import tarfile

    if not packed:
        return
    folder.mkdir(parents=True)
    with tarfile.open(fileobj=io.BytesIO(packed), mode="r") as tar:
        tar.extractall(folder, filter="data")


def _progress_line(row: dict, k: int, n: int, elapsed: float) -> str:
    head = f"[{k}/{n}] {row['scene']} {row['policy']} seed {row['seed']}"
    if "error" in row:
        return f"{head}: FAILED ({row['error']})"
    dec = row["decision_ms"]
    med = "-" if not dec else f"{float(np.median(dec)):.0f} ms"
    return (
        f"{head}: {row['discovered']}/{row['objects']} discovered, {row['pushes']} pushes, "
        f"grasps {row['grasps_succeeded']}/{row['grasps_attempted']}, decision {med} median, "
        f"{row['wall_s']:.0f} s; elapsed {elapsed:.0f} s"
    )
