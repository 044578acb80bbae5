"""The training config of ``maglev-bench train --trainer jax`` (``backend: jax`` in the YAML).

Imports neither JAX nor SB3: the config tests (validation envs against the leaderboard's
scenarios) run on the core install. ``load_any_train_config`` picks the SB3 ``TrainConfig`` or
this ``JaxTrainConfig`` by the file's ``backend`` field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from maglev_gym.common.config import from_dict, load_yaml
from maglev_gym.envs.spec import ObservationLayout

BACKEND = "jax"
ACTIVATIONS = ("tanh", "relu")
DTYPES = ("float32", "float64")
VALIDATION_BACKENDS = ("jax", "numpy")


@dataclass(frozen=True)
class JaxTrainConfig:
    """PPO with env and learner in one ``jax.jit`` (``training.jax_ppo``).

    One update: ``n_steps`` steps of ``n_envs`` envs (``env_kwargs`` with each of
    ``env_variants`` on top, the envs split evenly over the variants), GAE, then ``n_epochs``
    passes over the batch in ``n_minibatches`` minibatches (Adam, clipped objective). Training
    runs ``n_timesteps`` steps (rounded up to whole updates) in chunks of ``updates_per_chunk``
    updates (one compiled call each, a checkpoint after each); the validation envs
    (``validation``, as in the SB3 configs) score the policy every ``eval_every_chunks`` chunks
    and after the last, and the best-scoring policy is exported. ``validation_backend``: ``jax``
    (``training.jax_validation``: every seed in one compiled program) or ``numpy``
    (``training.validation``, the SB3 recipes' loop, one seed at a time).
    ``return_window_steps``: the progress log's windowed return sums each env's rewards over
    its last ``window_updates`` rollouts (that many steps rounded up to whole updates), an
    episode statistic long before a 10 000-step episode ends.
    """

    backend: str
    n_timesteps: int
    algo: str = "ppo"
    n_envs: int = 1024
    n_steps: int = 64
    n_minibatches: int = 8
    n_epochs: int = 4
    learning_rate: float = 3.0e-4
    anneal_lr: bool = False
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    activation: str = "tanh"
    log_std_init: float = -2.0
    norm_obs: bool = True
    clip_obs: float = 10.0
    dtype: str = "float32"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_variants: list[dict[str, Any]] = field(default_factory=list)
    max_episode_steps: int = 10_000
    validation: list[dict[str, Any]] = field(default_factory=list)
    eval_env_kwargs: dict[str, Any] | None = None
    eval_max_episode_steps: int = 3000
    n_eval_episodes: int = 2
    eval_seed: int = 700_000
    validation_backend: str = "jax"
    updates_per_chunk: int = 10
    eval_every_chunks: int = 1
    return_window_steps: int = 1000
    seed: int = 0

    def __post_init__(self) -> None:
        if self.backend != BACKEND:
            raise ValueError(f"field 'backend' must be {BACKEND!r}, got {self.backend!r}")
        if self.algo != "ppo":
            raise ValueError(f"field 'algo': the JAX backend trains 'ppo' only, got {self.algo!r}")
        for name in ("n_timesteps", "n_envs", "n_steps", "n_minibatches", "n_epochs",
                     "max_episode_steps", "eval_max_episode_steps", "n_eval_episodes",
                     "updates_per_chunk", "eval_every_chunks", "return_window_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"field '{name}' must be >= 1, got {getattr(self, name)}")
        if (self.n_envs * self.n_steps) % self.n_minibatches:
            raise ValueError(f"field 'n_minibatches': {self.n_minibatches} must divide n_envs x "
                             f"n_steps = {self.n_envs * self.n_steps}")
        if self.env_variants and len(self.env_variants) > self.n_envs:
            raise ValueError(f"field 'env_variants': {len(self.env_variants)} variants need "
                             f"n_envs >= {len(self.env_variants)}, got {self.n_envs}")
        if any(k.startswith("observe_") or k == "max_episode_steps"
               for v in [*self.env_variants, *self.validation] for k in v):
            raise ValueError("fields 'env_variants' and 'validation': set the observation "
                             "options (observe_*) in env_kwargs and the horizons at the top level")
        if "max_episode_steps" in self.env_kwargs:
            raise ValueError("field 'env_kwargs': set max_episode_steps at the top level")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"field 'activation': {self.activation!r} not in {list(ACTIVATIONS)}")
        if self.validation_backend not in VALIDATION_BACKENDS:
            raise ValueError(f"field 'validation_backend': {self.validation_backend!r} not in "
                             f"{list(VALIDATION_BACKENDS)}")
        if self.dtype not in DTYPES:
            raise ValueError(f"field 'dtype': {self.dtype!r} not in {list(DTYPES)}")
        if not self.net_arch or any(n < 1 for n in self.net_arch):
            raise ValueError(f"field 'net_arch': positive layer sizes, got {self.net_arch}")
        for name, low, high in (("learning_rate", 0.0, 1.0), ("gamma", 0.0, 1.0),
                                ("gae_lambda", 0.0, 1.0), ("clip_range", 0.0, 10.0),
                                ("max_grad_norm", 0.0, 1e6), ("clip_obs", 0.0, 1e6)):
            if not low < getattr(self, name) <= high:
                raise ValueError(f"field '{name}' must be in ({low}, {high}], "
                                 f"got {getattr(self, name)}")
        if not (0 <= self.seed < 2**31 and 0 <= self.eval_seed < 2**31):
            raise ValueError("fields 'seed' and 'eval_seed' must be in [0, 2**31)")

    @property
    def batch_steps(self) -> int:
        """Env steps per update (all envs)."""
        return self.n_envs * self.n_steps

    @property
    def window_updates(self) -> int:
        """Rollouts in the windowed return: ``return_window_steps`` rounded up to whole updates."""
        return -(-self.return_window_steps // self.n_steps)

    @property
    def n_updates(self) -> int:
        """Updates of the run: ``n_timesteps`` rounded up to whole updates."""
        return -(-self.n_timesteps // self.batch_steps)

    @property
    def observation_names(self) -> tuple[str, ...]:
        """The observation fields the trained policy sees, in order."""
        return ObservationLayout.build(bool(self.env_kwargs.get("observe_disturbance", False)),
                                       bool(self.env_kwargs.get("observe_integral", False))).names

    def variant_options(self) -> list[dict[str, Any]]:
        """Each training env group's options (``env_kwargs`` with one variant on top)."""
        return [{**self.env_kwargs, **v} for v in (self.env_variants or [{}])]


def load_jax_train_config(path: str | Path, overrides: dict[str, Any] | None = None
                          ) -> JaxTrainConfig:
    """Load and validate a ``backend: jax`` training YAML (``ConfigError`` naming the field)."""
    from maglev_gym.training.pipeline import _check_env_kwargs  # gym.make's checks, as SB3's

    data = load_yaml(path)
    data.update({k: v for k, v in (overrides or {}).items() if v is not None})
    config = from_dict(JaxTrainConfig, data, str(path))
    for j, options in enumerate(config.variant_options()):
        _check_env_kwargs(options, f"{path}: field 'env_variants[{j}]'")
    obs = {k: v for k, v in config.env_kwargs.items() if k.startswith("observe_")}
    for j, env in enumerate(config.validation):
        _check_env_kwargs({**env, **obs}, f"{path}: field 'validation[{j}]'")
    return config


def is_jax_config(path: str | Path) -> bool:
    """Whether the training YAML at ``path`` says ``backend: jax``."""
    data = load_yaml(path)
    return isinstance(data, dict) and data.get("backend") == BACKEND


def load_any_train_config(path: str | Path) -> Any:
    """The SB3 ``TrainConfig`` or the ``JaxTrainConfig`` of a training YAML, by its backend."""
    if is_jax_config(path):
        return load_jax_train_config(path)
    from maglev_gym.training.pipeline import load_train_config

    return load_train_config(path)
