"""What a batched env's ``reset`` takes, checked once for the numpy, mixture and JAX batched envs:
one seed per sub-env from ``seed=``, and ``options=`` (the ``reset_mask`` and the start state)."""

from __future__ import annotations

from typing import Any

import numpy as np

from maglev_gym.common.validate import check_keys
from maglev_gym.envs.options import RESET_OPTIONS


def sub_env_seeds(seed: Any, num_envs: int) -> list[Any]:
    """One seed per sub-env, as ``SyncVectorEnv`` reads ``reset(seed=...)``: None gives None to
    each, an int s gives sub-env j the seed s + j, a list or tuple of ``num_envs`` seeds is taken
    as given (each then checked by what seeds the sub-env); a ValueError for anything else."""
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [int(seed) + j for j in range(num_envs)]
    if not isinstance(seed, (list, tuple, np.ndarray)):
        raise ValueError(f"seed must be None, an int or a list of {num_envs} seeds, got {seed!r}")
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(f"seed must be None, an int or a list of {num_envs} seeds, "
                         f"got {len(seeds)}")
    return seeds


def reset_options(options: dict[str, Any] | None, num_envs: int
                  ) -> tuple[np.ndarray | None, dict[str, Any]]:
    """(the reset mask, the other options) of ``reset(options=...)``: ``reset_mask`` is None
    (every sub-env) or an (N,) bool array; ``gap_m`` and ``velocity_m_s`` are each a number or
    an (N,) array. A ValueError names a key or a shape that is not allowed. ``options`` itself
    is left as it was."""
    rest = dict(options or {})
    mask = rest.pop("reset_mask", None)
    check_keys("reset option", rest, [*RESET_OPTIONS, "reset_mask"])
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != (num_envs,) or mask.dtype != np.bool_:
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({num_envs},)")
    for k, v in rest.items():
        if np.ndim(v) not in (0, 1) or (np.ndim(v) == 1 and len(v) != num_envs):
            raise ValueError(f"options[{k!r}] must be a number or an array of shape ({num_envs},)")
    return mask, rest
