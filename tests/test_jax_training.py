"""``maglev-bench train --trainer jax``: the jitted PPO loop, vmapped seeds, export, resume, CLI."""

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
    np.testing.assert_allclose(policy.policy_actions(obs), jax_actions, atol=2e-6)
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
    r = _cli("train", "--trainer", "jax", "--config", str(config), "--seeds", "2", "--out",
             str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.splitlines()[0])
    assert "updates 2: validation 0: " in r.stderr  # printed as measured
    assert summary["seeds"] == [0, 1] and set(summary["best"]) == {"0", "1"}
    for s in (0, 1):
        assert (out / f"seed-{s}" / "policy.npz").is_file()
    r = _cli("train", "--trainer", "jax", "--config", str(config), "--out", str(out))
    assert r.returncode == 2 and "exists: give --resume" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = _cli("train", "--config", str(config), "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "add --trainer jax" in r.stderr
    r = _cli("train", "--algo", "ppo", "--seeds", "2", "--out", str(tmp_path / "y"))
    assert r.returncode == 2 and "--trainer jax" in r.stderr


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
    config = load_any_train_config(config_dir() / "train" / f"{name}.yaml")
    recipe = dataclasses.asdict(config)
    # validation_backend came after the ppo-jax-fd export; it cannot change it: the recipe
    # validates once, after its last chunk, so the export is the last chunk's policy on either
    assert -(-config.n_updates // config.updates_per_chunk) <= config.eval_every_chunks
    assert recipe["validation_backend"] == "jax"
    for later in ("validation_backend", "return_window_steps"):  # (a log's window: no effect)
        if later not in record["config"]:
            recipe.pop(later)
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


STEP = {"magnitude_n": [1500.0, 6500.0], "time_s": [0.02, 0.1]}
PARITY = {**TINY, "n_eval_episodes": 3, "eval_max_episode_steps": 400, "validation": [
    {"plant": "linear", "load": "harmonic", "initial_gap_offset_m": 0.0,
     "load_kwargs": {"amplitude_n": [500.0, 2500.0], "frequency_hz": [0.3, 8.0], "phase_rad": [0.0, 6.283]}},
    {"plant": "nonlinear", "load": "step", "load_kwargs": STEP, "initial_gap_offset_m": [-0.0004, 0.0004],
     "sensor": {"gap_noise_std_m": 1.5e-5, "delay_steps": 2},
     "mismatch": {"mass_factor": [0.87, 1.13], "load_share": [0.85, 1.15]}},
    {"plant": "nonlinear", "load": "step", "load_kwargs": STEP, "initial_gap_offset_m": 0.0,
     "actuator": "voltage_loop", "current_loop_bandwidth_hz": 150.0},
    {"plant": "nonlinear", "load": "step", "load_kwargs": STEP, "initial_gap_offset_m": 0.0,
     "track": {"spectrum": "german-low", "speed_m_s": 69.44, "amplitude_scale": 0.3, "n_components": 20}}]}
"""Validation envs of every structural kind of the recipes' (a noisy delayed sensor, mismatch, the
voltage loop, a guideway), short episodes. The sensor has no quantization here: a reading on a
level's edge may round to the other level under another order of operations (a 1e-7 mm effect)."""


def _committed_actor(shift: float = 0.0):
    """The committed ppo-jax policy's actor and statistics (its output bias shifted by ``shift``)."""
    from maglev_gym.common.paths import policy_dir

    folder = policy_dir() / "ppo-jax"
    with np.load(folder / "policy.npz", allow_pickle=False) as w:
        names = ["mlp_extractor.policy_net.0", "mlp_extractor.policy_net.2", "action_net"]
        actor = [(w[n + ".weight"].T.copy(), w[n + ".bias"].copy()) for n in names]
    actor[-1] = (actor[-1][0], (actor[-1][1] + shift).astype(np.float32))
    norm = json.loads((folder / "obs_normalization.json").read_text())
    return actor, np.asarray(norm["mean"], np.float32), np.asarray(norm["var"], np.float32)


def test_jax_validation_equals_the_numpy_one_on_the_same_episodes(tmp_path):
    """Fed the numpy validation's own draws, the JAX validation gives every episode's peak and
    reward of the numpy validation (each seed's exported policy through the sb3 agent), for two
    policies scored together as two seeds, to rounding (1e-5: an action on the edge of two
    float32 values may round to the other one under another order of the actor's sums, and
    the loop carries it on); its own draws are fixed, one per episode."""
    from maglev_gym.envs.options import EnvOptions
    from maglev_gym.training.jax_ppo import RunningStats
    from maglev_gym.training.jax_train import export_policy
    from maglev_gym.training.jax_validation import JaxValidation, numpy_draws, summarize
    from maglev_gym.training.validation import (
        make_validation_env,
        policy_folder_act,
        run_episodes,
        validation_envs,
        validation_score,
    )

    config = JaxTrainConfig(**PARITY)
    policies = [_committed_actor(0.0), _committed_actor(0.05)]
    actor = [tuple(np.stack([p[0][i][j] for p in policies]) for j in range(2)) for i in range(3)]
    mean, var = (np.stack([p[k] for p in policies]) for k in (1, 2))
    validation = JaxValidation(config)
    # the envs of validation.validation_envs, which the no-leaderboard-scenario test checks
    assert [env.options for env, _ in validation.groups] == [
        EnvOptions.from_kwargs(o) for o in validation_envs(config)]
    assert [env.max_episode_steps for env, _ in validation.groups] == [400] * 4
    program = validation.compile_program(actor, mean, var, validation.inputs())
    fed = program(actor, mean, var, numpy_draws(validation))
    env = make_validation_env(config)
    for k, (layers, m, v) in enumerate(policies):
        export_policy(tmp_path / f"p{k}", {"actor": layers}, RunningStats(m, v, 1.0), config, {})
        act = policy_folder_act(tmp_path / f"p{k}", config)
        ref = run_episodes(act, env, config.eval_seed)
        assert 0.05 < ref["peak_mm"].max() < 5.0 and not ref["failed"].any()  # a working policy
        np.testing.assert_allclose(np.asarray(fed["peak_mm"][k]), ref["peak_mm"], rtol=1e-5)
        np.testing.assert_allclose(np.asarray(fed["reward_per_step"][k]), ref["reward_per_step"],
                                   rtol=1e-5)
        score = validation_score(act, config, env)
        got = summarize(fed, len(validation.groups))[k]
        assert got["failures"] == score["failures"] == 0
        np.testing.assert_allclose([got["score"], *got["per_env"]],
                                   [score["score"], *score["per_env"]], rtol=1e-5)
    env.close()
    own = program(actor, mean, var, validation.inputs())
    again = program(actor, mean, var, validation.inputs())
    np.testing.assert_array_equal(np.asarray(own["peak_mm"]), np.asarray(again["peak_mm"]))
    for draws, _ in validation.inputs():  # every episode its own draw
        assert any(len(np.unique(np.asarray(x))) == config.n_eval_episodes
                   for x in jax.tree_util.tree_leaves(draws["load_params"]))
    # jax.random's episodes, not numpy's
    assert np.abs(np.asarray(own["peak_mm"][0]) - np.asarray(fed["peak_mm"][0])).max() > 1e-3


def test_numpy_validation_backend_trains_and_scores_as_the_jax_one(tmp_path):
    """The same run with either validation backend: the same training (same checkpoint), each
    exported candidate scored by its backend, and the numpy backend's score is the JAX
    validation's on the numpy draws; a bad backend is one line."""
    from maglev_gym.agents.npz_policy import read_npz
    from maglev_gym.common.config import ConfigError
    from maglev_gym.training.jax_train import CHECKPOINT, MAX_LEAVES, train_jax
    from maglev_gym.training.jax_validation import JaxValidation, numpy_draws, summarize

    runs = {b: train_jax(tiny(validation_backend=b), tmp_path / b, progress=False)
            for b in ("jax", "numpy")}
    a, b = (read_npz(tmp_path / n / CHECKPOINT, "checkpoint", max_members=MAX_LEAVES)
            for n in ("jax", "numpy"))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert runs["jax"]["validation_backend"] == "jax" and runs["numpy"]["validation_backend"] == "numpy"
    assert runs["numpy"]["validation_compile_s_this_call"] is None  # (jax: 0 once compiled in-process)
    last = json.loads((tmp_path / "numpy" / "progress.json").read_text())[-1]
    validation = JaxValidation(tiny())
    actor, mean, var = _folder_actor(tmp_path / "numpy" / "last")
    program = validation.compile_program(actor, mean, var, validation.inputs())
    got = summarize(program(actor, mean, var, numpy_draws(validation)), len(validation.groups))[0]
    np.testing.assert_allclose(got["score"], last["validation"][0], rtol=1e-5)
    bad = tmp_path / "bad.yaml"
    bad.write_text(json.dumps({**TINY, "validation_backend": "torch"}))
    with pytest.raises(ConfigError, match="validation_backend.*'jax', 'numpy'"):
        load_any_train_config(bad)


def _folder_actor(folder):
    """An exported folder's actor and statistics, stacked as one seed."""
    with np.load(folder / "policy.npz", allow_pickle=False) as w:
        names = sorted({k.rsplit(".", 1)[0] for k in w.files}, key=lambda n: (n == "action_net", n))
        actor = [(w[n + ".weight"].T[None].copy(), w[n + ".bias"][None].copy()) for n in names]
    norm = json.loads((folder / "obs_normalization.json").read_text())
    return actor, np.asarray(norm["mean"], np.float32)[None], np.asarray(norm["var"], np.float32)[None]


def test_the_speed_script_trains_one_and_k_seeds_and_times_both_loops(tmp_path):
    """``python -m maglev_gym.speed.jax_training`` on a tiny recipe: the 1-seed and the
    "K seeds" run (K = 1 here: the K-seed trainer has its own CLI test above) in fresh
    processes, the throughput against the SB3 recipe (its repetition in a fresh process),
    every output written; a bad count is one line."""
    import yaml

    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump({**TINY, "n_timesteps": 2 * 16 * 16}))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "maglev_gym.speed.jax_training", "--config", str(config),
           "--seeds", "1", "--repeats", "1", "--out", str(out), "--keep", str(tmp_path / "runs")]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    result = json.loads((out / "jax_speed.json").read_text())
    one, two = result["runs"]["1 seed"], result["runs"]["1 seeds"]
    assert one["seeds"] == two["seeds"] == 1 and two["seed_list"] == [0]
    assert one["timesteps_per_seed"] == two["timesteps_per_seed"] == 2 * 16 * 16
    assert result["many_over_one_wall"] == pytest.approx(two["train_wall_s"] / one["train_wall_s"])
    t = result["throughput"]
    assert t["jax_steps_per_s"] > 0 and t["sb3_steps_per_s"] > 0
    assert t["ratio"] == pytest.approx(t["jax_steps_per_s"] / t["sb3_steps_per_s"])
    assert (out / "jax_speed.png").read_bytes()[:4] == b"\x89PNG"
    assert "| 1 seeds | 1 |" in (out / "jax_speed.md").read_text()
    assert (out / "jax_speed" / "run.json").is_file()
    assert (tmp_path / "runs" / "many" / "policy.npz").is_file()
    r = subprocess.run([*cmd[:2], "maglev_gym.speed.jax_training", "--render",
                        str(out / "jax_speed.json"), "--out", str(tmp_path / "again")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and (tmp_path / "again" / "jax_speed.md").read_text() == \
        (out / "jax_speed.md").read_text()
    r = subprocess.run([*cmd[:6], "0"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--seeds must be in [1, 1024]" in r.stderr


def test_validation_score_command_takes_a_jax_recipe(tmp_path):
    """``maglev-bench validation-score`` scores an exported policy on a ``backend:
    jax`` recipe's validation envs, as it does on an SB3 recipe's (numpy validation)."""

    from maglev_gym.common.paths import policy_dir
    from maglev_gym.training.validation import policy_folder_act, validation_score

    cfg = tmp_path / "jax.yaml"
    cfg.write_text(json.dumps(PARITY))  # (JSON is YAML, without the anchors safe_dump writes)
    folder = str(policy_dir() / "ppo-jax")
    res = subprocess.run([sys.executable, "-m", "maglev_gym.cli.main", "validation-score", "--config",
                          str(cfg), "--policy", folder, "--episodes", "2"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)[folder]
    config = dataclasses.replace(load_any_train_config(cfg), n_eval_episodes=2)
    expected = validation_score(policy_folder_act(folder, config), config)
    assert len(out["per_env"]) == len(PARITY["validation"])
    assert out["failures"] == expected["failures"]
    assert out["per_env"] == pytest.approx(expected["per_env"], rel=1e-12)
    assert out["score"] == pytest.approx(np.mean(out["per_env"]), rel=1e-12)
