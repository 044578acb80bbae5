"""The JAX trainer's windowed return: each env's reward summed over its last rollouts, averaged
over the envs, logged per update, in ``progress.json`` and on the progress line, long before a
10 000-step episode ends."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("jax")
pytest.importorskip("optax")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from maglev_gym.training.jax_config import JaxTrainConfig  # noqa: E402

# 16 envs x 16 steps an update, 2 updates a chunk, 3 chunks; 300-step episodes: none truncates
TINY = {
    "backend": "jax", "n_timesteps": 6 * 16 * 16, "n_envs": 16, "n_steps": 16,
    "n_minibatches": 2, "n_epochs": 2, "updates_per_chunk": 2, "learning_rate": 1e-3,
    "env_kwargs": {"plant": "linear", "load": "step", "observe_integral": True},
    "max_episode_steps": 300, "return_window_steps": 40,  # 3 rollouts: 48 steps
    "validation": [{"plant": "linear", "load": "step", "initial_gap_offset_m": 0.0}],
    "eval_max_episode_steps": 100, "n_eval_episodes": 1, "validation_backend": "numpy",
}


def test_the_ring_is_the_sum_over_the_last_steps() -> None:
    """Against a plain sum over each env's last W steps of a reward stream (fewer at first)."""
    from maglev_gym.training.jax_ppo import windowed_return

    n_steps, n_envs, m, updates = 5, 7, 3, 8
    rewards = np.random.default_rng(0).uniform(0.0, 1.0, (updates * n_steps, n_envs))
    recent = jnp.zeros((m, n_envs), jnp.float32)
    step = jax.jit(windowed_return)
    for u in range(updates):
        rollout = rewards[u * n_steps:(u + 1) * n_steps].sum(0)
        recent, got = step(recent, jnp.int32(u), jnp.asarray(rollout, jnp.float32))
        want = rewards[max(0, (u + 1 - m) * n_steps):(u + 1) * n_steps].sum(0).mean()
        assert float(got) == pytest.approx(want, rel=1e-6), u


def test_training_logs_the_windowed_return(tmp_path, capsys) -> None:
    """Per update it is n_steps x the sum of the last 3 updates' mean reward per step (no
    episode truncates here, so that reward has no bootstrap term), across chunks; progress.json
    and the progress line show the chunk's last."""
    from maglev_gym.training.jax_train import programs, train_jax

    config = JaxTrainConfig(**TINY)
    assert config.window_updates == 3
    envs, init, step = programs(config)
    windows, per_step = [], []
    with envs.scope():
        states = init([0, 1])
        for _ in range(3):
            states, metrics = step(states)
            windows.append(np.asarray(metrics["windowed_return"]))
            per_step.append(np.asarray(metrics["reward_per_step"]))
    window, rps = np.concatenate(windows, axis=1), np.concatenate(per_step, axis=1)
    want = np.stack([16 * rps[:, max(0, u - 2):u + 1].sum(1) for u in range(6)], axis=1)
    np.testing.assert_allclose(window, want, rtol=1e-5)
    assert (window > 0).all() and (window <= 48).all()  # rewards lie in [0, 1]

    capsys.readouterr()
    train_jax(config, tmp_path / "run", progress=True)
    rows = json.loads((tmp_path / "run" / "progress.json").read_text())
    assert [r["return_window_steps"] for r in rows] == [32, 48, 48]
    np.testing.assert_array_equal([r["windowed_return"][0] for r in rows], window[0, 1::2])
    assert f"return of the last 48 steps {window[0, -1]:.1f}" in capsys.readouterr().err
