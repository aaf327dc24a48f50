"""``gtsam-ip simulate`` and ``gtsam-ip bench`` end to end, as a user runs them (a
subprocess): the episode folder and its records, bad input, and a benchmark of two seeds on
a local Ray."""

from __future__ import annotations

import csv
import json

import pytest

from gtsam_ip.interaction.outputs import EPISODE_BAG
from tests.test_cli import _one_line, _run

pytestmark = pytest.mark.slow

INTERACTION_KEYS = {"kind", "map", "frame", "decision_ms", "outcome", "reason", "timing_ms"}


def test_simulate_writes_an_episode_that_run_and_evaluate_can_replay(tmp_path):
    out, rrd = tmp_path / "ep", tmp_path / "ep.rrd"
    r = _run(
        "simulate", "two_objects", "--out", out, "--max-pushes", "2", "--seed", "1",
        "--rerun", rrd,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "[1] push" in r.stdout and "objects discovered" in r.stdout
    for name in ("summary.json", "events.jsonl", "segments.npz", "maps", "episode.json"):
        assert (out / name).exists(), name
    assert (out / EPISODE_BAG / "metadata.yaml").is_file()
    lines = [json.loads(x) for x in (out / "interactions.jsonl").read_text().splitlines()]
    assert lines and all(INTERACTION_KEYS <= set(d) for d in lines)
    assert sum(d["kind"] == "push" and d["outcome"] == "done" for d in lines) <= 2
    for d in lines:
        assert d["kind"] in ("push", "grasp") and d["outcome"] in ("done", "refused", "failed")
        if d["kind"] == "grasp":
            assert isinstance(d["success"], bool) or d["outcome"] == "refused"
    metrics = json.loads((out / "evaluation" / "metrics.json").read_text())
    assert {"grasps_attempted", "grasps_succeeded", "pushes", "objects_discovered"} <= set(metrics)
    report = (out / "report.md").read_text()
    assert "pictures/episode.png" in report and (out / "pictures" / "episode.png").is_file()
    # The recording replays: gtsam-ip evaluate scores the episode folder against it.
    ev = tmp_path / "ev"
    r = _run("evaluate", out, out / EPISODE_BAG, "--out", ev)
    assert r.returncode == 0, r.stderr
    again = json.loads((ev / "metrics.json").read_text())
    assert again["objects_discovered"] == metrics["objects_discovered"]
    # The Rerun recording holds every frame the robot saw and a line per interaction.
    from tests.viz.test_rerun_log import read_rrd

    recording = read_rrd(rrd)
    frames = json.loads((out / "summary.json").read_text())["frames_processed"]
    assert recording["/world/camera/image/rgb"]["frames"] == set(range(frames))
    notes = [t for row in recording["/events/interactions"]["rows"] for t in row["TextLog:text"]]
    assert len(notes) == len(lines) and notes[0].startswith("[1] ")


@pytest.mark.parametrize(
    "args, needle",
    [
        (["simulate", "no_such_scene"], "no_such_scene: no such file"),
        (["simulate", "moving_camera"], "the closed loop needs the Fetch"),
        (["bench", "no_such_scene"], "no_such_scene: no such file"),
    ],
)
def test_bad_scenes_give_one_line_and_exit_1(tmp_path, args, needle):
    r = _run(*args, "--out", tmp_path / "x")
    assert needle in _one_line(r, args[0])
    assert not (tmp_path / "x").exists()


def test_a_bad_policy_is_a_usage_error(tmp_path):
    r = _run("simulate", "two_objects", "--out", tmp_path / "x", "--policy", "greedy")
    assert r.returncode == 2 and "greedy" in r.stderr


def test_bench_runs_episodes_on_a_local_ray(tmp_path):
    out = tmp_path / "bench"
    r = _run(
        "bench",
        "one_object",
        "--seeds",
        "2",
        "--policy",
        "none",
        "random",
        "--max-pushes",
        "1",
        "--workers",
        "2",
        "--out",
        out,
    )
    assert r.returncode == 0, r.stderr
    rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    assert len(rows) == 4 and not any("error" in x for x in rows)
    assert {(x["policy"], x["seed"]) for x in rows} == {
        (p, s) for p in ("none", "random") for s in (0, 1)
    }
    assert all(x["pushes"] == 0 for x in rows if x["policy"] == "none")
    assert any(x["pushes"] for x in rows if x["policy"] == "random")
    # The table's figures are the rows' (per policy over every scene).
    with (out / "table.csv").open(newline="") as f:
        summary = {(t["scene"], t["policy"]): t for t in csv.DictReader(f)}
    for policy in ("none", "random"):
        mine = [x for x in rows if x["policy"] == policy]
        t = summary[("all scenes", policy)]
        assert int(t["episodes"]) == len(mine) and int(t["failed"]) == 0
        assert int(t["grasps_succeeded"]) == sum(x["grasps_succeeded"] for x in mine)
        assert int(t["grasps_attempted"]) == sum(x["grasps_attempted"] for x in mine)
        # The none baseline's figure: the first frame's segmentation, scored as the maps.
        assert int(t["first_frame_discovered"]) == sum(x["baseline_discovered"] for x in mine)
        objects = sum(x["objects"] for x in mine)
        assert float(t["pushes_per_object"]) == round(sum(x["pushes"] for x in mine) / objects, 2)
    table = (out / "table.md").read_text()
    assert "| one_object | random |" in table and "| all scenes | none |" in table
    for x in rows:
        assert (out / x["folder"] / "interactions.jsonl").is_file()
        # When each discovered object's map began, in pushes made by then.
        assert len(x["discovery_pushes"]) == x["discovered"]
        assert all(0 <= k <= x["pushes"] for k in x["discovery_pushes"])
    assert (out / "discovery_curve.png").stat().st_size > 0
    assert "episodes in" in r.stdout


def test_bench_without_ray_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    import sys

    from gtsam_ip.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    assert main(["bench", "one_object", "--out", str(tmp_path / "b")]) == 1
    err = capsys.readouterr().err
    assert "pip install 'gtsam-ip[bench]'" in err and not (tmp_path / "b").exists()


@pytest.fixture
def no_ray_start(monkeypatch):
    """bench's input checks run before Ray: reaching run_bench fails the test."""
    from gtsam_ip.interaction import bench

    def started(*args, **kwargs):
        raise AssertionError("bench started its episodes despite bad input")

    monkeypatch.setattr(bench, "run_bench", started)


def _main_error(argv, capsys, code=1):
    from gtsam_ip.cli import main

    if code == 2:
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
    else:
        assert main(argv) == code
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert "Traceback" not in "\n".join(err)
    assert code == 2 or len(err) == 1, err
    return err[-1]


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["moving_camera"], "the closed loop needs the Fetch"),
        (["one_object", "--config", "{missing}"], "missing.yaml: no such file"),
        (["one_object", "--loop-config", "{missing}"], "missing.yaml: no such file"),
        (["one_object", "--loop-config", "{bad}"], "push_distanse_m"),
    ],
)
def test_bench_checks_its_inputs_before_ray(tmp_path, capsys, no_ray_start, extra, needle):
    bad = tmp_path / "bad.yaml"
    bad.write_text("push_distanse_m: 0.1\n")
    extra = [a.format(missing=tmp_path / "missing.yaml", bad=bad) for a in extra]
    line = _main_error(["bench", *extra, "--out", str(tmp_path / "b")], capsys)
    assert line.startswith("gtsam-ip bench: error: ") and needle in line, line
    assert not (tmp_path / "b").exists()


def test_bench_refuses_two_scene_files_of_one_name(tmp_path, capsys, no_ray_start):
    from gtsam_ip.paths import SCENES_DIR

    other = tmp_path / "elsewhere" / "two_objects.yaml"
    other.parent.mkdir()
    other.write_text((SCENES_DIR / "two_objects.yaml").read_text())
    argv = ["bench", "two_objects", str(other), "--out", str(tmp_path / "b")]
    line = _main_error(argv, capsys, code=2)
    assert "different files of one name, two_objects" in line, line
    assert not (tmp_path / "b").exists()


def test_bench_runs_a_scene_named_twice_once():
    from gtsam_ip.cli.bench_cmd import check_scenes
    from gtsam_ip.paths import SCENES_DIR

    names = ["two_objects", str(SCENES_DIR / "two_objects.yaml"), "one_object", "two_objects"]
    assert check_scenes(names) == ["two_objects", "one_object"]


def test_a_bad_ray_address_is_one_line(tmp_path, capsys, monkeypatch):
    ray = pytest.importorskip("ray")

    def refuse(*args, **kwargs):
        raise ConnectionError("no Ray cluster at nowhere:1")

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", refuse)
    argv = ["bench", "one_object", "--address", "nowhere:1", "--out", str(tmp_path / "b")]
    line = _main_error(argv, capsys)
    assert "--address nowhere:1: cannot join Ray" in line and "no Ray cluster" in line, line
    assert not (tmp_path / "b").exists()


def test_bench_exits_1_when_an_episode_failed(tmp_path, capsys, monkeypatch):
    from gtsam_ip.interaction import bench

    def one_failed(scenes, policies, seeds, out, **kwargs):
        rows = [
            {"scene": "one_object", "policy": "none", "seed": 0, "error": "SceneError: boom"},
        ]
        (out / "results.jsonl").write_text(json.dumps(rows[0]) + "\n")
        return {"rows": rows, "table": bench.summarise(rows), "wall_s": 1.0, "same_discovery": []}

    monkeypatch.setattr(bench, "run_bench", one_failed)
    argv = ["bench", "one_object", "--policy", "none", "--out", str(tmp_path / "b")]
    line = _main_error(argv, capsys)
    assert "1 of 1 episodes failed" in line, line
    assert (tmp_path / "b" / "results.jsonl").is_file()  # written all the same
