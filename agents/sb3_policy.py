"""A trained Stable-Baselines3 policy as an agent (``agents.make("sb3", env, path=...)``).

The policy keeps the observation layout it was trained on (``training.json``'s
``observation_names``), whatever the evaluation env observes: gap error and rate come from the
env's observation, the gap-error integral is accumulated here exactly as the env does
(trapezoidal rule), and the disturbance force, for a policy trained to observe it, is read from
``info["disturbance_n"]`` like MPC-fd (privileged, ``information = "measured"``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import StateReader, control_spec_of, measured_disturbance_n
from maglev_gym.common.errors import UserInputError
from maglev_gym.envs.spec import OBSERVATION_FIELDS


@dataclass(frozen=True)
class SB3PolicySettings:
    """``path``: a policy folder written by ``maglev-bench train`` or its ``policy.zip``."""

    path: str
    deterministic: bool = True


_ACTIVATIONS = {"Tanh": np.tanh, "ReLU": lambda x: np.maximum(x, 0.0), "Identity": lambda x: x}


def _numpy_layers(modules) -> list | None:
    """[(W, b) or activation, ...] of a chain of Linear/Tanh/ReLU torch modules, else None."""
    import torch

    layers: list = []
    for m in modules:
        if isinstance(m, torch.nn.Sequential):
            inner = _numpy_layers(list(m))
            if inner is None:
                return None
            layers.extend(inner)
        elif isinstance(m, torch.nn.Linear):
            layers.append((m.weight.detach().numpy().astype(np.float64).T.copy(),
                           m.bias.detach().numpy().astype(np.float64).copy()))
        elif type(m).__name__ in _ACTIVATIONS:
            layers.append(_ACTIVATIONS[type(m).__name__])
        else:
            return None
    return layers


def deterministic_actor(model) -> list | None:
    """The deterministic action of a PPO, SAC or TD3 MLP policy as numpy layers.

    PPO: ``action_net(mlp_extractor.policy_net(x))`` (SB3 then clips to the Box); SAC:
    ``tanh(mu(latent_pi(x)))``; TD3: ``mu(x)`` (ends in tanh). None for other structures
    (then ``model.predict`` is used). Running it in numpy keeps ``act`` at a few microseconds.
    """
    import torch

    policy = model.policy
    if getattr(policy, "features_extractor", None) is not None and \
            type(policy.features_extractor).__name__ != "FlattenExtractor":
        return None
    name = type(model).__name__
    if name == "PPO":
        return _numpy_layers([policy.mlp_extractor.policy_net, policy.action_net])
    if name == "SAC":
        return _numpy_layers([policy.actor.latent_pi, policy.actor.mu, torch.nn.Tanh()])
    if name == "TD3":
        return _numpy_layers([policy.actor.mu])
    return None


def _policy_files(path: str | Path) -> tuple[Path, Path, Path]:
    p = Path(path)
    folder = p.parent if p.suffix == ".zip" else p
    model = p if p.suffix == ".zip" else folder / "policy.zip"
    files = (model, folder / "obs_normalization.json", folder / "training.json")
    for f in files:
        if not f.exists():
            raise UserInputError(f"SB3 policy: {f} not found (a policy folder holds policy.zip, "
                                 "obs_normalization.json and training.json)")
    return files


class SB3Policy:
    """Runs a saved PPO/SAC/TD3 policy with its saved observation normalization."""

    information = "none"
    settings_type = SB3PolicySettings

    def __init__(self, env: Any, settings: SB3PolicySettings) -> None:
        """``env``: a MaglevEMS env (wrapped or not) or its ``ControlSpec``."""
        try:
            import stable_baselines3 as sb3
        except ImportError:
            raise UserInputError("SB3 policies need stable-baselines3: pip install "
                                 "'maglev-gym[rl]'") from None

        from maglev_gym.training.pipeline import ALGOS

        model_path, norm_path, record_path = _policy_files(settings.path)
        self.settings = settings
        self.record = json.loads(record_path.read_text())
        norm = json.loads(norm_path.read_text())
        self.names = tuple(self.record["observation_names"])
        unknown = sorted(set(self.names) - set(OBSERVATION_FIELDS))
        if unknown:
            raise UserInputError(f"SB3 policy {settings.path}: unknown observation fields {unknown}")
        self.information = "measured" if "disturbance" in self.names else "none"
        self.model = getattr(sb3, ALGOS[self.record["algo"]]).load(str(model_path), device="cpu")
        self._layers = deterministic_actor(self.model) if settings.deterministic else None
        spec = control_spec_of(env)
        self._read = StateReader(spec)
        self._dt_s = spec.dt_s
        self._scales = np.array([OBSERVATION_FIELDS[n][0] for n in self.names])
        self._bounds = np.array([OBSERVATION_FIELDS[n][1] for n in self.names])
        self._norm = norm if norm.get("norm_obs") else None
        if self._norm is not None:
            self._mean = np.asarray(norm["mean"])
            self._std = np.sqrt(np.asarray(norm["var"]) + norm["epsilon"])
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Clear the accumulated gap-error integral."""
        self._integral_m_s = 0.0
        self._prev_error_m: float | None = None
        self._steps = 0

    def features(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The policy's own observation vector (before normalization)."""
        error_m, rate_m_s = self._read(obs)
        if self._prev_error_m is not None:
            self._integral_m_s += 0.5 * (self._prev_error_m + error_m) * self._dt_s
        self._prev_error_m = error_m
        values = {"gap_error": error_m, "gap_rate": rate_m_s,
                  "gap_error_integral": self._integral_m_s}
        if "disturbance" in self.names:
            values["disturbance"] = measured_disturbance_n(info)
        x = np.array([values[n] for n in self.names]) / self._scales
        return np.clip(x, -self._bounds, self._bounds).astype(np.float32)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The policy's deterministic action for the normalized features."""
        x = self.features(obs, info)
        if self._norm is not None:
            c = self._norm["clip_obs"]
            x = np.clip((x - self._mean) / self._std, -c, c).astype(np.float32)
        self._steps += 1
        if self._layers is None:
            action, _ = self.model.predict(x, deterministic=self.settings.deterministic)
            return np.asarray(action, dtype=np.float32).reshape(1)
        h = x.astype(np.float64)
        for layer in self._layers:
            h = h @ layer[0] + layer[1] if isinstance(layer, tuple) else layer(h)
        return np.clip(h, -1.0, 1.0).astype(np.float32).reshape(1)

    def diagnostics(self) -> dict[str, float | int]:
        """Steps since the reset."""
        return {"steps": self._steps}
