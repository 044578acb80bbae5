"""maglev-bench train: a tiny training run through the CLI, resume, reload, bad configs."""

import importlib.util
import json
import pickle
import subprocess
import sys
import time
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import maglev_gym  # noqa: E402,F401
from maglev_gym.common.config import ConfigError  # noqa: E402
from maglev_gym.common.paths import config_dir  # noqa: E402
from maglev_gym.training.pipeline import latest_checkpoint, load_train_config  # noqa: E402

TINY = {
    "algo": "ppo", "n_timesteps": 256, "n_envs": 2, "policy": "MlpPolicy",
    "hyperparams": {"n_steps": 64, "batch_size": 64, "n_epochs": 1},
    "policy_kwargs": {"net_arch": [8, 8], "activation_fn": "tanh"},
    "env_kwargs": {"plant": "linear", "load": "mixed", "observe_disturbance": True,
                   "observe_integral": True},
    "max_episode_steps": 100, "eval_max_episode_steps": 50, "eval_freq": 128,
    "n_eval_episodes": 1, "checkpoint_freq": 128, "seed": 3,
}


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "maglev_gym.cli.main", "train", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("train")
    cfg = tmp / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    out = tmp / "run"
    res = _cli("--algo", "ppo", "--config", str(cfg), "--out", str(out), "--no-progress")
    assert res.returncode == 0, res.stderr
    return out, cfg


@pytest.mark.slow
def test_training_run_writes_policy_and_record(run_dir):
    out, _ = run_dir
    for name in ("policy.zip", "obs_normalization.json", "policy.json", "training.json", "run.json",
                 "config.yaml"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("rl_model_*_steps.zip"))
    assert list((out / "tb").iterdir())  # TensorBoard logs
    record = json.loads((out / "training.json").read_text())
    assert record["algo"] == "ppo" and record["seed"] == 3 and record["timesteps"] >= 256
    assert record["env_steps_per_s"] > 0 and record["wall_time_s"] > 0
    assert record["observation_names"] == ["gap_error", "gap_rate", "disturbance",
                                           "gap_error_integral"]
    run = json.loads((out / "run.json").read_text())
    assert run["config"]["n_envs"] == 2 and "train" in run["command"]


@pytest.mark.slow
def test_resume_continues_from_checkpoint(run_dir, tmp_path):
    """A truncated newest checkpoint (a kill while SB3 saved it) is skipped with a warning."""
    out, cfg = run_dir
    newest = max((out / "checkpoints").glob("rl_model_*_steps.zip"), key=lambda p: p.stat().st_mtime)
    damaged = newest.with_name("rl_model_100000_steps.zip")
    damaged.write_bytes(newest.read_bytes()[:1000])
    res = _cli("--algo", "ppo", "--config", str(cfg), "--out", str(out), "--resume",
               "--timesteps", "512", "--no-progress")
    assert res.returncode == 0, res.stderr
    assert f"skipping damaged checkpoint {damaged}" in res.stderr
    record = json.loads((out / "training.json").read_text())
    assert 128 <= record["resumed_from"] < 100_000 and record["timesteps"] >= 512
    assert not list(out.rglob(".tmp-*"))


@pytest.mark.slow
def test_a_training_run_killed_midway_resumes(tmp_path):
    """SIGKILL a real training run once it has written checkpoints (whatever it was doing);
    ``--resume`` continues from the newest intact checkpoint and exports a loadable policy."""
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({**TINY, "n_timesteps": 100_000}))
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "maglev_gym.cli.main", "train", "--algo",
                             "ppo", "--config", str(cfg), "--out", str(out), "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "checkpoints").glob("rl_model_*_steps.zip"))) < 2:
            assert time.monotonic() < deadline and proc.poll() is None, "no checkpoints"
            time.sleep(0.05)
        proc.kill()
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (out / "policy.zip").exists()  # killed before the export
    res = _cli("--algo", "ppo", "--config", str(cfg), "--out", str(out), "--resume",
               "--timesteps", "1024", "--no-progress")
    assert res.returncode == 0, res.stderr
    record = json.loads((out / "training.json").read_text())
    assert record["resumed_from"] >= 128 and record["timesteps"] >= 1024
    env = gym.make(maglev_gym.ENV_ID, **TINY["env_kwargs"])
    from maglev_gym import agents

    agent = agents.make("sb3", env, path=str(out))
    obs, info = env.reset(seed=0)
    assert np.isfinite(agent.act(obs, info)).all()


@pytest.mark.slow
def test_save_reload_gives_same_actions_and_matches_the_model(run_dir):
    from stable_baselines3 import PPO

    from maglev_gym.agents.sb3_policy import SB3Policy, SB3PolicySettings

    out, _ = run_dir
    env = gym.make("MaglevEMS-v0", plant="linear", load="steady")
    a = SB3Policy(env, SB3PolicySettings(path=str(out)))
    b = SB3Policy(env, SB3PolicySettings(path=str(out / "policy.zip")))
    assert a.information == "measured"  # it observes the disturbance force
    model = PPO.load(str(out / "policy.zip"), device="cpu")
    norm = json.loads((out / "obs_normalization.json").read_text())
    obs, info = env.reset(seed=0)
    integral = 0.0
    for _ in range(50):
        act_a, act_b = a.act(obs, info), b.act(obs, info)
        np.testing.assert_array_equal(act_a, act_b)
        # independent reconstruction of the policy input from the env's truth
        x = np.array([(info["gap_m"] - 0.01) / 1e-3, info["velocity_m_s"] / 1e-2,
                      info["disturbance_n"] / 1e3, integral / 1e-3], dtype=np.float32)
        xn = np.clip((x - norm["mean"]) / np.sqrt(np.array(norm["var"]) + norm["epsilon"]), -10, 10)
        expected, _ = model.predict(xn.astype(np.float32), deterministic=True)
        np.testing.assert_allclose(act_a, expected, atol=1e-5)
        e_prev = info["gap_m"] - 0.01
        obs, _, term, _, info = env.step(act_a)
        integral += 0.5 * (e_prev + info["gap_m"] - 0.01) * 1e-3
        if term:
            break


@pytest.mark.parametrize("change,match", [
    ({"n_envs": "four"}, "field 'n_envs'"),
    ({"bogus": 1}, "unknown field"),
    ({"hyperparams": {"n_stepz": 3}}, "unknown ppo hyperparameter"),
    ({"env_kwargs": {"plant": "warp"}}, "unknown plant"),
    ({"n_timesteps": 0}, "n_timesteps"),
    ({"policy": "CnnPolicy"}, "field 'policy': 'CnnPolicy' is not supported; allowed: .'MlpPolicy'."),
    ({"hyperparams": {"batch_size": 1}}, "'hyperparams' or 'policy_kwargs'.*PPO rejects them: "
                                         "`batch_size` must be greater than 1"),
    ({"hyperparams": {"clip_range": "wide"}}, "PPO rejects them: .*schedule"),
    ({"policy_kwargs": {"foo": 1}}, "PPO rejects them: .*unexpected keyword argument 'foo'"),
])
def test_bad_training_config_is_rejected(tmp_path, change, match):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump({**TINY, **change}))
    with pytest.raises(ConfigError, match=match):
        load_train_config(cfg, "ppo")


def test_cli_bad_input_one_line_exit_2(tmp_path):
    res = _cli("--algo", "a2c", "--out", str(tmp_path / "x"))
    assert res.returncode == 2 and "unknown algorithm 'a2c'" in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    bad = tmp_path / "broken.yaml"
    bad.write_text("algo: ppo\nn_envs: [1,\n")
    res = _cli("--algo", "ppo", "--config", str(bad), "--out", str(tmp_path / "y"))
    assert res.returncode == 2 and "malformed YAML" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "y").exists()


@pytest.mark.parametrize("change, extra, needle", [
    ({"policy": "MultiInputPolicy"}, [], "field 'policy'"),
    ({"hyperparams": {"batch_size": 1}}, [], "PPO rejects them"),
    ({}, ["--resume"], "--resume: no intact checkpoint in"),
])
def test_cli_refuses_before_writing_the_run_folder(tmp_path, cli, change, extra, needle):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({**TINY, **change}))
    r = cli("train", "--algo", "ppo", "--config", str(cfg), "--out", str(tmp_path / "run"), *extra)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and needle in r.stderr, r.stderr
    assert not (tmp_path / "run").exists()


def _fake_checkpoint(folder, steps, intact=True):
    """A checkpoint pair as SB3 names it: a zip and a VecNormalize pickle; ``intact`` False cuts
    the zip short, as a kill while saving does."""
    folder.mkdir(parents=True, exist_ok=True)
    zp = folder / f"rl_model_{steps}_steps.zip"
    with zipfile.ZipFile(zp, "w") as zf:
        zf.writestr("data", "x" * 1000)
    if not intact:
        zp.write_bytes(zp.read_bytes()[:200])
    (folder / f"rl_model_vecnormalize_{steps}_steps.pkl").write_bytes(pickle.dumps({"n": steps}))
    return zp


def test_latest_checkpoint_skips_a_damaged_one(tmp_path):
    ckpt = tmp_path / "checkpoints"
    good = _fake_checkpoint(ckpt, 128)
    _fake_checkpoint(ckpt, 256, intact=False)
    with pytest.warns(UserWarning, match="skipping damaged checkpoint .*rl_model_256_steps.zip"):
        assert latest_checkpoint(tmp_path) == (good, ckpt / "rl_model_vecnormalize_128_steps.pkl",
                                               128)
    (ckpt / "rl_model_vecnormalize_128_steps.pkl").write_bytes(pickle.dumps({"n": 1})[:5])
    with pytest.warns(UserWarning):
        assert latest_checkpoint(tmp_path) is None


def test_committed_configs_validate():
    from maglev_gym.training.jax_config import is_jax_config, load_any_train_config

    root = config_dir() / "train"
    for path in sorted(root.glob("*.yaml")):
        # the JAX recipes (backend: jax) are validated by their own loader
        config = load_any_train_config(path) if is_jax_config(path) else load_train_config(path)
        assert config.n_timesteps >= 1


@pytest.mark.slow
def test_rl_zoo3_trains_without_glue(tmp_path):
    # find_spec, not import: importing rl_zoo3 patches gymnasium's TimeLimit for the process.
    if importlib.util.find_spec("rl_zoo3") is None:
        pytest.skip("rl_zoo3 is not installed")
    conf = config_dir() / "rl_zoo3" / "ppo.yml"
    res = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "MaglevEMS-v0",
         "--gym-packages", "maglev_gym", "-conf", str(conf), "-f", str(tmp_path),
         "--eval-freq", "-1", "-n", "4096", "--seed", "0"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert list(tmp_path.glob("ppo/MaglevEMS-v0_*/MaglevEMS-v0.zip"))
