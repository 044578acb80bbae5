"""A real client: PureJaxRL's ``ppo_continuous_action.py``, vendored in ``tests/purejaxrl/`` with
only its env-construction lines changed (``gymnax.make("MaglevEMS-v0")`` behind gymnax's
``LegacyStepAPIWrapper``), trains on the env and its return improves over a short run. Skips
without gymnax, flax or optax; distrax (it needs TensorFlow Probability) is stood in for by
``tests/purejaxrl/distrax_shim.py`` when it does not import."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

pytest.importorskip("jax")
pytest.importorskip("gymnax")
pytest.importorskip("flax")
pytest.importorskip("optax")

import jax  # noqa: E402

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


def _load(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _ppo() -> ModuleType:
    """The vendored script as a module; its ``wrappers`` (and, without distrax, the shim) are in
    ``sys.modules`` only while it imports."""
    saved = {name: sys.modules.get(name) for name in ("wrappers", "distrax")}
    try:
        if importlib.util.find_spec("distrax") is None:
            sys.modules["distrax"] = _load("distrax", HERE / "distrax_shim.py")
        sys.modules["wrappers"] = _load("wrappers", HERE / "wrappers.py")
        return _load("purejaxrl_ppo_continuous_action", HERE / "ppo_continuous_action.py")
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


def _episode_returns(metrics: dict) -> np.ndarray:
    """The mean return of the episodes that ended in each update (NaN where none did)."""
    done = np.asarray(metrics["returned_episode"])  # (updates, steps, envs)
    returns = np.asarray(metrics["returned_episode_returns"])
    counts = done.sum(axis=(1, 2))
    sums = np.where(done, returns, 0.0).sum(axis=(1, 2))
    return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


@pytest.mark.slow
def test_ppo_continuous_action_learns_on_the_env() -> None:
    train = jax.jit(_ppo().make_train(dict(CONFIG)))
    out = jax.block_until_ready(train(jax.random.PRNGKey(0)))
    per_update = _episode_returns(out["metrics"])
    assert per_update.shape == (48,) and np.isfinite(per_update).all()  # episodes end in each
    early, late = np.mean(per_update[:WINDOW]), np.mean(per_update[-WINDOW:])
    assert late > early + GAIN, (early, late)
