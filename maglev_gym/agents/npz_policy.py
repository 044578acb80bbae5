"""A policy's actor weights as ``policy.npz`` (numpy arrays only, no pickle): the format the JAX
trainer exports (``maglev-bench train --trainer jax``).

A policy folder holds ``policy.npz`` (the actor's layers under the names SB3's PPO uses:
``mlp_extractor.policy_net.{0,2,..}.weight`` (out, in) and ``.bias``, then ``action_net``),
``policy.json`` (algorithm, observation names, layer sizes, activation) and
``obs_normalization.json`` (VecNormalize's mean, var, epsilon, clip_obs). The ``sb3`` agent
(``agents.sb3_policy``) runs such a folder with the same numpy actor and normalization as an
SB3 export: it reads the weights here instead of from ``policy.zip``, and needs no torch.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from maglev_gym.common.errors import UserInputError
from maglev_gym.common.files import UnsafeFileError, atomic_write_bytes, atomic_write_json, check_zip

WEIGHTS_FILE = "policy.npz"
MAX_NPZ_BYTES = 64 * 2**20
"""The largest ``policy.npz`` read (64 MiB; a 64x64 actor is some 20 kB)."""
MAX_NPZ_MEMBERS = 64
MAX_NPZ_UNPACKED = 256 * 2**20


def has_npz_weights(folder: str | Path) -> bool:
    """Whether ``folder`` is a policy folder with ``policy.npz`` weights."""
    return (Path(folder) / WEIGHTS_FILE).is_file()


def actor_state_dict(layers: list[tuple[Any, Any]]) -> dict[str, np.ndarray]:
    """SB3 PPO names for an actor given as [(W (in, out), b), ...], hidden layers then output."""
    names = [f"mlp_extractor.policy_net.{2 * i}" for i in range(len(layers) - 1)] + ["action_net"]
    out = {}
    for name, (w, b) in zip(names, layers):
        out[f"{name}.weight"] = np.asarray(w, dtype=np.float32).T.copy()
        out[f"{name}.bias"] = np.asarray(b, dtype=np.float32).copy()
    return out


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> Path:
    """``arrays`` as an ``.npz`` written atomically (``np.savez``; no object arrays)."""
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **{k: np.asarray(v) for k, v in arrays.items()})  # type: ignore[arg-type]
    return atomic_write_bytes(path, buffer.getvalue())


def read_npz(path: str | Path, what: str, root: str | Path | None = None,
             max_members: int = MAX_NPZ_MEMBERS) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` without unpickling (``allow_pickle=False``), checked first
    against the size limits (``max_members`` arrays); one line naming the file if not."""
    path = Path(path)
    try:
        check_zip(path, what, max_bytes=MAX_NPZ_BYTES, max_members=max_members,
                  max_unpacked=MAX_NPZ_UNPACKED, root=root)
        with np.load(path, allow_pickle=False) as data:
            return {k: np.asarray(data[k]) for k in data.files}
    except (UnsafeFileError, OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        first_line = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise UserInputError(f"{path}: cannot read the {what} ({first_line})") from None


def read_actor_weights(path: str | Path) -> dict[str, np.ndarray]:
    """A ``policy.npz``'s arrays as float64 (for ``sb3_policy.actor_layers``)."""
    path = Path(path)
    arrays = read_npz(path, "policy weights (.npz)", path.parent)
    return {k: v.astype(np.float64) for k, v in arrays.items()}


def write_policy_folder(folder: str | Path, layers: list[tuple[Any, Any]],
                        description: dict[str, Any], normalization: dict[str, Any],
                        record: dict[str, Any]) -> Path:
    """Export a policy: ``policy.npz``, ``obs_normalization.json``, ``training.json``, then
    ``policy.json`` last (a kill leaves the previous complete policy or none)."""
    from maglev_gym.agents.policy_format import POLICY_DESCRIPTION

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / POLICY_DESCRIPTION).unlink(missing_ok=True)
    write_npz(folder / WEIGHTS_FILE, actor_state_dict(layers))
    atomic_write_json(folder / "obs_normalization.json", normalization)
    atomic_write_json(folder / "training.json", record)
    return atomic_write_json(folder / POLICY_DESCRIPTION, description)
