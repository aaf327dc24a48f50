#!/usr/bin/env python3
"""Regenerate the graph regression fixtures in tests/fixtures/ and say what changed.

    python tools/regen_fixtures.py            # compare only: what would change
    python tools/regen_fixtures.py --write    # rewrite the fixtures (then review the diff)

Each fixture re-runs the pipeline on a committed sequence in datasets/sequences/
(never re-recorded) with the configuration in its manifest. A fixture change is a
behaviour change: read the printed differences and commit them deliberately.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

FIXTURES = {
    # name: manifest (the configuration is the default one, stored in full)
    "moving_camera": {"sequence": "datasets/sequences/moving_camera.mcap", "max_frames": None},
    # Three objects, two pushes: the map set splits twice (five maps, two of them ended).
    "three_objects": {"sequence": "datasets/sequences/three_objects.mcap", "max_frames": None},
}


def main() -> int:
    from gtsam_ip.errors import InputError
    from gtsam_ip.fixtures import compare_fixture, run_fixture, write_fixture
    from gtsam_ip.paths import REPO_ROOT
    from gtsam_ip.pipeline import PipelineConfig

    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--write", action="store_true", help="rewrite the fixtures")
    ap.add_argument("names", nargs="*", help=f"fixtures (default: all of {sorted(FIXTURES)})")
    args = ap.parse_args()
    changed = False
    for name in args.names or sorted(FIXTURES):
        folder = REPO_ROOT / "tests" / "fixtures" / name
        manifest = dict(FIXTURES[name], config=PipelineConfig().to_dict())
        maps = run_fixture(manifest)
        if (folder / "manifest.json").exists():
            try:
                diffs = compare_fixture(folder, maps)
            except InputError as exc:  # e.g. saved in an older map format
                diffs = [f"the saved fixture cannot be read: {exc}"]
            print(f"{name}: " + ("unchanged" if not diffs else f"{len(diffs)} differences"))
            for d in diffs:
                print(f"  {d}")
            changed |= bool(diffs)
        else:
            print(f"{name}: new fixture")
            changed = True
        if args.write:
            write_fixture(folder, manifest, maps)
            print(f"  written to {folder}")
    return 1 if changed and not args.write else 0


if __name__ == "__main__":
    sys.exit(main())
