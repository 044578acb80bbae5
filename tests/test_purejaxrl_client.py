"""A real client: PureJaxRL's ``ppo_continuous_action.py``, vendored in ``tests/purejaxrl/`` with
only its env-construction lines changed (``gymnax.make("MaglevEMS-v0")`` behind gymnax's
``LegacyStepAPIWrapper``), trains on the env and its return improves over a short run. Skips
without gymnax, flax or optax; distrax (it needs TensorFlow Probability) is stood in for by
``tests/purejaxrl/distrax_shim.py`` when it does not import."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jax")
pytest.importorskip("gymnax")
pytest.importorskip("flax")
pytest.importorskip("optax")

import jax  # noqa: E402

from maglev_gym.speed.purejaxrl import load_ppo  # noqa: E402

pytestmark = pytest.mark.filterwarnings("error")  # nothing computes in float32 silently
HERE = Path(__file__).resolve().parent / "purejaxrl"
# a short run: 100-period episodes (0.1 s), 32 envs, 48 updates of 64 steps each
CONFIG = {
    "LR": 3e-4, "NUM_ENVS": 32, "NUM_STEPS": 64, "TOTAL_TIMESTEPS": 48 * 64 * 32,
    "UPDATE_EPOCHS": 4, "NUM_MINIBATCHES": 4, "GAMMA": 0.99, "GAE_LAMBDA": 0.95,
    "CLIP_EPS": 0.2, "ENT_COEF": 0.0, "VF_COEF": 0.5, "MAX_GRAD_NORM": 0.5,
    "ACTIVATION": "tanh", "ENV_NAME": "MaglevEMS-v0", "ANNEAL_LR": False,
    "NORMALIZE_ENV": True, "DEBUG": False, "ENV_KWARGS": {"max_episode_steps": 100},
}
WINDOW = 8  # updates in the early and the late window
# seeds 0-5 gave 15.8-16.7 early and 81.9-87.1 late (of at most 100): a gain of 40 is no chance
GAIN = 40.0


def _episode_returns(metrics: dict) -> np.ndarray:
    """The mean return of the episodes that ended in each update (NaN where none did)."""
    done = np.asarray(metrics["returned_episode"])  # (updates, steps, envs)
    returns = np.asarray(metrics["returned_episode_returns"])
    counts = done.sum(axis=(1, 2))
    sums = np.where(done, returns, 0.0).sum(axis=(1, 2))
    return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


@pytest.mark.slow
def test_ppo_continuous_action_learns_on_the_env() -> None:
    train = jax.jit(load_ppo(HERE).make_train(dict(CONFIG)))
    out = jax.block_until_ready(train(jax.random.PRNGKey(0)))
    per_update = _episode_returns(out["metrics"])
    assert per_update.shape == (48,) and np.isfinite(per_update).all()  # episodes end in each
    early, late = np.mean(per_update[:WINDOW]), np.mean(per_update[-WINDOW:])
    assert late > early + GAIN, (early, late)


@pytest.mark.slow
def test_the_ppo_speed_script_writes_its_tables(tmp_path) -> None:
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "maglev_gym.speed.purejaxrl", "--updates", "1",
                        "--repeats", "1", "--out", str(tmp_path)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    record = json.loads((tmp_path / "purejaxrl.json").read_text())
    assert set(record["steps_per_s"]) == {"MaglevEMS-v0", "Pendulum-v1"}
    assert all(v > 0 for v in record["steps_per_s"].values())
    assert "Ratio MaglevEMS-v0 / Pendulum-v1" in (tmp_path / "purejaxrl.md").read_text()
