"""Validation helpers for the agents' settings dataclasses (errors name the field): the shared
validators of ``maglev_gym.common.validate`` with the field's name."""

from __future__ import annotations

from typing import Any

from maglev_gym.common import validate


def check_positive(name: str, value: Any) -> None:
    """Raise ``ValueError`` naming field ``name`` unless ``value`` is a finite number > 0."""
    validate.check_positive(f"field '{name}'", value)


def check_nonnegative(name: str, value: Any) -> None:
    """Raise ``ValueError`` naming field ``name`` unless ``value`` is a finite number >= 0."""
    validate.check_nonnegative(f"field '{name}'", value)
