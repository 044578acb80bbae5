"""Loading a saved SB3 policy runs no code from the file: a ``policy.zip`` whose SB3 ``data``
entry carries a crafted pickle loads its weights (``torch.load(weights_only=True)``) without
running the payload, through ``maglev_gym.agents.make``, an ``AgentSpec`` and ``maglev-bench evaluate``."""

import base64
import json
import pickle
import re
import shutil
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("torch")

import maglev_gym  # noqa: E402,F401
from maglev_gym import agents  # noqa: E402
from maglev_gym.common.errors import UserInputError  # noqa: E402
from maglev_gym.common.paths import policy_dir  # noqa: E402
from maglev_gym.evaluation.agent_spec import AgentSpec  # noqa: E402


class _Payload:
    """Unpickling it creates the marker file (``open(marker, "w")``)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return open, (str(self.marker), "w")


@pytest.fixture
def evil(tmp_path):
    """(policy folder whose policy.zip has a booby-trapped ``data`` entry, marker path)."""
    folder, marker = tmp_path / "evil", tmp_path / "pwned"
    shutil.copytree(policy_dir() / "ppo", folder)
    src = folder / "policy.zip"
    with zipfile.ZipFile(src) as z:
        entries = {name: z.read(name) for name in z.namelist()}
    data = json.loads(entries["data"])
    blob = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    for key in ("policy_kwargs", "observation_space", "action_space", "policy_class"):
        data[key] = {":type:": "<class 'dict'>", ":serialized:": blob}
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(folder / "evil.zip", "w") as z:
        for name, raw in entries.items():
            z.writestr(name, raw)
    shutil.copyfile(folder / "evil.zip", src)
    return folder, marker


def test_the_payload_is_real(evil):
    """SB3's own loader runs it (so the tests below would notice if we called it)."""
    sb3 = pytest.importorskip("stable_baselines3")
    folder, marker = evil
    try:
        sb3.PPO.load(str(folder / "evil.zip"), device="cpu")
    except Exception:  # noqa: BLE001 - the payload returns a file, not a space; SB3 then fails
        pass
    assert marker.exists()


@pytest.mark.parametrize("path", ["evil.zip", "policy.zip", "."])
def test_loading_runs_no_payload(evil, path):
    folder, marker = evil
    env = gym.make("MaglevEMS-v0", plant="linear", load="steady")
    target = str(folder / path)
    agent = agents.make("sb3", env, path=target)
    spec_agent = AgentSpec(target).build(env)
    obs, info = env.reset(seed=0)
    a, b = agent.act(obs, info), spec_agent.act(obs, info)
    assert np.isfinite(a).all() and np.array_equal(a, b)
    assert not marker.exists()


@pytest.mark.parametrize("command", ["evaluate", "leaderboard"])
@pytest.mark.parametrize("path", ["evil.zip", "."])
def test_cli_runs_no_payload(evil, cli, tmp_path, command, path):
    folder, marker = evil
    agent = str(folder / path)
    common = ["--seeds", "0", "--steps", "20", "--workers", "1", "--out", str(tmp_path / "out")]
    if command == "evaluate":
        r = cli("evaluate", "--agent", agent, "--scenario", "paper-steady", *common)
    else:
        r = cli("leaderboard", "--only", "--agent", agent, "--scenarios", "paper-steady",
                "--robustness", "", "--curve", "", *common)
    assert r.returncode == 0, r.stderr
    assert not marker.exists()


def test_no_policy_description_refused_in_one_line(evil):
    folder, marker = evil
    (folder / "policy.json").unlink()
    env = gym.make("MaglevEMS-v0", plant="linear", load="steady")
    with pytest.raises(UserInputError, match="policy.json not found"):
        agents.make("sb3", env, path=str(folder / "evil.zip"))
    assert not marker.exists()


@pytest.mark.parametrize("change, needle", [
    ({"net_arch": [32, 64]}, "not 32x3"),
    ({"activation": "gelu"}, "'activation'"),
    ({"algo": "a2c"}, "'algo'"),
])
def test_policy_description_must_fit_the_weights(evil, change, needle):
    folder, _ = evil
    path = folder / "policy.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **change}))
    env = gym.make("MaglevEMS-v0", plant="linear", load="steady")
    with pytest.raises(UserInputError, match=needle):
        agents.make("sb3", env, path=str(folder))


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_not_a_state_dict_refused(tmp_path):
    folder = tmp_path / "p"
    shutil.copytree(policy_dir() / "ppo", folder)
    with zipfile.ZipFile(folder / "policy.zip", "w") as z:
        z.writestr("policy.pth", pickle.dumps({"w": _Payload(tmp_path / "m")}))
    env = gym.make("MaglevEMS-v0", plant="linear", load="steady")
    with pytest.raises(UserInputError, match="cannot read the weights"):
        agents.make("sb3", env, path=str(folder))
    assert not (tmp_path / "m").exists()


@pytest.mark.parametrize("algo, policy_kwargs", [
    ("ppo", {"net_arch": {"pi": [8, 6], "vf": [5]}}),
    ("sac", {"net_arch": [7, 5], "activation_fn": "relu"}),
    ("td3", {"net_arch": [6], "activation_fn": "tanh"}),
])
def test_numpy_actor_matches_sb3_predict(tmp_path, algo, policy_kwargs):
    """The weights-only actor gives SB3's deterministic action for each algorithm's layout."""
    sb3 = pytest.importorskip("stable_baselines3")
    from maglev_gym.training.pipeline import ALGOS, write_policy_description

    names = ["gap_error", "gap_rate", "gap_error_integral"]
    env = gym.make("MaglevEMS-v0", plant="linear", observe_integral=True)
    kwargs = dict(policy_kwargs)
    if "activation_fn" in kwargs:
        import torch

        kwargs["activation_fn"] = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}[
            kwargs["activation_fn"]]
    model = getattr(sb3, ALGOS[algo])("MlpPolicy", env, policy_kwargs=kwargs, device="cpu", seed=0)
    model.save(str(tmp_path / "policy.zip"))
    (tmp_path / "training.json").write_text(json.dumps(
        {"algo": algo, "observation_names": names, "config": {"policy_kwargs": policy_kwargs}}))
    (tmp_path / "obs_normalization.json").write_text(json.dumps({"norm_obs": False}))
    write_policy_description(tmp_path)
    agent, twin = (agents.make("sb3", env, path=str(tmp_path)) for _ in range(2))
    obs, info = env.reset(seed=0)
    for _ in range(5):
        expected, _ = model.predict(twin.features(obs, info), deterministic=True)
        action = agent.act(obs, info)
        np.testing.assert_allclose(action, expected, atol=1e-5)
        obs, _, _, _, info = env.step(action)


NEEDS = "obs_normalization.json: needs finite 'mean'"


@pytest.mark.parametrize("change, needle", [
    ({"mean": [0.0]}, NEEDS),                      # one entry for a four-field observation
    ({"mean": None}, NEEDS),
    ({"var": [1.0, 1.0, float("nan"), 1.0]}, "obs_normalization.json: not valid JSON (NaN is not JSON)"),
    ({"epsilon": "small"}, NEEDS),
    ("drop mean", NEEDS),
])
def test_broken_normalization_refused_in_one_line(tmp_path, change, needle):
    """A mean of the wrong length used to be broadcast silently; a missing one gave KeyError."""
    folder = tmp_path / "policy"
    shutil.copytree(policy_dir() / "ppo-fd", folder)
    path = folder / "obs_normalization.json"
    norm = json.loads(path.read_text())
    if change == "drop mean":
        del norm["mean"]
    else:
        norm.update(change)
    path.write_text(json.dumps(norm))
    with pytest.raises(UserInputError, match=re.escape(needle)):
        agents.make("sb3", gym.make(maglev_gym.ENV_ID, observe_disturbance=True), path=str(folder))
