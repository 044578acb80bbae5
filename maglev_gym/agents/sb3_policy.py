"""A trained Stable-Baselines3 policy as an agent (``maglev_gym.agents.make("sb3", env, path=...)``).

Nothing is unpickled: the actor's weights are read from the ``policy.pth`` entry of
``policy.zip`` with ``torch.load(weights_only=True)``, its layout (algorithm, layer sizes,
activation) from the folder's ``policy.json``, its normalization from ``obs_normalization.json``
(all written by ``maglev-bench train``). The zip's ``data`` entry (SB3's pickled objects) is never
read. The actor runs in numpy (a few microseconds per ``act``).

The policy keeps the observation layout it was trained on (``policy.json``'s
``observation_names``), whatever the evaluation env observes: gap error and rate come from the
env's observation, the gap-error integral is accumulated here exactly as the env does
(trapezoidal rule), and the disturbance force, for a policy trained to observe it, is read from
``info["disturbance_n"]`` like MPC-fd (privileged, ``information = "measured"``).
"""

from __future__ import annotations

import io
import pickle
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from maglev_gym.agents.base import (
    BatchState,
    ObservationGuard,
    StateReader,
    control_spec_of,
    finite_or_zero,
    measured_disturbance_n,
)
from maglev_gym.agents.npz_policy import WEIGHTS_FILE, has_npz_weights, read_actor_weights
from maglev_gym.agents.policy_format import POLICY_DESCRIPTION, read_policy_description
from maglev_gym.common.errors import UserInputError
from maglev_gym.common.files import check_zip, read_json_limited
from maglev_gym.envs.spec import OBSERVATION_FIELDS


@dataclass(frozen=True)
class SB3PolicySettings:
    """``path``: a policy folder written by ``maglev-bench train`` (``policy.zip``, or
    ``policy.npz`` from ``--trainer jax``: ``agents.npz_policy``) or its ``policy.zip``."""

    path: str


_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0),
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
    "leaky_relu": lambda x: np.where(x > 0, x, 0.01 * x)}
"""torch's defaults (ELU alpha 1, LeakyReLU slope 0.01), by ``policy.json``'s activation name."""

_PREFIXES = {"ppo": ("mlp_extractor.policy_net", "action_net", False),
             "sac": ("actor.latent_pi", "actor.mu", True)}
"""algo: (hidden-layer prefix, output-layer prefix, tanh on the output); TD3's ``actor.mu``
holds hidden and output layers and ends in tanh."""


MAX_ZIP_BYTES = 64 * 2**20
"""The largest ``policy.zip`` read (64 MiB on disk; the committed ones are under 0.3 MB)."""
MAX_ZIP_UNPACKED = 256 * 2**20
"""The most its members may declare uncompressed together (checked before anything is read)."""
MAX_ZIP_MEMBERS = 64
"""The most members a ``policy.zip`` may hold (SB3 writes 5)."""
MAX_NORMALIZATION_BYTES = 2**20
"""The largest ``obs_normalization.json`` read (1 MiB; a real one is some 300 bytes)."""


def _policy_files(path: str | Path) -> tuple[Path, Path, Path]:
    p = Path(path)
    folder = p.parent if p.suffix == ".zip" else p
    model = p if p.suffix == ".zip" else folder / "policy.zip"
    if p.suffix != ".zip" and has_npz_weights(folder):  # the JAX trainer's export (npz_policy)
        model = folder / WEIGHTS_FILE
    files = (model, folder / "obs_normalization.json", folder / POLICY_DESCRIPTION)
    for f in files:
        if not f.exists():
            raise UserInputError(f"SB3 policy: {f} not found (a policy folder holds policy.zip, "
                                 f"obs_normalization.json and {POLICY_DESCRIPTION}, written by "
                                 "maglev-bench train)")
    return files


def _check_model_zip(model_path: Path) -> None:
    """``files.check_zip`` with the limits of a ``policy.zip`` (inside its folder)."""
    check_zip(model_path, "SB3 model zip", max_bytes=MAX_ZIP_BYTES, max_members=MAX_ZIP_MEMBERS,
              max_unpacked=MAX_ZIP_UNPACKED, root=model_path.parent)


def _state_dict(model_path: Path) -> dict[str, np.ndarray]:
    """The tensors of ``policy.pth`` in the SB3 zip, loaded without unpickling code; the zip is
    first checked against its declared sizes and member count (``_check_model_zip``)."""
    if model_path.suffix == ".npz":
        return read_actor_weights(model_path)
    import torch

    _check_model_zip(model_path)
    try:
        with zipfile.ZipFile(model_path) as z:
            raw = z.read("policy.pth")
        tensors = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except (zipfile.BadZipFile, KeyError, OSError, RuntimeError, EOFError,
            pickle.UnpicklingError) as exc:
        first_line = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise UserInputError(f"SB3 policy {model_path}: cannot read the weights in its "
                             f"'policy.pth' entry ({first_line})") from None
    if not isinstance(tensors, dict) or not all(isinstance(v, torch.Tensor)
                                                for v in tensors.values()):
        raise UserInputError(f"SB3 policy {model_path}: 'policy.pth' is not a state_dict of "
                             "tensors")
    return {k: v.detach().numpy().astype(np.float64) for k, v in tensors.items()}


def _read_normalization(path: Path) -> dict[str, Any]:
    """``obs_normalization.json`` as a mapping: a regular file inside its policy folder, at most
    ``MAX_NORMALIZATION_BYTES``, strict JSON (one line naming the file otherwise)."""
    norm = read_json_limited(path, MAX_NORMALIZATION_BYTES, "obs_normalization.json", path.parent)
    if not isinstance(norm, dict):
        raise UserInputError(f"SB3 policy {path}: expected a JSON object")
    return norm


def actor_layers(weights: dict[str, np.ndarray], description: dict[str, Any],
                 where: str) -> list[tuple[np.ndarray, np.ndarray] | Callable]:
    """The deterministic actor as numpy layers: [(W, b) or activation, ...].

    PPO: ``action_net(policy_net(x))`` (then clipped to the Box); SAC: ``tanh(mu(latent_pi(x)))``;
    TD3: ``mu(x)`` (ends in tanh). The weight shapes must match ``description``'s layout.
    """
    algo, net_arch = description["algo"], list(description["net_arch"])
    activation = _ACTIVATIONS[description["activation"]]
    if algo == "td3":
        names = [f"actor.mu.{2 * i}" for i in range(len(net_arch) + 1)]
        squash = True
    else:
        hidden, output, squash = _PREFIXES[algo]
        names = [f"{hidden}.{2 * i}" for i in range(len(net_arch))] + [output]
    sizes = [len(description["observation_names"]), *net_arch, 1]
    layers: list = []
    for i, name in enumerate(names):
        w, b = weights.get(f"{name}.weight"), weights.get(f"{name}.bias")
        if w is None or b is None or w.shape != (sizes[i + 1], sizes[i]) or b.shape != (sizes[i + 1],):
            raise UserInputError(f"SB3 policy {where}: layer {name!r} missing or not "
                                 f"{sizes[i + 1]}x{sizes[i]} as {POLICY_DESCRIPTION} says")
        layers.append((w.T.copy(), b.copy()))
        if i < len(names) - 1:
            layers.append(activation)
    if squash:
        layers.append(np.tanh)
    return layers


class SB3Policy:
    """Runs a saved PPO/SAC/TD3 policy with its saved observation normalization."""

    information = "none"
    settings_type = SB3PolicySettings

    def __init__(self, env: Any, settings: SB3PolicySettings) -> None:
        """``env``: a MaglevEMS env (wrapped or not) or its ``ControlSpec``."""
        model_path, norm_path, description_path = _policy_files(settings.path)
        self.settings = settings
        self.description = read_policy_description(description_path, description_path.parent)
        norm = _read_normalization(norm_path)
        _check_model_zip(model_path)  # every file checked before torch is imported (a second)
        try:
            if model_path.suffix != ".npz":
                import torch  # noqa: F401
        except ImportError:
            raise UserInputError("SB3 policies need torch: pip install 'maglev-gym[rl]'") from None
        self.names = tuple(self.description["observation_names"])
        unknown = sorted(set(self.names) - set(OBSERVATION_FIELDS))
        if unknown:
            raise UserInputError(f"SB3 policy {settings.path}: unknown observation fields {unknown}")
        self.information = "measured" if "disturbance" in self.names else "none"
        self._layers = actor_layers(_state_dict(model_path), self.description, str(model_path))
        spec = control_spec_of(env)
        self._read = StateReader(spec)
        self._dt_s = spec.dt_s
        self._scales = np.array([OBSERVATION_FIELDS[n][0] for n in self.names])
        self._bounds = np.array([OBSERVATION_FIELDS[n][1] for n in self.names])
        self._norm = norm if norm.get("norm_obs") else None
        if self._norm is not None:
            n = len(self.names)
            try:
                self._mean = np.asarray(norm["mean"], dtype=float)
                self._std = np.sqrt(np.asarray(norm["var"], dtype=float) + float(norm["epsilon"]))
                float(norm["clip_obs"])
            except (KeyError, TypeError, ValueError):
                self._mean = self._std = np.zeros(0)
            if self._mean.shape != (n,) or self._std.shape != (n,) \
                    or not (np.isfinite(self._mean).all() and np.isfinite(self._std).all()):
                raise UserInputError(
                    f"SB3 policy {norm_path}: needs finite 'mean' and 'var' of length {n} (one "
                    f"per observation field {list(self.names)}), 'epsilon' and 'clip_obs'")
        self._guard = ObservationGuard()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Clear the accumulated gap-error integral and the counters."""
        self._clear_state()
        self._guard.reset()
        self._steps = 0

    def _clear_state(self) -> None:
        self._integral_m_s = 0.0
        self._prev_error_m: float | None = None

    def features(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray | None:
        """The policy's own observation vector (before normalization); None (and the state
        cleared) for a non-finite reading."""
        error_m, rate_m_s = self._read(obs)
        disturbance_n = measured_disturbance_n(info) if "disturbance" in self.names else 0.0
        if self._guard.rejects(error_m, rate_m_s, disturbance_n):
            self._clear_state()
            return None
        if self._prev_error_m is not None:
            self._integral_m_s += 0.5 * (self._prev_error_m + error_m) * self._dt_s
        self._prev_error_m = error_m
        values = {"gap_error": error_m, "gap_rate": rate_m_s,
                  "gap_error_integral": self._integral_m_s}
        if "disturbance" in self.names:
            values["disturbance"] = disturbance_n
        x = np.array([values[n] for n in self.names]) / self._scales
        return np.clip(x, -self._bounds, self._bounds).astype(np.float32)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The policy's deterministic action for the normalized features."""
        x = self.features(obs, info)
        if x is None:
            return self._guard.held()
        self._steps += 1
        return self._guard.hold(self.policy_actions(x[None])[0])

    def policy_actions(self, features: np.ndarray) -> np.ndarray:
        """Deterministic actions (N, 1) for a batch of the policy's own observation vectors
        (N, len(names)), e.g. a batched env's observations with the same ``observe_*`` options:
        the saved normalization and the actor, without the per-episode state of ``act``. Each
        row's action is the same floats whatever N (one matrix-vector product per row)."""
        x = np.asarray(features, dtype=np.float64)
        if self._norm is not None:
            c = self._norm["clip_obs"]
            x = np.clip((x - self._mean) / self._std, -c, c).astype(np.float32).astype(np.float64)
        x = x[:, None, :]
        for layer in self._layers:
            x = np.matmul(x, layer[0]) + layer[1] if isinstance(layer, tuple) else layer(x)
        return np.clip(x[:, 0, :], -1.0, 1.0).astype(np.float32).reshape(len(x), 1)

    def diagnostics(self, slot: int | None = None) -> dict[str, float | int]:
        """Steps and rejected readings since the reset (of a batch's ``slot``, or of the single
        episode)."""
        if slot is not None:
            return self._batch.diagnostics(slot)
        return {"steps": self._steps, "bad_observations": self._guard.bad_observations}

    def reset_batch(self, seeds: list[int]) -> None:
        """Start ``len(seeds)`` episodes, each cleared as ``reset`` clears one."""
        self._batch = BatchState(len(seeds), ("integral_m_s", "prev_error_m", "has_prev"),
                                 ("steps",))

    def act_batch(self, obs: np.ndarray, info: Any) -> np.ndarray:
        """``act`` for the slots ``info["slot"]`` at once: their features (the same floats),
        then one pass of the actor over the batch."""
        b, v = self._batch, self._batch.values
        slots = np.asarray(info["slot"])
        error_m, rate_m_s = self._read.batch(obs)
        observed = "disturbance" in self.names
        disturbance_n = (np.asarray(info["disturbance_n"], dtype=np.float64) if observed
                         else np.zeros(len(slots)))
        bad = b.guard.rejects(slots, error_m, rate_m_s, disturbance_n)
        error_m, rate_m_s, disturbance_n = finite_or_zero(bad, error_m, rate_m_s, disturbance_n)
        integral = v["integral_m_s"][slots]
        has_prev = v["has_prev"][slots] != 0.0
        integral = np.where(has_prev, integral + 0.5 * (v["prev_error_m"][slots] + error_m)
                            * self._dt_s, integral)
        v["integral_m_s"][slots] = np.where(bad, 0.0, integral)
        v["prev_error_m"][slots] = error_m
        v["has_prev"][slots] = np.where(bad, 0.0, 1.0)
        columns = {"gap_error": error_m, "gap_rate": rate_m_s, "gap_error_integral": integral,
                   "disturbance": disturbance_n}
        x = np.stack([columns[n] for n in self.names], axis=1) / self._scales
        x = np.clip(x, -self._bounds, self._bounds).astype(np.float32)
        b.count("steps", slots, ~bad)
        return b.guard.hold(slots, self.policy_actions(x)[:, 0], bad)
