"""``maglev-bench train --backend jax``: the jitted PPO loop, vmapped seeds, export, resume, CLI."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("jax")
pytest.importorskip("optax")

import jax  # noqa: E402

from maglev_gym.training.jax_config import JaxTrainConfig, load_any_train_config  # noqa: E402

TINY = {
    "backend": "jax", "n_timesteps": 4 * 16 * 16, "n_envs": 16, "n_steps": 16,
    "n_minibatches": 2, "n_epochs": 2, "updates_per_chunk": 2, "learning_rate": 1e-3,
    "env_kwargs": {"plant": "linear", "load": "step", "observe_integral": True},
    "max_episode_steps": 300,
    "validation": [{"plant": "linear", "load": "step", "initial_gap_offset_m": 0.0,
                    "load_kwargs": {"magnitude_n": [1500.0, 3000.0], "time_s": [0.05, 0.1]}}],
    "eval_max_episode_steps": 100, "n_eval_episodes": 1,
}


def tiny(**changes) -> JaxTrainConfig:
    return JaxTrainConfig(**{**TINY, **changes})


@pytest.fixture(scope="module")
def programs():
    from maglev_gym.training.jax_train import programs as make

    return make(tiny())


def _params(states):
    return np.concatenate([np.ravel(x) for x in jax.tree_util.tree_leaves(states.params)])


def seed_slice(states, i):
    from maglev_gym.training.jax_ppo import seed_slice as take

    return take(states, i)


def test_loop_runs_and_the_value_loss_falls(programs):
    """30 updates of the jitted loop: finite metrics, the critic's loss falls by half or more
    from its first update (it starts at zero output against returns of size 1/(1-gamma))."""
    envs, init, step = programs
    states = init([0])
    losses = []
    with envs.scope():
        for _ in range(15):
            states, metrics = step(states)
            losses.extend(np.asarray(metrics["value_loss"])[0].tolist())
    assert np.all(np.isfinite(losses)) and int(states.update[0]) == 30
    assert np.mean(losses[-5:]) < 0.5 * losses[0]


def test_vmapped_seeds_equal_each_seed_alone(programs):
    """Seeds 3 and 4 trained together (vmap) give seed 4 what it gets alone (the batched
    matrix products may round differently: 1e-5), and seed 3 something else."""
    envs, init, step = programs
    with envs.scope():
        both, _ = step(init([3, 4]))
        alone, _ = step(init([4]))
    np.testing.assert_allclose(_params(seed_slice(both, 1)), _params(alone), rtol=1e-5, atol=1e-6)
    assert np.abs(_params(seed_slice(both, 0)) - _params(alone)).max() > 1e-3
    assert int(both.update[1]) == int(alone.update[0]) == 2


def test_export_runs_as_the_jax_policy(programs, tmp_path):
    """The exported folder, run by the sb3 agent's numpy actor, gives the JAX policy's
    deterministic actions (float32 rounding apart)."""
    import gymnasium as gym

    from maglev_gym import ENV_ID
    from maglev_gym.agents.sb3_policy import SB3Policy, SB3PolicySettings
    from maglev_gym.training.jax_ppo import deterministic_actions, seed_slice, to_numpy
    from maglev_gym.training.jax_train import export_policy

    envs, init, step = programs
    with envs.scope():
        states, _ = step(init([0]))
    s = to_numpy(seed_slice(states, 0))
    export_policy(tmp_path / "p", s.params, s.stats, tiny(), {"note": "test"})
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == [
        "obs_normalization.json", "policy.json", "policy.npz", "training.json"]
    env = gym.make(ENV_ID, plant="linear", observe_integral=True)
    policy = SB3Policy(env, SB3PolicySettings(path=str(tmp_path / "p")))
    obs = np.random.default_rng(0).normal(0.0, 2.0, (200, 3)).astype(np.float32)
    jax_actions = np.asarray(deterministic_actions(s.params, s.stats, obs, tiny()))
    np.testing.assert_allclose(policy.act_batch(obs), jax_actions, atol=2e-6)
    assert np.std(jax_actions) > 1e-4  # not a constant policy
    from maglev_gym.evaluation.agent_spec import AgentSpec

    spec = AgentSpec(str(tmp_path / "p"))
    assert spec.kind == "sb3" and spec.label == "p"
    agent = spec.build(env)
    o, info = env.reset(seed=1)
    assert agent.act(o, info).shape == (1,)
    env.close()


def test_resume_continues_bit_for_bit(programs, tmp_path):
    from maglev_gym.agents.npz_policy import read_npz
    from maglev_gym.training.jax_train import CHECKPOINT, MAX_LEAVES, train_jax

    config = tiny()
    train_jax(config, tmp_path / "whole", progress=False)
    cut = train_jax(config, tmp_path / "cut", progress=False, stop_after_chunks=1)
    assert not cut["complete"] and cut["chunks"] == 1
    resumed = train_jax(config, tmp_path / "cut", resume=True, progress=False)
    assert resumed["complete"] and resumed["chunks"] == 2
    a, b = (read_npz(tmp_path / n / CHECKPOINT, "checkpoint", max_members=MAX_LEAVES)
            for n in ("whole", "cut"))
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    history = json.loads((tmp_path / "cut" / "progress.json").read_text())
    assert [row["chunk"] for row in history] == [1, 2] and "validation" in history[-1]
    for n in ("whole", "cut"):  # the exported policy: the best on the validation env
        assert (tmp_path / n / "policy.npz").is_file() and (tmp_path / n / "last" / "policy.json").is_file()


def test_run_folder_refused_unless_resume_or_force(tmp_path):
    from maglev_gym.common.errors import UserInputError
    from maglev_gym.training.jax_train import prepare_folder

    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "run.json").write_text("{}")
    with pytest.raises(UserInputError, match="exists: give --resume"):
        prepare_folder(tmp_path / "run", resume=False, force=False)
    with pytest.raises(UserInputError, match="holds no checkpoint"):
        prepare_folder(tmp_path / "run", resume=True, force=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(UserInputError, match="not a run folder"):
        prepare_folder(tmp_path / "other", resume=False, force=True)
    assert (tmp_path / "other" / "notes.txt").is_file()
    prepare_folder(tmp_path / "run", resume=False, force=True)
    assert not (tmp_path / "run").exists()


def _cli(*args: str):
    return subprocess.run([sys.executable, "-m", "maglev_gym.cli", *args], capture_output=True,
                          text=True, timeout=600)


def test_cli_trains_two_seeds_and_refuses_an_existing_folder(tmp_path):
    import yaml

    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump({**TINY, "n_timesteps": 2 * 16 * 16}))
    out = tmp_path / "run"
    r = _cli("train", "--backend", "jax", "--config", str(config), "--seeds", "2", "--out",
             str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.splitlines()[0])
    assert "updates 2: validation 0: " in r.stderr  # printed as measured
    assert summary["seeds"] == [0, 1] and set(summary["best"]) == {"0", "1"}
    for s in (0, 1):
        assert (out / f"seed-{s}" / "policy.npz").is_file()
    r = _cli("train", "--backend", "jax", "--config", str(config), "--out", str(out))
    assert r.returncode == 2 and "exists: give --resume" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = _cli("train", "--config", str(config), "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "add --backend jax" in r.stderr
    r = _cli("train", "--algo", "ppo", "--seeds", "2", "--out", str(tmp_path / "y"))
    assert r.returncode == 2 and "--backend jax" in r.stderr


def test_jax_configs_load_and_bad_fields_are_one_line(tmp_path):
    from maglev_gym.common.config import ConfigError
    from maglev_gym.common.paths import config_dir

    names = ["ppo-jax.yaml", "ppo-jax-fd.yaml"]
    for name in names:
        config = load_any_train_config(config_dir() / "train" / name)
        assert isinstance(config, JaxTrainConfig) and config.validation
    bad = tmp_path / "bad.yaml"
    bad.write_text(json.dumps({**TINY, "n_minibatches": 3}))
    with pytest.raises(ConfigError, match="must divide"):
        load_any_train_config(bad)
    bad.write_text(json.dumps({**TINY, "env_kwargs": {"plant": "warp"}}))
    with pytest.raises(ConfigError, match="env_variants"):
        load_any_train_config(bad)
    assert dataclasses.asdict(tiny())["backend"] == "jax"


@pytest.mark.parametrize("name", ["ppo-jax", "ppo-jax-fd"])
def test_committed_jax_policy_comes_from_its_recipe(name):
    """results/policies/NAME/training.json holds the resolved config of configs/train/NAME.yaml
    (seed 0), and the folder runs as an agent."""
    from maglev_gym.common.paths import config_dir, policy_dir

    folder = policy_dir() / name
    record = json.loads((folder / "training.json").read_text())
    recipe = dataclasses.asdict(load_any_train_config(config_dir() / "train" / f"{name}.yaml"))
    assert record["seed"] == 0 and record["config"] == json.loads(json.dumps(recipe))
    import gymnasium as gym

    from maglev_gym import ENV_ID
    from maglev_gym.evaluation.agent_spec import AgentSpec

    spec = AgentSpec(name)  # a committed policy by name
    assert spec.kind == "sb3"
    env = gym.make(ENV_ID, observe_integral=True)
    agent = spec.build(env)
    assert agent.information == ("measured" if name.endswith("-fd") else "none")
    env.close()
