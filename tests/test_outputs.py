"""Output folders are written as one set: a rerun removes the files it no longer writes (and
keeps files the command does not own); a failure midway leaves the previous folder intact."""

import json

import pytest

from maglev_gym.cli._common import check_output
from maglev_gym.common.files import write_outputs


def contents(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_leaderboard_rerun_without_the_curve_removes_the_old_curve(tmp_path, cli):
    out = tmp_path / "board"
    out.mkdir()
    for name in ("rejection_curve.png", "rejection_curve.json", "notes.txt"):
        (out / name).write_text("old")
    r = cli("leaderboard", "--out", str(out), "--only", "--agent", "toy_agents:PID", "--seeds", "0",
            "--steps", "50", "--workers", "1", "--scenarios", "paper-steady", "--robustness", "",
            "--curve", "")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["entries", "index.html", "leaderboard.json",
                                                     "leaderboard.md", "notes.txt", "run.json"]
    assert (out / "notes.txt").read_text() == "old"  # not the command's: kept
    assert [p.name for p in tmp_path.iterdir()] == ["board"]  # no staging folder left


def test_a_failure_midway_leaves_the_previous_folder_intact(tmp_path):
    out = tmp_path / "out"
    write_outputs(out, {"a.json": {"x": 1}, "b.md": "text"}, {"c": 1}, owned=("a.json", "b.md"))
    before = contents(out)
    with pytest.raises(TypeError, match="not JSON serializable"):
        write_outputs(out, {"a.json": {"x": 2}, "b.md": "new", "c.json": {"bad": object()}},
                      {"c": 2}, owned=("a.json", "b.md", "c.json"))
    assert contents(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_write_outputs_replaces_the_set_and_run_json(tmp_path):
    out = tmp_path / "out"
    write_outputs(out, {"a.json": [1], "b.png": b"png"}, {}, owned=("a.json", "b.png"))
    write_outputs(out, {"a.json": [2]}, {}, owned=("a.json", "b.png"))
    assert sorted(contents(out)) == ["a.json", "run.json"]
    assert (out / "a.json").read_text().split() == ["[", "2", "]"]


def test_an_existing_output_file_is_accepted(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("x")
    assert check_output(readme, folder=False) == readme


QUICK = ("--only", "--agent", "toy_agents:PID", "--seeds", "0", "--steps", "50", "--workers", "1",
         "--scenarios", "paper-steady", "--robustness", "", "--curve", "sweep-harmonic-1hz")
PUBLISHED = ("leaderboard.md", "leaderboard.json", "index.html", "rejection_curve.json",
             "rejection_curve.png")


def test_a_reused_run_elsewhere_writes_the_same_bytes_and_names_the_entries_machine(
        tmp_path, cli, monkeypatch):
    """The quickstart in a clone: the stored entries reused on another machine, with other
    package versions and another command line, give byte-identical published files; only
    run.json (this run's record) names the rendering machine, the files name the entry's."""
    from maglev_gym.common import files

    first = tmp_path / "first"
    r = cli("leaderboard", "--out", str(first), *QUICK)
    assert r.returncode == 0, r.stderr
    again = tmp_path / "again"
    again.mkdir()
    (again / "entries").mkdir()
    for p in (first / "entries").iterdir():
        (again / "entries" / p.name).write_bytes(p.read_bytes())
    r = cli("leaderboard", "--out", str(again), *QUICK)  # the first reused run: statuses "reused"
    assert r.returncode == 0 and "re-run" not in r.stdout, r.stdout
    before = {n: (again / n).read_bytes() for n in PUBLISHED}
    monkeypatch.setattr(files, "hardware", lambda: {"cpu": "Elsewhere CPU 9000", "cores": 64,
                                                    "machine": "x86_64", "system": "Linux"})
    monkeypatch.setattr(files, "versions", lambda: {"python": "3.99", "numpy": "9.9"})
    monkeypatch.chdir(tmp_path)
    r = cli("leaderboard", "--out", "again", "--workers", "1", *QUICK)
    assert r.returncode == 0 and "re-run" not in r.stdout, r.stdout
    assert {n: (again / n).read_bytes() for n in PUBLISHED} == before
    [stored] = (again / "entries").glob("*.json")
    entry = json.loads(stored.read_text())
    cpu = entry["hardware"]["cpu"]
    md = (again / "leaderboard.md").read_text()
    assert f"`toy_agents:PID` on {cpu} ({entry['hardware']['cores']} cores" in md
    board = json.loads((again / "leaderboard.json").read_text())
    assert board["measured_on"]["toy_agents:PID"]["hardware"] == entry["hardware"]
    for name in PUBLISHED[:3]:
        assert "Elsewhere CPU" not in (again / name).read_text()
    run = json.loads((again / "run.json").read_text())
    assert run["hardware"]["cpu"] == "Elsewhere CPU 9000" and run["command"]
