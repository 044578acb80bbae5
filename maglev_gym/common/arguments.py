"""Command-line values checked the same way by every command and script: integers in bounds,
seed lists, output files and folders (checked before any work). Bad input is ``UsageError``, one
line; as argparse types, ``argparse.ArgumentTypeError``."""

from __future__ import annotations

import argparse
import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path

from maglev_gym.common.errors import UserInputError
from maglev_gym.common.validate import SEED_LIMIT


class UsageError(UserInputError):
    """Bad command-line input that argparse cannot check; one line and exit code 2."""


_SEED_ITEM = re.compile(r"([0-9]+)(?:-([0-9]+))?")  # ASCII digits only (not '３')
_ASCII_INT = re.compile(r"[+-]?[0-9]+")
MAX_SEEDS = 10_000
MAX_STEPS = 1_000_000
MAX_WORKERS = 256
MAX_REPEATS = 1_000
MAX_TIMESTEPS = 1_000_000_000


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0..4], ``"0,1,5"``, ``"3"``, or mixed ``"0-2,7"``; no duplicates, at most
    ``MAX_SEEDS`` seeds, each below ``SEED_LIMIT`` (``maglev_gym.common.validate``); ASCII
    digits only."""
    seeds: list[int] = []
    for item in str(text).replace(" ", "").split(","):
        m = _SEED_ITEM.fullmatch(item)
        if not m:
            raise argparse.ArgumentTypeError(
                f"bad seed list {text!r}; use ASCII digits, e.g. '0-4', '0,1,5' or '3'")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise argparse.ArgumentTypeError(f"bad seed range {item!r} in {text!r}: end < start")
        if hi >= SEED_LIMIT:
            raise argparse.ArgumentTypeError(f"seed {hi} in {text!r} is too large; seeds are "
                                             f"0 <= seed < 2**32 ({SEED_LIMIT})")
        if len(seeds) + hi - lo + 1 > MAX_SEEDS:
            raise argparse.ArgumentTypeError(f"seed list {text!r} has more than {MAX_SEEDS} seeds")
        seeds.extend(range(lo, hi + 1))
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"seed list {text!r} repeats a seed")
    return seeds


def bounded_int(low: int, high: int) -> Callable[[str], int]:
    """An argparse type: an integer in ASCII digits with ``low <= value <= high`` (the bounds
    in its error)."""
    def convert(text: str) -> int:
        value = int(text) if _ASCII_INT.fullmatch(text.strip()) else low - 1
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected an integer from {low} to {high}, got "
                                             f"{text!r}")
        return value
    return convert


seed_int = bounded_int(0, SEED_LIMIT - 1)
"""One seed: 0 <= seed < 2**32."""


TEMP_NAME_EXTRA = len("..") + 8 + len(".tmp")
"""What ``common.files`` adds to an output's name for the temporary file or folder it writes
beside it first (``.NAME.<8 random characters>.tmp``)."""


def _lstat_or_none(path: Path) -> os.stat_result | None:
    try:
        return os.lstat(path)
    except OSError:  # missing, or a name the file system cannot hold (checked by the caller)
        return None


def _elided(name: str) -> str:
    return name if len(name) <= 40 else f"{name[:20]}...{name[-12:]}"


def _check_name_lengths(path: Path, what: str) -> None:
    """Check that every name on the way to ``path`` fits the name limit of the file system of
    the nearest existing folder above it, the last name with room for ``TEMP_NAME_EXTRA``."""
    absolute = Path(os.path.abspath(path))
    probe = absolute.parent
    while _lstat_or_none(probe) is None and probe != probe.parent:
        probe = probe.parent
    try:
        name_max = os.pathconf(probe, "PC_NAME_MAX")
        path_max = os.pathconf(probe, "PC_PATH_MAX")
    except (AttributeError, OSError, ValueError):  # no pathconf (Windows) or no answer
        name_max, path_max = 255, 4096
    parts = absolute.relative_to(probe).parts
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        limit = name_max - TEMP_NAME_EXTRA if last else name_max
        size = len(os.fsencode(part))
        if size > limit:
            where = os.path.join(*map(_elided, path.parts))
            raise UsageError(f"{what} {where}: the name {_elided(part)!r} has {size} bytes; at most "
                             f"{limit} fit (the file system allows {name_max}"
                             + (f", less {TEMP_NAME_EXTRA} for the temporary file written beside "
                                "it first)" if last else ")"))
    if len(os.fsencode(str(absolute))) + TEMP_NAME_EXTRA >= path_max:
        raise UsageError(f"{what} {path}: the path is longer than the file system allows "
                         f"({path_max} bytes)")


def check_output(path: str | Path, folder: bool) -> Path:
    """``path`` as an output folder (``folder``) or file, checked before any work: names that
    fit the file system, no existing file or folder of the wrong kind on the way, and the
    nearest existing folder above it (and an existing output folder itself) writable (a
    temporary file is made and removed there). Missing folders on the way are not made here;
    the writer makes them. Nothing is left behind; ``UsageError`` if not."""
    path = Path(path)
    what = "output folder" if folder else "output file"
    _check_name_lengths(path, what)
    if path.exists() and path.is_dir() != folder:
        raise UsageError(f"{what} {path} is {'not a folder' if folder else 'a folder'}")
    if path.exists() and not folder and not path.is_file():
        raise UsageError(f"{what} {path} is not a regular file")
    probe = path.absolute().parent  # temporary files and folders are made beside the path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"{what} {path}: {probe} is not a folder")
    for where in (probe, path) if path.is_dir() else (probe,):  # an existing folder is written in
        try:
            fd, tmp = tempfile.mkstemp(dir=where, prefix=".maglev-bench-probe.")
            os.close(fd)
            os.unlink(tmp)
        except OSError as exc:
            raise UsageError(f"{what} {path}: cannot write in {where} "
                             f"({exc.strerror or exc})") from None
    return path


def _output_type(folder: bool) -> Callable[[str], Path]:
    def convert(text: str) -> Path:
        try:
            return check_output(text, folder)
        except UsageError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return convert


output_dir = _output_type(folder=True)
"""An argparse type: an output folder checked by ``check_output``."""
output_file = _output_type(folder=False)
"""An argparse type: an output file checked by ``check_output``."""
