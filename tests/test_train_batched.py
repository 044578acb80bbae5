"""Training on the batched env: a tiny run through the CLI (validation log, best model,
policy), the action-rate term against its closed form, the speed and curves commands."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from maglev_gym.common.config import ConfigError  # noqa: E402
from maglev_gym.training.pipeline import load_train_config  # noqa: E402

TINY = {
    "algo": "ppo", "vec_env": "batched", "n_timesteps": 2048, "n_envs": 8,
    "hyperparams": {"n_steps": 64, "batch_size": 256, "n_epochs": 1},
    "policy_kwargs": {"net_arch": [8, 8], "activation_fn": "tanh"},
    "env_kwargs": {"load": "mixed", "observe_integral": True},
    "env_variants": [{"plant": "linear"}, {"plant": "nonlinear", "actuator": "voltage_loop"}],
    "variant_weights": [3.0, 1.0],
    "validation": [{"plant": "nonlinear", "load": "step", "initial_gap_offset_m": 0.0},
                   {"plant": "linear", "load": "steady"}],
    "max_episode_steps": 200, "eval_max_episode_steps": 100, "eval_freq": 1024,
    "n_eval_episodes": 2, "checkpoint_freq": 1024, "action_rate_weight": 0.1, "seed": 1,
}


def _run(*args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def batched_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("batched")
    cfg = tmp / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    out = tmp / "run"
    res = _run("-m", "maglev_gym.cli.main", "train", "--algo", "ppo", "--config", str(cfg),
               "--out", str(out), "--no-progress")
    assert res.returncode == 0, res.stderr
    return out, cfg


def test_batched_training_logs_validation_and_exports(batched_run):
    out, _ = batched_run
    log = json.loads((out / "eval" / "validation.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in log] == [1024, 2048]
    for e in log:
        assert len(e["per_env"]) == 2 and 0.0 <= e["score"] <= 10.0
        assert e["score"] == pytest.approx(np.mean(e["per_env"]))  # 2 episodes per env
    record = json.loads((out / "training.json").read_text())
    assert record["best_validation_score"] == min(e["score"] for e in log)
    assert record["config"]["vec_env"] == "batched" and record["timesteps"] == 2048
    assert (out / "best" / "best_model.zip").is_file() and (out / "policy.json").is_file()


def test_validation_score_of_the_best_model_is_reproduced(batched_run):
    """Re-scoring best/ (model + its normalization) gives the best logged score: the score is
    deterministic and belongs to the saved model."""
    from stable_baselines3 import PPO

    from maglev_gym.training.validation import normalized_policy, validation_score

    out, cfg = batched_run
    config = load_train_config(cfg)
    model = PPO.load(str(out / "best" / "best_model.zip"), device="cpu")
    norm = json.loads((out / "best" / "obs_normalization.json").read_text())
    log = json.loads((out / "eval" / "validation.json").read_text())["evaluations"]
    best = min(log, key=lambda e: e["score"])
    result = validation_score(normalized_policy(model, norm), config)
    assert result["score"] == pytest.approx(best["score"], abs=1e-9)
    assert result["failures"] == best["failures"]


def test_action_rate_penalty_closed_form():
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    import maglev_gym
    from maglev_gym.training.shaping import ActionRatePenalty

    make = lambda: gym.make(maglev_gym.ENV_ID, plant="linear")  # noqa: E731
    plain, shaped = DummyVecEnv([make, make]), ActionRatePenalty(DummyVecEnv([make, make]), 0.5)
    plain.seed(0)
    shaped.seed(0)
    plain.reset()
    shaped.reset()
    prev = np.zeros((2, 1))
    for a in ([[0.2], [-0.1]], [[0.5], [-0.1]], [[2.0], [0.3]]):
        a = np.array(a, dtype=np.float32)
        _, r0, *_ = plain.step(a)
        _, r1, *_ = shaped.step(a)
        clipped = np.clip(a, -1, 1)
        np.testing.assert_allclose(r0 - r1, 0.5 * ((clipped - prev) ** 2).sum(1), rtol=1e-6)
        prev = clipped


@pytest.mark.parametrize("change, match", [
    ({"vec_env": "subproc"}, "field 'vec_env'"),
    ({"variant_weights": [1.0]}, "field 'variant_weights'"),
    ({"action_rate_weight": -1.0}, "field 'action_rate_weight'"),
    ({"max_cpu_s": 0}, "field 'max_cpu_s'"),
    ({"validation": [{"observe_disturbance": True}]}, "field 'validation'"),
    ({"validation": [{"plant": "warp"}]}, r"validation\[0\]"),
])
def test_bad_batched_config_is_one_clear_error(tmp_path, change, match):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump({**TINY, **change}))
    with pytest.raises(ConfigError, match=match) as err:
        load_train_config(cfg, "ppo")
    assert "\n" not in str(err.value)


def test_tried_configs_validate():
    from maglev_gym.common.paths import config_dir
    from maglev_gym.training.jax_config import load_any_train_config

    tried = sorted((config_dir() / "train" / "tried").glob("*.yaml"))
    assert tried
    for path in tried:
        assert load_any_train_config(path).n_timesteps >= 1  # SB3's or backend: jax


@pytest.mark.parametrize("name", ["ppo", "ppo-fd", "td3", "sac"])
def test_committed_policy_comes_from_its_committed_recipe(name):
    """results/policies/NAME/training.json holds the resolved config of configs/train/NAME.yaml
    (seed 0), so the recipe in the repo is the one the committed policy was trained with."""
    import dataclasses

    from maglev_gym.common.paths import config_dir, policy_dir

    record = json.loads((policy_dir() / name / "training.json").read_text())
    recipe = dataclasses.asdict(load_train_config(config_dir() / "train" / f"{name}.yaml"))
    assert record["seed"] == 0 and record["config"]["seed"] == 0
    assert json.loads(json.dumps(recipe)) == record["config"]


def test_speed_and_curves_commands(batched_run, tmp_path):
    out, cfg = batched_run
    dummy = tmp_path / "dummy.yaml"
    dummy.write_text(yaml.safe_dump({**TINY, "vec_env": "dummy", "n_envs": 2}))
    res = _run("-m", "maglev_gym.speed.sb3_training", "--config", str(dummy), "--config", str(cfg),
               "--repeats", "1", "--rollouts", "1", "--env-steps", "20", "--no-grid",
               "--out", str(tmp_path / "speed"))
    assert res.returncode == 0, res.stderr
    speed = json.loads((tmp_path / "speed" / "speed.json").read_text())
    assert [r["ratio"] for r in speed["rows"]][0] == 1.0
    assert all(r["ppo_steps_per_s"] > 0 for r in speed["rows"])
    assert (tmp_path / "speed" / "run.json").is_file()
    res = _run("-m", "maglev_gym.cli.main", "curves", "--run", f"ppo={out}",
               "--out", str(tmp_path / "curves"))
    assert res.returncode == 0, res.stderr
    png = (tmp_path / "curves" / "learning_curves.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    res = _run("-m", "maglev_gym.cli.main", "curves", "--run", "bad", "--out",
               str(tmp_path / "c2"))
    assert res.returncode == 2 and "NAME=VALUE" in res.stderr and "Traceback" not in res.stderr
    assert res.stderr.startswith("maglev-bench curves: error:")


def test_act_batch_equals_act_at_a_reset():
    """The batched actor of an exported policy gives the per-step agent's action (the agent's
    own integral is 0 at a reset, as the env's)."""
    import gymnasium as gym

    import maglev_gym
    from maglev_gym.agents.sb3_policy import SB3Policy, SB3PolicySettings
    from maglev_gym.common.paths import policy_dir

    folder = policy_dir() / "ppo-fd"
    env = gym.make(maglev_gym.ENV_ID, observe_disturbance=True, observe_integral=True,
                   load="step", load_kwargs={"magnitude_n": 3000.0, "time_s": 0.0})
    obs, infos = [], []
    for seed in range(4):
        o, info = env.reset(seed=seed, options={"gap_m": 0.0098 + 0.0001 * seed})
        obs.append(o)
        infos.append(info)
    policy = SB3Policy(env, SB3PolicySettings(path=str(folder)))
    batch = policy.policy_actions(np.stack(obs))
    for j, o in enumerate(obs):
        policy.reset()
        np.testing.assert_allclose(batch[j], policy.act(o, infos[j]), rtol=1e-6, atol=1e-7)


def test_validation_command_scores_a_committed_policy(tmp_path):
    from maglev_gym.common.paths import policy_dir

    cfg = tmp_path / "val.yaml"
    cfg.write_text(yaml.safe_dump({
        **TINY, "env_kwargs": {"load": "mixed", "observe_disturbance": True,
                               "observe_integral": True},
        "validation": [{"plant": "nonlinear", "load": "steady", "initial_gap_offset_m": 0.0}],
        "eval_max_episode_steps": 300}))
    res = _run("-m", "maglev_gym.cli.main", "validation-score", "--config", str(cfg), "--policy",
               str(policy_dir() / "ppo-fd"))
    assert res.returncode == 0, res.stderr
    (score,) = json.loads(res.stdout).values()
    assert score["failures"] == 0 and 0.0 < score["score"] < 1.0  # it levitates: < 1 mm
    res = _run("-m", "maglev_gym.cli.main", "validation-score", "--config", str(cfg), "--policy",
               str(tmp_path / "nothing"))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_validation_command_overrides_episodes_and_seed(tmp_path):
    """--episodes/--eval-seed score what a config with those values scores."""
    from maglev_gym.common.paths import policy_dir

    base = {**TINY, "env_kwargs": {"load": "mixed", "observe_disturbance": True,
                                   "observe_integral": True},
            "validation": [{"plant": "nonlinear", "load": "step", "initial_gap_offset_m": 0.0,
                            "load_kwargs": {"magnitude_n": [1000.0, 6000.0], "time_s": 0.05}}],
            "eval_max_episode_steps": 200, "n_eval_episodes": 1, "eval_seed": 11}
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text(yaml.safe_dump(base))
    b.write_text(yaml.safe_dump({**base, "n_eval_episodes": 3, "eval_seed": 77}))
    policy = str(policy_dir() / "ppo-fd")
    scores = []
    for args in ([str(a), "--episodes", "3", "--eval-seed", "77"], [str(b)], [str(a)]):
        res = _run("-m", "maglev_gym.cli.main", "validation-score", "--config", *args, "--policy", policy)
        assert res.returncode == 0, res.stderr
        (score,) = json.loads(res.stdout).values()
        scores.append(score["score"])
    assert scores[0] == scores[1] != scores[2]  # other episodes (3 step sizes, not 1)
    res = _run("-m", "maglev_gym.cli.main", "validation-score", "--config", str(a), "--policy", policy,
               "--episodes", "0")
    assert res.returncode == 2
    assert "argument --episodes: expected an integer from 1 to 1000, got '0'" in res.stderr


def test_batched_run_resumes_from_its_checkpoint(batched_run, tmp_path):
    import shutil

    out, cfg = batched_run
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    res = _run("-m", "maglev_gym.cli.main", "train", "--algo", "ppo", "--config", str(cfg),
               "--out", str(copy), "--resume", "--timesteps", "3072", "--no-progress")
    assert res.returncode == 0, res.stderr
    record = json.loads((copy / "training.json").read_text())
    assert record["resumed_from"] == 2048 and record["timesteps"] >= 3072
    log = json.loads((copy / "eval" / "validation.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in log][:2] == [1024, 2048] and log[-1]["timesteps"] >= 3072


def test_seed_spread_against_closed_form(tmp_path):
    """``curves spread``: mean and Student-t 95 % half-width over seeds, failures counted per
    part, each group read from the leaderboard folder that holds all its agents."""
    from scipy import stats

    from maglev_gym.common.errors import UserInputError
    from maglev_gym.training.curves import spread

    def board(folder, scores):
        folder.mkdir()
        entries = [{"agent": a, "score": {"mean": m}} for a, (m, _) in scores.items()]
        robust = [{"agent": a, "score": {"mean": r}} for a, (_, r) in scores.items()]
        rows = [{"agent": a, "scenario": "nonlinear-step", "failed": a.endswith("s1")}
                for a in scores]
        rows += [{"agent": a, "scenario": "robust-voltage", "failed": a.endswith("s2")}
                 for a in scores for _ in range(2)]
        (folder / "leaderboard.json").write_text(json.dumps(
            {"entries": entries, "robustness_entries": robust, "rows": rows[:len(scores)],
             "robustness_rows": rows[len(scores):]}))
        return folder

    a = board(tmp_path / "a", {"x": (0.1, 0.2), "x-s1": (0.3, 0.5), "x-s2": (0.2, 0.8)})
    b = board(tmp_path / "b", {"y": (1.0, 2.0), "y-s1": (3.0, 4.0)})
    res = spread([a, b], [("x", "x,x-s1,x-s2"), ("y", "y,y-s1")], tmp_path / "out", ["t"])
    x = res["groups"]["x"]
    assert x["leaderboard"] == str(a) and res["groups"]["y"]["leaderboard"] == str(b)
    for part, values in (("main", [0.1, 0.3, 0.2]), ("robustness", [0.2, 0.5, 0.8])):
        half = stats.t.ppf(0.975, 2) * stats.sem(values)
        assert x[part]["mean"] == pytest.approx(np.mean(values))
        assert x[part]["ci95"] == pytest.approx(half)
    assert x["failures"] == {"x": [0, 0], "x-s1": [1, 0], "x-s2": [2, 2]}
    assert "| x | 3 | 0.200 ± " in (tmp_path / "out" / "seeds.md").read_text()
    with pytest.raises(UserInputError, match=r"--group z: no --leaderboard holds all of"):
        spread([a, b], [("z", "x,y")], tmp_path / "out2", ["t"])
    # two folders with the same agent names (each recipe's seeds named seed-0, seed-1, ...):
    # @DIR picks the folder, without it the first that holds them
    c = board(tmp_path / "c", {"x": (5.0, 6.0), "x-s1": (7.0, 8.0), "x-s2": (9.0, 9.5)})
    res = spread([a, c], [("x", "x,x-s1,x-s2"), ("x-again", f"x,x-s1,x-s2@{c}")],
                 tmp_path / "out3", ["t"])
    assert res["groups"]["x"]["main"]["values"] == [0.1, 0.3, 0.2]
    assert res["groups"]["x-again"]["main"]["values"] == [5.0, 7.0, 9.0]
    with pytest.raises(UserInputError, match=r"--group w: --leaderboard .*b holds all of"):
        spread([a, b], [("w", f"x@{b}")], tmp_path / "out4", ["t"])
