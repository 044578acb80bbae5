"""The core's elementwise rules on JAX values (``envs.core.FloatOps``/``ArrayOps``' twin).

The guards are branch-free: ``finite`` is always false and ``either`` always true, so
``Core.step`` always applies its finite guard and mechanical stops, which leave a finite state
inside the stops unchanged (``jnp.where`` on the same values); the numbers are the same.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp


class JaxOps:
    """``envs.core.ArrayOps`` over JAX arrays and tracers (one env: vmap batches it)."""

    @staticmethod
    def cap1(x: Any, y: Any) -> tuple[Any, Any]:
        """(min(x, 1), min(y, 1))."""
        return jnp.minimum(x, 1.0), jnp.minimum(y, 1.0)

    @staticmethod
    def finite(x: Any) -> bool:
        """Always False: the finite guard runs branch-free on every step."""
        return False

    @staticmethod
    def either(a: Any, b: Any) -> bool:
        """Always True: the mechanical stops apply branch-free on every step."""
        return True

    @staticmethod
    def as_float(x: Any) -> Any:
        """Unchanged (JAX arrays of the env's dtype)."""
        return x

    as_bool = as_float

    @staticmethod
    def command(action: Any, center: Any, scale: Any, lo: Any, hi: Any) -> tuple[Any, Any]:
        """(center + clip(action, -1, 1) scale, that clipped to [lo, hi])."""
        c = center + jnp.minimum(jnp.maximum(action, -1.0), 1.0) * scale
        return c, jnp.minimum(jnp.maximum(c, lo), hi)

    @staticmethod
    def clip_scaled(values: list, scaling: tuple) -> list:
        """``[clip(v * inv, -b, b)]`` for ``(inv, b)`` in ``scaling``."""
        return [jnp.minimum(jnp.maximum(v * inv, -b), b) for v, (inv, b) in zip(values, scaling)]

    @staticmethod
    def put(old: Any, idx: Any, new: Any) -> Any:
        """One env (vmap batches it): the new value."""
        return new
