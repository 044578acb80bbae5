"""Training learned controllers with Stable-Baselines3 (``maglev-bench train``).

The config follows rl-baselines3-zoo's shape (n_envs, n_timesteps, policy, hyperparams,
env_kwargs, normalize) and is validated on load. A run folder holds: ``run.json`` (command,
resolved config, versions, hardware), ``config.yaml`` (the resolved config), ``tb/``
(TensorBoard), ``checkpoints/`` (model + VecNormalize every ``checkpoint_freq`` steps, from
which ``--resume`` continues), ``best/`` (the best model on the validation envs,
``training.validation``), ``eval/validation.json`` (the validation score at every evaluation),
and the exported policy: ``policy.zip``, ``obs_normalization.json``, ``policy.json`` (observation names,
actor layout and activation: what ``maglev_gym.agents.sb3_policy`` needs to run the weights without
unpickling anything) and ``training.json`` (config, seed, steps, wall time, env steps/s). SB3 and
torch are imported lazily (the ``rl`` extra).

``vec_env: batched`` trains on one batched env through the SB3 adapter (``envs.sb3_vec``):
``MaglevEMSMixtureVecEnv`` with ``n_envs`` sub-envs grouped by ``env_variants`` (weighted by
``variant_weights``), every ranged option drawn per sub-env and per episode; ``vec_env: dummy``
(the default) is SB3's DummyVecEnv of ``n_envs`` single envs, env j on variant j mod len.
``action_rate_weight`` w subtracts ``w (a_t - a_{t-1})^2`` from the training reward (a
smoothness term; the validation score and the leaderboard never see it). ``max_cpu_s`` stops
training after that much CPU time of the process (its wall time on an otherwise idle core: a
budget that holds on a shared machine; the steps reached are in ``training.json``).

Every SB3 check of the config (policy, hyperparameters) runs before the run folder is written.
Checkpoints and the exported files are written atomically (temporary name, then rename), and
``policy.json`` goes last, so a kill leaves the previous policy or none, never a mixed one.
``--resume`` loads the newest intact checkpoint (a damaged newer one is skipped with a warning)
with SB3's own loaders, which unpickle: it must only be pointed at run folders this tool wrote.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import os
import pickle
import re
import shutil
import time
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from maglev_gym import ENV_ID
from maglev_gym.agents.policy_format import (
    ACTIVATIONS,
    ALGOS,
    POLICY_DESCRIPTION,
    policy_description,
)
from maglev_gym.common.config import ConfigError, from_dict, load_yaml
from maglev_gym.common.errors import QUOTE_LIMIT, quote
from maglev_gym.common.files import (
    atomic_write_json,
    atomic_write_text,
    versions,
    write_run_record,
)
from maglev_gym.envs.spec import ObservationLayout

CHECKPOINT_PREFIX = "rl_model"
POLICY = "MlpPolicy"
"""The one SB3 policy class trained and exported (a flat observation, an MLP actor)."""
EXPORT = ("policy.zip", "obs_normalization.json", "training.json")
"""The exported policy's files written before ``policy.json`` (see ``_export``)."""
VEC_ENVS = ("dummy", "batched")
"""``vec_env``: SB3's DummyVecEnv of single envs, or the batched env through the SB3 adapter."""


@dataclass(frozen=True)
class NormalizeSettings:
    """VecNormalize settings; observation statistics are saved with every exported model."""

    norm_obs: bool = True
    norm_reward: bool = False
    clip_obs: float = 10.0


@dataclass(frozen=True)
class TrainConfig:
    """One training run. ``eval_*`` define the validation env (never a leaderboard scenario).

    ``env_variants`` (optional): overrides of ``env_kwargs`` cycled over the training envs
    (env j gets variant j mod len), e.g. both plants or several actuators, for a policy that
    holds up across them (domain randomization by env); with ``vec_env: batched`` the sub-envs
    are grouped by variant in proportion to ``variant_weights`` (default equal).
    ``validation`` (optional): the validation envs' options (``training.validation``).
    """

    algo: str
    n_timesteps: int
    n_envs: int = 8
    policy: str = POLICY
    hyperparams: dict[str, Any] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_variants: list[dict[str, Any]] = field(default_factory=list)
    max_episode_steps: int = 2000
    normalize: NormalizeSettings = field(default_factory=NormalizeSettings)
    eval_env_kwargs: dict[str, Any] | None = None
    eval_max_episode_steps: int = 3000
    eval_freq: int = 50_000
    n_eval_episodes: int = 4
    eval_seed: int = 100_000
    checkpoint_freq: int = 100_000
    seed: int = 0
    torch_threads: int = 1
    vec_env: str = "dummy"
    variant_weights: list[float] | None = None
    validation: list[dict[str, Any]] = field(default_factory=list)
    action_rate_weight: float = 0.0
    max_cpu_s: float | None = None

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"field 'algo': unknown algorithm {self.algo!r}; allowed: {sorted(ALGOS)}")
        for name in ("n_timesteps", "n_envs", "max_episode_steps", "eval_max_episode_steps",
                     "eval_freq", "n_eval_episodes", "checkpoint_freq", "torch_threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"field '{name}' must be >= 1, got {getattr(self, name)}")
        if "max_episode_steps" in self.env_kwargs or any(
                "max_episode_steps" in v for v in self.env_variants):
            raise ValueError("field 'env_kwargs': set max_episode_steps at the top level")
        if any(k.startswith("observe_") for v in self.env_variants for k in v):
            raise ValueError("field 'env_variants': the observation options (observe_*) must be "
                             "the same for all envs; set them in env_kwargs")
        if self.vec_env not in VEC_ENVS:
            raise ValueError(f"field 'vec_env': {quote(self.vec_env)} not in {list(VEC_ENVS)}")
        if self.variant_weights is not None and (
                len(self.variant_weights) != len(self.env_variants)
                or not all(w > 0 for w in self.variant_weights)):
            raise ValueError(f"field 'variant_weights': one positive number per env_variant "
                             f"({len(self.env_variants)}), got {self.variant_weights}")
        if self.max_cpu_s is not None and not self.max_cpu_s > 0:
            raise ValueError(f"field 'max_cpu_s' must be > 0 seconds, got {self.max_cpu_s}")
        if not 0.0 <= self.action_rate_weight <= 10.0:
            raise ValueError(f"field 'action_rate_weight' must be in [0, 10], "
                             f"got {self.action_rate_weight}")
        if any(k.startswith("observe_") or k == "max_episode_steps"
               for v in self.validation for k in v):
            raise ValueError("field 'validation': set the observation options in env_kwargs and "
                             "the horizon in eval_max_episode_steps")
        if self.env_variants and len(self.env_variants) > self.n_envs:
            raise ValueError(f"field 'env_variants': {len(self.env_variants)} variants need "
                             f"n_envs >= {len(self.env_variants)}, got {self.n_envs}")
        algo_cls = _algo_class(self.algo, import_sb3=False)
        if algo_cls is not None:
            allowed = set(inspect.signature(algo_cls.__init__).parameters) - {
                "self", "policy", "env", "policy_kwargs", "seed", "tensorboard_log", "verbose",
                "device", "_init_setup_model"}
            unknown = sorted(set(self.hyperparams) - allowed)
            if unknown:
                raise ValueError(f"field 'hyperparams': unknown {self.algo} hyperparameter(s) "
                                 f"{unknown}; allowed: {sorted(allowed)}")
        if self.policy != POLICY:
            raise ValueError(f"field 'policy': {quote(self.policy)} is not supported; allowed: "
                             f"['{POLICY}'] (the observation is a flat vector and the exported "
                             "policy is an MLP actor)")
        act = self.policy_kwargs.get("activation_fn")
        if act is not None and act not in ACTIVATIONS:
            raise ValueError(f"field 'policy_kwargs.activation_fn': {act!r} not in {sorted(ACTIVATIONS)}")

    @property
    def observation_names(self) -> tuple[str, ...]:
        """The observation fields the trained policy sees, in order."""
        return ObservationLayout.build(bool(self.env_kwargs.get("observe_disturbance", False)),
                                       bool(self.env_kwargs.get("observe_integral", False))).names


def _algo_class(algo: str, import_sb3: bool = True):
    try:
        import stable_baselines3 as sb3
    except ImportError:
        if import_sb3:
            raise ConfigError("training needs stable-baselines3: pip install -e '.[rl]'") from None
        return None
    return getattr(sb3, ALGOS[algo])


def load_train_config(path: str | Path, algo: str | None = None,
                      overrides: dict[str, Any] | None = None) -> TrainConfig:
    """Load and validate a training YAML; ``algo`` (from --algo) must match the file's."""
    data = load_yaml(path)
    if algo is not None:
        if algo not in ALGOS:
            raise ConfigError(f"unknown algorithm {algo!r}; allowed: {sorted(ALGOS)}")
        if data.setdefault("algo", algo) != algo:
            raise ConfigError(f"{path}: field 'algo' is {data['algo']!r} but --algo is {algo!r}")
    data.update({k: v for k, v in (overrides or {}).items() if v is not None})
    config = from_dict(TrainConfig, data, str(path))
    _check_env_kwargs(config.env_kwargs, f"{path}: field 'env_kwargs'")
    for j, variant in enumerate(config.env_variants):
        _check_env_kwargs({**config.env_kwargs, **variant}, f"{path}: field 'env_variants[{j}]'")
    if config.eval_env_kwargs is not None:
        _check_env_kwargs(config.eval_env_kwargs, f"{path}: field 'eval_env_kwargs'")
    obs = {k: v for k, v in config.env_kwargs.items() if k.startswith("observe_")}
    for j, env in enumerate(config.validation):
        _check_env_kwargs({**env, **obs}, f"{path}: field 'validation[{j}]'")
    if _algo_class(config.algo, import_sb3=False) is not None:
        _build_model(config, _spaces_only_vec_env(config), None, str(path))
    return config


def _spaces_only_vec_env(config: TrainConfig) -> Any:
    """A VecEnv of ``config.n_envs`` envs with the training env's spaces that simulates nothing:
    SB3 checks the hyperparameters and builds the policy against it, so loading a config builds
    no training env (stepping it is a bug: NotImplementedError)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecEnv

    probe = gym.make(ENV_ID, **config.env_kwargs)
    obs_space, act_space = probe.observation_space, probe.action_space
    probe.close()

    class SpacesOnly(VecEnv):
        def reset(self, *args: Any, **kwargs: Any) -> Any:
            raise NotImplementedError("a spaces-only VecEnv for config checks")

        step_async = step_wait = set_attr = env_method = reset

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            return [None] * self.num_envs  # render_mode, asked by VecEnv.__init__

        def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
            return [False] * self.num_envs

        def close(self) -> None:
            pass

    return SpacesOnly(config.n_envs, obs_space, act_space)


def _build_model(config: TrainConfig, venv: Any, tb_log: str | None,
                 source: str = "training config") -> Any:
    """A fresh SB3 model of ``config`` on ``venv``; SB3's own checks of the hyperparameters and
    policy settings (AssertionError, TypeError, ValueError) become a ConfigError naming them."""
    algo_cls = _algo_class(config.algo)
    try:
        return algo_cls(config.policy, venv, seed=config.seed, device="cpu", verbose=0,
                        tensorboard_log=tb_log, policy_kwargs=_policy_kwargs(config),
                        **config.hyperparams)
    except (AssertionError, TypeError, ValueError) as exc:
        detail = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ConfigError(f"{source}: field 'hyperparams' or 'policy_kwargs': stable-baselines3 "
                          f"{ALGOS[config.algo]} rejects them: {detail[:QUOTE_LIMIT]}") from None


def _check_env_kwargs(kwargs: dict[str, Any], where: str) -> None:
    import gymnasium as gym

    try:
        gym.make(ENV_ID, **kwargs).close()
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _policy_kwargs(config: TrainConfig) -> dict[str, Any]:
    kwargs = dict(config.policy_kwargs)
    if "activation_fn" in kwargs:
        import torch

        kwargs["activation_fn"] = getattr(torch.nn, ACTIVATIONS[kwargs["activation_fn"]])
    return kwargs


def _make_vec_env(env_kwargs: dict[str, Any], n_envs: int, seed: int, max_steps: int,
                  variants: list[dict[str, Any]] | None = None, config: TrainConfig | None = None):
    """The training VecEnv of ``config`` (``vec_env``, ``variant_weights``,
    ``action_rate_weight``; None: a plain DummyVecEnv), sub-env j seeded seed + j."""
    if config is not None and config.vec_env == "batched":
        from maglev_gym.envs.sb3_vec import make_sb3_vec_env

        venv = make_sb3_vec_env(n_envs, seed, variants=variants or None,
                                weights=config.variant_weights, max_episode_steps=max_steps,
                                **env_kwargs)
    else:
        venv = _make_dummy_vec_env(env_kwargs, n_envs, seed, max_steps, variants)
    if config is not None and config.action_rate_weight > 0:
        from maglev_gym.training.shaping import ActionRatePenalty

        venv = ActionRatePenalty(venv, config.action_rate_weight)
    return venv


def _make_dummy_vec_env(env_kwargs: dict[str, Any], n_envs: int, seed: int, max_steps: int,
                        variants: list[dict[str, Any]] | None = None):
    """SB3 DummyVecEnv of Monitor-wrapped envs seeded seed + j (as SB3's make_vec_env does);
    env j gets ``variants[j % len(variants)]`` on top of ``env_kwargs``."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def factory(j: int):
        kwargs = {**env_kwargs, **(variants[j % len(variants)] if variants else {})}

        def make():
            env = Monitor(gym.make(ENV_ID, max_episode_steps=max_steps, **kwargs))
            env.action_space.seed(seed + j)
            return env
        return make

    venv = DummyVecEnv([factory(j) for j in range(n_envs)])
    venv.seed(seed)
    return venv


def _save_normalization(venv: Any, path: Path) -> None:
    """Observation statistics as JSON (no pickle needed to use the policy)."""
    stats = _normalization(venv)
    data = {"norm_obs": False} if stats is None else {
        **stats, "mean": stats["mean"].tolist(), "var": stats["var"].tolist()}
    atomic_write_json(path, data)


def write_policy_description(folder: str | Path) -> Path:
    """Write ``policy.json`` into a policy folder from its own ``training.json``.

    ``train`` calls it on export; applied to an existing run folder it adds the file to a policy
    exported before there was one.
    """
    folder = Path(folder)
    record = json.loads((folder / "training.json").read_text())
    return atomic_write_json(folder / POLICY_DESCRIPTION, policy_description(record))


def _zip_intact(path: Path) -> bool:
    """True if ``path`` is a zip file whose every member reads back with a matching CRC."""
    try:
        with zipfile.ZipFile(path) as zf:
            return zf.testzip() is None
    except (OSError, EOFError, zipfile.BadZipFile, ValueError):
        return False


def _checkpoint_intact(model_zip: Path, vecnormalize: Path) -> bool:
    """True if the checkpoint's zip reads back whole and its VecNormalize pickle is complete."""
    if not _zip_intact(model_zip):
        return False
    try:
        with vecnormalize.open("rb") as fh:  # a run folder this tool wrote (see the docstring)
            pickle.load(fh)  # noqa: S301
    except (OSError, EOFError, pickle.UnpicklingError, ValueError):
        return False
    return True


def latest_checkpoint(out_dir: Path) -> tuple[Path, Path, int] | None:
    """(model zip, vecnormalize pkl, steps) of the newest intact checkpoint, if any; a damaged
    newer one (a kill while it was saved) is skipped with a warning."""
    found = []
    for zp in (out_dir / "checkpoints").glob(f"{CHECKPOINT_PREFIX}_*_steps.zip"):
        m = re.fullmatch(rf"{CHECKPOINT_PREFIX}_(\d+)_steps\.zip", zp.name)
        if m:
            vn = zp.with_name(f"{CHECKPOINT_PREFIX}_vecnormalize_{m.group(1)}_steps.pkl")
            found.append((zp, vn, int(m.group(1))))
    for zp, vn, steps in sorted(found, key=lambda c: -c[2]):
        if _checkpoint_intact(zp, vn):
            return zp, vn, steps
        warnings.warn(f"--resume: skipping damaged checkpoint {zp} (unreadable zip or "
                      f"VecNormalize file)", stacklevel=2)
    return None


def _save_atomic(save: Callable[[str], Any], path: Path) -> None:
    """Run ``save(temporary path)`` beside ``path`` and rename it into place: a kill leaves
    the old file or the new one, never a truncated one."""
    tmp = path.with_name(f".tmp-{path.name}")  # keeps the suffix SB3's savers check
    try:
        save(str(tmp))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _atomic_checkpoints(save_freq: int, save_path: Path) -> Any:
    """SB3's CheckpointCallback (model and VecNormalize every ``save_freq`` calls) with each
    file written by ``_save_atomic``."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    class AtomicCheckpoint(CheckpointCallback):
        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                save_path.mkdir(parents=True, exist_ok=True)
                _save_atomic(self.model.save, Path(self._checkpoint_path(extension="zip")))
                vn = self.model.get_vec_normalize_env()
                if vn is not None:
                    _save_atomic(vn.save, Path(self._checkpoint_path("vecnormalize_", "pkl")))
            return True

    return AtomicCheckpoint(save_freq=save_freq, save_path=str(save_path),
                            name_prefix=CHECKPOINT_PREFIX, save_vecnormalize=True)


def _export(out: Path, source: str, record: dict[str, Any]) -> None:
    """Export the ``source`` ("best" or "final") model into the run folder: ``policy.json`` is
    removed first and written last, so a kill midway leaves a folder the policy loader refuses
    (no policy.json) rather than a new policy.zip beside an old normalization."""
    model, norm = ((out / "best" / "best_model.zip", out / "best" / "obs_normalization.json")
                   if source == "best" else
                   (out / "final_model.zip", out / "final_obs_normalization.json"))
    (out / POLICY_DESCRIPTION).unlink(missing_ok=True)
    for src, name in ((model, EXPORT[0]), (norm, EXPORT[1])):
        _save_atomic(functools.partial(shutil.copyfile, src), out / name)
    atomic_write_json(out / EXPORT[2], record)
    write_policy_description(out)


def _normalization(venv: Any) -> dict[str, Any] | None:
    """The observation statistics of ``venv`` (arrays copied), None without observation
    normalisation: what ``_save_normalization`` writes and validation runs with."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    if isinstance(venv, VecNormalize) and venv.norm_obs and isinstance(venv.obs_rms,
                                                                       RunningMeanStd):
        return {"norm_obs": True, "mean": venv.obs_rms.mean.copy(),
                "var": venv.obs_rms.var.copy(), "clip_obs": float(venv.clip_obs),
                "epsilon": float(venv.epsilon)}
    return None


def projected_total(n_timesteps: int, done_before: int, done_now: int, cpu_used_s: float,
                    max_cpu_s: float | None) -> int:
    """The step count a run ends at, for the progress bar: ``n_timesteps``, or fewer where the
    CPU budget ``max_cpu_s`` stops it first (this run's steps so far at their CPU-time rate)."""
    steps = done_now - done_before
    if max_cpu_s is None or cpu_used_s <= 0 or steps <= 0:
        return n_timesteps
    reached = done_before + int(steps / cpu_used_s * max_cpu_s)
    return max(done_now, min(n_timesteps, reached))


def train(config: TrainConfig, out_dir: str | Path, resume: bool = False,
          progress: bool = True, argv: list[str] | None = None,
          on_validation: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Train, export the best (else final) policy into ``out_dir`` and return the record.

    ``on_validation`` (e.g. a Ray Tune report) is called with every validation result
    (``validation.validation_score``'s dict plus ``timesteps``), the one place it is computed."""
    import torch

    torch.set_num_threads(config.torch_threads)
    out = Path(out_dir)
    venv, model, checkpoint = _open_run(config, out, resume)  # every check before any write
    resolved = dataclasses.asdict(config)
    out.mkdir(parents=True, exist_ok=True)
    write_run_record(out, resolved, argv)
    atomic_write_text(out / "config.yaml", yaml.safe_dump(resolved, sort_keys=False))
    run = _Run(config, out, venv, model, on_validation)
    run.learn(fresh=checkpoint is None, progress=progress)
    chosen = run.save_final()
    record = run.record(chosen, resolved, resumed=checkpoint is not None)
    _export(out, chosen, record)
    run.close()
    return record


def _open_run(config: TrainConfig, out: Path, resume: bool) -> tuple[Any, Any, Any]:
    """(VecNormalize-wrapped training env, model, checkpoint or None): fresh, or from the newest
    intact checkpoint with ``resume``; nothing is written yet."""
    from stable_baselines3.common.vec_env import VecNormalize

    checkpoint = latest_checkpoint(out) if resume else None
    if resume and checkpoint is None:
        raise ConfigError(f"--resume: no intact checkpoint in {out / 'checkpoints'}")
    venv = _make_vec_env(config.env_kwargs, config.n_envs, config.seed, config.max_episode_steps,
                         config.env_variants, config)
    if checkpoint is None:
        norm = config.normalize
        venv = VecNormalize(venv, norm_obs=norm.norm_obs, norm_reward=norm.norm_reward,
                            clip_obs=norm.clip_obs)
        return venv, _build_model(config, venv, str(out / "tb")), None
    venv = VecNormalize.load(str(checkpoint[1]), venv)
    venv.training = True
    model = _algo_class(config.algo).load(str(checkpoint[0]), env=venv, device="cpu",
                                          tensorboard_log=str(out / "tb"))
    return venv, model, checkpoint


class _Run:
    """One training run's state between SB3's callbacks: the validation history (kept across
    ``--resume``), the best score, the CPU budget and the progress bar."""

    def __init__(self, config: TrainConfig, out: Path, venv: Any, model: Any,
                 on_validation: Callable[[dict[str, Any]], None] | None) -> None:
        from maglev_gym.training.validation import make_validation_env

        self.config, self.out, self.venv, self.model = config, out, venv, model
        self.on_validation = on_validation
        self.eval_env = make_validation_env(config)
        self.done_before = int(model.num_timesteps)
        self.log_path = out / "eval" / "validation.json"
        self.history: list[dict[str, Any]] = []
        if self.done_before and self.log_path.is_file():
            self.history = [h for h in json.loads(self.log_path.read_text())["evaluations"]
                            if h["timesteps"] <= self.done_before]
        self.best_score = min((h["score"] for h in self.history if "score" in h),
                              default=float("inf"))
        self.start, self.cpu0, self.wall_s = time.perf_counter(), time.process_time(), 0.0
        self.bar: Any = None

    def learn(self, fresh: bool, progress: bool) -> None:
        """``model.learn`` for the steps left, with checkpoints, validation every ``eval_freq``
        steps and the progress bar."""
        from tqdm.auto import tqdm

        config = self.config
        per_env = max(1, config.n_envs)
        every = max(1, config.eval_freq // per_env)
        self.bar = tqdm(total=config.n_timesteps, initial=self.done_before, unit="step",
                        desc=f"train {config.algo}", disable=not progress, mininterval=1.0)
        checkpoints = _atomic_checkpoints(max(1, config.checkpoint_freq // per_env),
                                          self.out / "checkpoints")
        self.start, self.cpu0 = time.perf_counter(), time.process_time()
        try:
            self.model.learn(max(0, config.n_timesteps - self.done_before),
                             callback=[checkpoints, _callback(self, every)],
                             reset_num_timesteps=fresh, tb_log_name=config.algo)
        finally:
            self.bar.close()
        self.wall_s = time.perf_counter() - self.start

    def cpu_s(self) -> float:
        """CPU seconds of this process since ``learn`` began."""
        return time.process_time() - self.cpu0

    def on_step(self, n_calls: int, every: int) -> bool:
        """Validate every ``every`` calls, move the bar; False (stop) past the CPU budget."""
        if n_calls % every == 0:
            self.validate()
        steps = int(self.model.num_timesteps)
        total = projected_total(self.config.n_timesteps, self.done_before, steps, self.cpu_s(),
                                self.config.max_cpu_s)
        if total != self.bar.total:  # the budget's end, not n_timesteps, sets total and ETA
            self.bar.total = total
            self.bar.refresh()
        self.bar.update(steps - self.bar.n)
        return self.config.max_cpu_s is None or self.cpu_s() < self.config.max_cpu_s

    def on_end(self) -> None:
        """A last validation unless the last step was just validated."""
        if not self.history or self.history[-1]["timesteps"] != self.model.num_timesteps:
            self.validate()

    def validate(self) -> None:
        """The validation score now; the best model so far saved to ``best/``; the log."""
        from maglev_gym.training.validation import normalized_policy, validation_score

        policy = normalized_policy(self.model, _normalization(self.venv))
        result = {"timesteps": int(self.model.num_timesteps),
                  "wall_s": round(time.perf_counter() - self.start, 2),
                  **validation_score(policy, self.config, self.eval_env)}
        self.history.append(result)
        if result["score"] < self.best_score:
            self.best_score = result["score"]
            (self.out / "best").mkdir(parents=True, exist_ok=True)
            _save_atomic(self.model.save, self.out / "best" / "best_model.zip")
            _save_normalization(self.venv, self.out / "best" / "obs_normalization.json")
        atomic_write_json(self.log_path, {"algo": self.config.algo, "seed": self.config.seed,
                                          "evaluations": self.history})
        if self.on_validation is not None:
            self.on_validation(result)

    def save_final(self) -> str:
        """Save the final model; the export's source: ``"best"`` if intact, else ``"final"``."""
        _save_atomic(self.model.save, self.out / "final_model.zip")
        _save_normalization(self.venv, self.out / "final_obs_normalization.json")
        best = self.out / "best"
        return ("best" if _zip_intact(best / "best_model.zip")
                and (best / "obs_normalization.json").is_file() else "final")

    def record(self, chosen: str, resolved: dict[str, Any], resumed: bool) -> dict[str, Any]:
        """``training.json``: the run's steps, times, speed, validation and config."""
        config, steps = self.config, int(self.model.num_timesteps)
        trained = steps - self.done_before
        scored = [h for h in self.history if "score" in h]
        return {
            "algo": config.algo, "seed": config.seed, "timesteps": steps,
            "timesteps_this_run": trained, "resumed_from": self.done_before if resumed else None,
            "wall_time_s": round(self.wall_s, 2), "cpu_time_s": round(self.cpu_s(), 2),
            "env_steps_per_s": round(trained / self.wall_s, 1) if self.wall_s > 0 else None,
            "exported_model": chosen,
            "best_validation_score": self.best_score if self.best_score < float("inf") else None,
            "best_validation": min(scored, key=lambda h: h["score"], default=None),
            "observation_names": list(config.observation_names), "env_id": ENV_ID,
            "config": resolved, "versions": versions(),
        }

    def close(self) -> None:
        """Close the training and validation envs."""
        self.venv.close()
        self.eval_env.close()


def _callback(run: _Run, every: int) -> Any:
    """The SB3 callback that hands each step and the end of training to ``run``."""
    from stable_baselines3.common.callbacks import BaseCallback

    class RunCallback(BaseCallback):
        def _on_step(self) -> bool:
            return run.on_step(self.n_calls, every)

        def _on_training_end(self) -> None:
            run.on_end()

    return RunCallback()
