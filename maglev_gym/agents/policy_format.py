"""The exported policy's description (``policy.json``): what runs a trained policy's weights
(algorithm, observation names, actor layer sizes, activation), written by ``training`` and read by
the agents that run the policy (``sb3_policy``, ``npz_policy``), so neither imports the other's
layer."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from maglev_gym.common.config import ConfigError
from maglev_gym.common.errors import quote
from maglev_gym.common.files import UnsafeFileError, read_json_limited

ALGOS = {"ppo": "PPO", "sac": "SAC", "td3": "TD3"}
"""The algorithms a description may name, each with its SB3 class name."""
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU"}
"""The actor activations a description may name, each with its ``torch.nn`` class name."""
DEFAULT_ACTORS = {"ppo": ([64, 64], "tanh"), "sac": ([256, 256], "relu"), "td3": ([400, 300], "relu")}
"""SB3's default actor layout (net_arch, activation) of each algorithm's MlpPolicy."""
POLICY_DESCRIPTION = "policy.json"
"""The description's file name in a policy folder."""


def policy_description(record: dict[str, Any]) -> dict[str, Any]:
    """What runs the exported weights, from a ``training.json`` record: algorithm, observation
    names, actor layer sizes and activation (SB3's defaults where the config left them out)."""
    algo = record["algo"]
    kwargs = record["config"]["policy_kwargs"]
    net_arch, activation = DEFAULT_ACTORS[algo]
    arch = kwargs.get("net_arch", net_arch)
    return {"algo": algo, "observation_names": list(record["observation_names"]),
            "net_arch": list(arch["pi"] if isinstance(arch, dict) else arch),
            "activation": kwargs.get("activation_fn", activation)}


MAX_POLICY_DESCRIPTION_BYTES = 2**20
"""The largest ``policy.json`` read (1 MiB; a real one is some 200 bytes)."""


def read_policy_description(path: Path, root: str | Path | None = None) -> dict[str, Any]:
    """A validated ``policy.json`` (a regular file inside ``root`` if given, at most
    ``MAX_POLICY_DESCRIPTION_BYTES``, strict JSON); a bad one raises ``ConfigError``."""
    try:
        data = read_json_limited(path, MAX_POLICY_DESCRIPTION_BYTES, POLICY_DESCRIPTION, root)
    except UnsafeFileError as exc:
        raise ConfigError(str(exc)) from None
    checks = {"algo": lambda v: v in ALGOS,
              "observation_names": lambda v: isinstance(v, list) and v and all(isinstance(n, str) for n in v),
              "net_arch": lambda v: isinstance(v, list) and all(
                  isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 4096 for n in v),
              "activation": lambda v: v in ACTIVATIONS}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a JSON object")
    for key, ok in checks.items():
        if key not in data or not ok(data[key]):
            raise ConfigError(f"{path}: field {key!r} missing or invalid, got {quote(data.get(key))} "
                              f"(algo in {sorted(ALGOS)}, activation in {sorted(ACTIVATIONS)}, "
                              "net_arch a list of layer sizes 1..4096)")
    return data
