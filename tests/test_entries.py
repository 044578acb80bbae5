"""Stored leaderboard entries: the schema, the hashes, and the leaderboard built from entries
(reused while nothing changed, re-run when the agent, suite, scenarios or env version did)."""

import json
import shutil
from pathlib import Path

import pytest

from maglev_gym.common.paths import policy_dir
from maglev_gym.evaluation.agent_spec import AgentSpec
from maglev_gym.evaluation.scenarios import load_scenario
from maglev_gym.leaderboard import entries

QUICK = ("--only", "--agent", "pid", "--seeds", "0-1", "--steps", "60", "--workers", "1",
         "--scenarios", "paper-steady,nonlinear-step", "--robustness", "", "--curve", "")


def run_board(cli, out, *extra):
    r = cli("leaderboard", "--out", str(out), *QUICK, *extra)
    assert r.returncode == 0, r.stderr
    return r


def test_the_schema_file_is_a_valid_json_schema_and_ships_in_the_package():
    import jsonschema

    schema = json.loads(entries.SCHEMA_FILE.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["properties"]["schema_version"] == {"const": entries.SCHEMA_VERSION,
                                                      "description": "The version of this schema."}
    pyproject = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert "schema/*.json" in pyproject


def test_scenario_hash_follows_the_options_not_the_description():
    a = load_scenario("nonlinear-step")
    b = load_scenario("nonlinear-step").with_steps(a.steps)
    assert entries.scenario_hash(a) == entries.scenario_hash(b)
    import dataclasses
    assert entries.scenario_hash(dataclasses.replace(a, description="other words")) == \
        entries.scenario_hash(a)
    assert entries.scenario_hash(a.with_steps(a.steps + 1)) != entries.scenario_hash(a)
    assert entries.scenario_hash(load_scenario("paper-steady")) != entries.scenario_hash(a)


def test_agent_hash_follows_the_policy_files_and_the_overrides(tmp_path):
    pytest.importorskip("maglev_gym.agents")
    folder = tmp_path / "ppo"
    shutil.copytree(policy_dir() / "ppo", folder)
    h = entries.agent_hash(AgentSpec(str(folder)))
    assert h == entries.agent_hash(AgentSpec(str(policy_dir() / "ppo")))  # the bytes, not the path
    (folder / "__pycache__").mkdir()
    (folder / "__pycache__" / "x.pyc").write_bytes(b"cache")  # caches are left out
    assert entries.agent_hash(AgentSpec(str(folder))) == h
    (folder / "run.json").write_text("{}")  # every file of the folder counts
    h_run = entries.agent_hash(AgentSpec(str(folder)))
    assert h_run != h
    norm = folder / "obs_normalization.json"
    norm.write_text(norm.read_text().replace("1", "2", 1))
    assert entries.agent_hash(AgentSpec(str(folder))) not in (h, h_run)
    assert entries.agent_hash(AgentSpec("pid")) != entries.agent_hash(AgentSpec("pid", {"kp_a_m": 1.0}))
    assert entries.agent_hash(AgentSpec("pid")) != entries.agent_hash(AgentSpec("mpc"))


def test_leaderboard_stores_valid_entries_and_reuses_them(tmp_path, cli):
    out = tmp_path / "board"
    r = run_board(cli, out)
    assert "entry pid: re-run (missing)" in r.stdout
    path = out / "entries" / "pid.json"
    entry = entries.load_entry(path)  # validates
    board = json.loads((out / "leaderboard.json").read_text())
    assert entry["rows"]["main"] == board["rows"] and len(board["rows"]) == 4
    assert entry["label"] == "pid" and entry["agent"]["kind"] == "name"
    assert entry["information"] == "none" and entry["env_version"] == entries.env_version()
    assert entry["suite"]["seeds"] == [0, 1] and entry["suite"]["steps"]["paper-steady"] == 60
    assert set(entry["traces"]) == {"paper-steady"}  # the paper scenarios of the suite only
    trace = entry["traces"]["paper-steady"]
    assert trace["seed"] == 0 and len(trace["gap_mm"]) == len(trace["time_s"]) == 4  # 0..60 ms / 20
    assert trace["gap_mm"][0] == pytest.approx(10.0)
    assert not list((out / "entries").glob(".*"))  # atomic writes leave no temporary files

    before = path.read_bytes()
    r = run_board(cli, out)
    assert "reused (created" in r.stdout and path.read_bytes() == before
    assert "`pid`: reused" in (out / "leaderboard.md").read_text()
    assert json.loads((out / "leaderboard.json").read_text())["entries"] == board["entries"]

    assert "re-run (--rerun)" in run_board(cli, out, "--rerun").stdout
    longer = (*QUICK[:-6], "--steps", "70", *QUICK[-6:])
    r = cli("leaderboard", "--out", str(out), *longer)
    assert "re-run (scenarios changed)" in r.stdout, r.stdout
    r = cli("leaderboard", "--out", str(out), *longer, "--seeds", "0-2")
    assert "re-run (suite changed)" in r.stdout, r.stdout


def test_an_empty_output_folder_reuses_the_installed_packages_entries(tmp_path, cli, monkeypatch):
    """The committed entries (``shipped_entries_dir``: ``maglev_gym/_entries`` in a wheel) stand in
    for an output folder that has none, and are stored with the run's outputs."""
    from maglev_gym.leaderboard import suite

    shipped = tmp_path / "shipped"
    run_board(cli, shipped)
    monkeypatch.setattr(suite, "shipped_entries_dir", lambda: shipped / "entries")
    out = tmp_path / "empty"
    r = run_board(cli, out)
    assert "entry pid: reused from the installed package (created" in r.stdout, r.stdout
    assert (out / "entries" / "pid.json").read_bytes() == (shipped / "entries" / "pid.json").read_bytes()
    longer = (*QUICK[:-6], "--steps", "70", *QUICK[-6:])  # another suite: the shipped entry is stale
    assert "entry pid: re-run (missing)" in cli("leaderboard", "--out", str(tmp_path / "other"),
                                                *longer).stdout


def test_a_changed_agent_or_env_version_is_re_run(tmp_path, cli, monkeypatch):
    out = tmp_path / "board"
    run_board(cli, out)
    path = out / "entries" / "pid.json"
    entry = json.loads(path.read_text())
    entry["agent"]["hash"] = "sha256:" + "0" * 64
    path.write_text(json.dumps(entry))
    assert "re-run (agent changed)" in run_board(cli, out).stdout
    monkeypatch.setattr(entries, "ENV_VERSION", entries.ENV_VERSION + 1)
    assert "re-run (env version changed" in run_board(cli, out).stdout
    assert entries.load_entry(path)["env_version"]["env"] == entries.ENV_VERSION


def test_a_malformed_stored_entry_is_re_run_not_trusted(tmp_path, cli):
    out = tmp_path / "board"
    run_board(cli, out)
    path = out / "entries" / "pid.json"
    path.write_text("{not json")
    assert "re-run (missing)" in run_board(cli, out).stdout
    entries.load_entry(path)


@pytest.fixture(scope="module")
def genuine(tmp_path_factory):
    from maglev_gym.cli.main import main

    out = tmp_path_factory.mktemp("board")
    assert main(["leaderboard", "--out", str(out), *QUICK]) == 0
    return json.loads((out / "entries" / "pid.json").read_text())


@pytest.mark.parametrize("doctor, field", [
    (lambda e: e.pop("commit"), "commit"),
    (lambda e: e.update(schema_version=2), "schema_version"),
    (lambda e: e["agent"].update(hash="md5:1"), "agent.hash"),
    (lambda e: e["rows"]["main"][1].pop("seed"), "rows.main[1]"),
    (lambda e: e["rows"]["main"][0].update(failed="no"), "rows.main[0].failed"),
    (lambda e: e["rows"]["main"].pop(), "rows.main"),
    (lambda e: e["rows"]["main"][0].pop("rms_gap_error_mm"), "rows.main[0]"),
    (lambda e: e["rows"]["main"][0].update(agent="other"), "rows.main[0].agent"),
    (lambda e: e["suite"].update(seeds=[0, 3]), "suite"),
    (lambda e: e["scenario_hashes"].pop("paper-steady"), "scenario_hashes"),
    (lambda e: e.update(extra=1), "(top level)"),
])
def test_malformed_entries_are_refused_naming_the_field(genuine, doctor, field):
    entry = json.loads(json.dumps(genuine))
    entries.check_entry(entry, "x.json")
    doctor(entry)
    with pytest.raises(entries.EntryError) as err:
        entries.check_entry(entry, "x.json")
    message = str(err.value)
    assert "\n" not in message and message.startswith("x.json: ") and field in message, message


def test_a_registered_agent_hashes_the_agent_modules_it_imports():
    from maglev_gym.leaderboard.entries import agents_module_files

    names = {p.name for p in agents_module_files("maglev_gym.agents.mpc_dob")}
    # the module, what it imports (transitively) and the package's __init__; not other agents
    assert {"mpc_dob.py", "mpc.py", "observer.py", "qp.py", "prediction.py", "base.py"} <= names
    assert not names & {"pid.py", "lqr.py", "sb3_policy.py", "runner.py", "__init__.py",
                        "registry.py"}
    assert "mpc_dob.py" not in {p.name for p in agents_module_files("maglev_gym.agents.pid")}


def test_a_registered_agent_hash_follows_its_imported_modules(tmp_path, monkeypatch):
    import shutil

    import maglev_gym.agents as package
    from maglev_gym.leaderboard import entries

    folder = Path(package.__file__).resolve().parent
    copy = tmp_path / "agents"
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(entries, "_agents_folder", lambda: copy)
    h = entries.agent_hash(AgentSpec("pid"))
    (copy / "mpc.py").write_text((copy / "mpc.py").read_text() + "\n# edited\n")
    (copy / "brand_new_agent.py").write_text("X = 1\n")
    assert entries.agent_hash(AgentSpec("pid")) == h  # other agents' files do not count
    (copy / "base.py").write_text((copy / "base.py").read_text() + "\n# edited\n")
    assert entries.agent_hash(AgentSpec("pid")) != h  # a module pid imports does
