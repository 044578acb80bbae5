"""The piece of distrax that ``ppo_continuous_action.py`` uses: ``MultivariateNormalDiag`` with
``sample(seed=)``, ``log_prob`` and ``entropy`` (distrax's formulas for a diagonal Gaussian).

distrax needs TensorFlow Probability, which is not installed here; ``tests/test_purejaxrl_client.py``
puts this module in ``sys.modules["distrax"]`` while it imports the vendored file, and only when
distrax itself does not import.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp


class MultivariateNormalDiag:
    """A Gaussian with independent components: mean ``loc``, standard deviations ``scale_diag``
    (broadcast against each other; the last axis is the event's)."""

    def __init__(self, loc: Any, scale_diag: Any) -> None:
        self.loc, self.scale_diag = jnp.broadcast_arrays(jnp.asarray(loc), jnp.asarray(scale_diag))

    def sample(self, *, seed: Any) -> Any:
        """One draw of the batch's shape, from the key ``seed``."""
        noise = jax.random.normal(seed, self.loc.shape, self.loc.dtype)
        return self.loc + self.scale_diag * noise

    def log_prob(self, value: Any) -> Any:
        """The log density of ``value`` (summed over the event axis)."""
        z = (value - self.loc) / self.scale_diag
        return jnp.sum(-0.5 * z**2 - jnp.log(self.scale_diag) - 0.5 * math.log(2 * math.pi), axis=-1)

    def entropy(self) -> Any:
        """The differential entropy (summed over the event axis)."""
        return jnp.sum(0.5 + 0.5 * math.log(2 * math.pi) + jnp.log(self.scale_diag), axis=-1)
