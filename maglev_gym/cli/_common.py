"""Helpers shared by the commands: option types, run options, the progress bar, README sections."""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from maglev_gym.benchmark.harness import EpisodeResult
from maglev_gym.common import files as io
from maglev_gym.common.errors import UserInputError
from maglev_gym.common.paths import results_dir


class UsageError(UserInputError):
    """Bad command-line input that argparse cannot check; one line and exit code 2."""


_SEED_ITEM = re.compile(r"^(\d+)(?:-(\d+))?$")


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0..4], ``"0,1,5"``, ``"3"``, or mixed ``"0-2,7"``; no duplicates."""
    seeds: list[int] = []
    for item in str(text).replace(" ", "").split(","):
        m = _SEED_ITEM.match(item)
        if not m:
            raise argparse.ArgumentTypeError(
                f"bad seed list {text!r}; use e.g. '0-4', '0,1,5' or '3'")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise argparse.ArgumentTypeError(f"bad seed range {item!r} in {text!r}: end < start")
        seeds.extend(range(lo, hi + 1))
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"seed list {text!r} repeats a seed")
    return seeds


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def parse_assignment(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` with VALUE read as YAML (``W=0.1``, ``horizon=20``)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key.strip(), yaml.safe_load(value)
    except yaml.YAMLError:
        raise argparse.ArgumentTypeError(f"bad value in {text!r}") from None


def default_out(kind: str) -> Path:
    """The default output folder of a command: ``./results/<kind>`` (``results_dir()``)."""
    return results_dir() / kind


def shown(path: Path) -> str:
    """``path`` as help texts show it: relative to the current directory."""
    return os.path.join(".", os.path.relpath(path))


def add_out_option(parser: argparse.ArgumentParser, kind: str | None) -> None:
    """``--out DIR``, by default ``default_out(kind)``; with ``kind`` None there is no default
    and nothing is written without it."""
    if kind is None:
        parser.add_argument("--out", metavar="DIR", type=Path, default=None,
                            help="also write the results and run.json into this folder")
    else:
        parser.add_argument("--out", metavar="DIR", type=Path, default=default_out(kind),
                            help=f"output folder (default: {shown(default_out(kind))})")


def add_run_options(parser: argparse.ArgumentParser, kind: str | None) -> None:
    """``--out`` (see ``add_out_option``), ``--workers`` and ``--steps``."""
    add_out_option(parser, kind)
    parser.add_argument("--workers", type=positive_int, default=None, metavar="N",
                        help="worker processes (default: one per CPU core; 1 = serial)")
    parser.add_argument("--steps", type=positive_int, default=None, metavar="N",
                        help="override the episode length in steps (quick runs)")


class ProgressBar:
    """A tqdm bar on stderr (hidden when stderr is not a terminal): pass ``start`` as a
    library function's ``progress``; leaving the ``with`` block closes the bar."""

    def __init__(self, desc: str) -> None:
        self.desc = desc
        self._bar: Any = None

    def start(self, total: int) -> Callable[[EpisodeResult], None]:
        """Open the bar for ``total`` episodes; returns the per-episode callback."""
        from tqdm import tqdm

        self._bar = tqdm(total=total, desc=self.desc, unit="episode", file=sys.stderr,
                         disable=None, dynamic_ncols=True)
        return self._advance

    def _advance(self, result: EpisodeResult) -> None:
        self._bar.set_postfix_str(f"{result.row['agent']} {result.row['scenario']} "
                                  f"seed {result.row['seed']}", refresh=False)
        self._bar.update(1)

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.close()


def _markers(mark: str) -> tuple[str, str]:
    return f"<!-- {mark}:start -->", f"<!-- {mark}:end -->"


def _marked_text(path: str | Path, mark: str) -> tuple[str, int, int]:
    """The file's text and the positions of its start and end markers."""
    start, end = _markers(mark)
    try:
        content = Path(path).read_text()
    except OSError as exc:
        raise UsageError(f"{path}: cannot read ({exc.strerror or exc})") from None
    i, j = content.find(start), content.find(end)
    if i < 0 or j < i:
        raise UsageError(f"{path}: no '{start}' ... '{end}' markers to update")
    return content, i + len(start), j


def check_marked_section(path: str | Path, mark: str) -> None:
    """Fail early (``UsageError``) unless ``path`` holds the markers of section ``mark``."""
    _marked_text(path, mark)


def update_marked_section(path: str | Path, mark: str, text: str) -> Path:
    """Replace what lies between ``<!-- mark:start -->`` and ``<!-- mark:end -->`` in a file
    (such as README.md) with ``text``; the markers must already be there."""
    content, i, j = _marked_text(path, mark)
    return io.atomic_write_text(path, content[:i] + "\n" + text.rstrip("\n") + "\n" + content[j:])
