"""Graph regression fixtures: saved maps of a committed sequence, re-run and compared.

A fixture folder holds ``manifest.json`` (the sequence, the configuration and the
library versions it was made with) and one saved map per map of the run
(``maps/<id>/``). :func:`run_fixture` re-runs the pipeline exactly as the manifest
says; :func:`compare_fixture` lists what differs from the saved maps within the
tolerances of :class:`gtsam_ip.mapping.compare.Tolerances`.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from gtsam_ip.mapping.compare import Tolerances, compare_maps
from gtsam_ip.mapping.object_map import ObjectMap
from gtsam_ip.mapping.persistence import load_map, save_map
from gtsam_ip.paths import REPO_ROOT

MANIFEST = "manifest.json"


def library_versions() -> dict[str, str]:
    from importlib.metadata import version

    names = {"gtsam": "gtsam", "opencv": "opencv-contrib-python-headless", "numpy": "numpy"}
    return {key: version(dist) for key, dist in names.items()}


def run_fixture(manifest: dict[str, Any]) -> list[ObjectMap]:
    """The maps of a pipeline run over the manifest's sequence with its configuration."""
    from gtsam_ip.io import open_sequence
    from gtsam_ip.pipeline import PipelineConfig, run_sequence

    config = PipelineConfig.from_dict(manifest["config"], where="fixture manifest config")
    with open_sequence(REPO_ROOT / manifest["sequence"]) as seq:
        result = run_sequence(seq, config, max_frames=manifest.get("max_frames"))
    return result.maps


def write_fixture(folder: Path, manifest: dict[str, Any], maps: list[ObjectMap]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    doc = dict(manifest)
    doc["generated_with"] = library_versions()
    doc["maps"] = [
        {
            "id": m.id,
            "keyframes": [kf.frame_index for kf in m.keyframes],
            "factor_counts": m.factor_counts(),
        }
        for m in maps
    ]
    shutil.rmtree(folder / "maps", ignore_errors=True)  # no stale maps of an earlier run
    (folder / "maps").mkdir()
    for m in maps:
        save_map(m, folder / "maps" / m.id, overwrite=True)
    (folder / MANIFEST).write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")


def load_manifest(folder: Path) -> dict[str, Any]:
    return json.loads((folder / MANIFEST).read_text())


def compare_fixture(
    folder: Path, maps: list[ObjectMap], tol: Tolerances | None = None
) -> list[str]:
    """Differences between the saved maps of ``folder`` and ``maps`` (empty: they agree)."""
    manifest = load_manifest(folder)
    expected_ids = [m["id"] for m in manifest["maps"]]
    actual = {m.id: m for m in maps}
    diffs = []
    if sorted(expected_ids) != sorted(actual):
        diffs.append(f"maps {sorted(actual)}, expected {sorted(expected_ids)}")
    for map_id in expected_ids:
        if map_id in actual:
            saved = load_map(folder / "maps" / map_id)
            diffs += [f"map {map_id}: {d}" for d in compare_maps(saved, actual[map_id], tol)]
    return diffs
