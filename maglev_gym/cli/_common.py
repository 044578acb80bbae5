"""Helpers shared by the commands: option types, run options, the progress bar, README sections."""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from maglev_gym.benchmark.entries import ENTRIES_DIR
from maglev_gym.benchmark.harness import BACKENDS, EpisodeResult
from maglev_gym.common import files as io
from maglev_gym.common.errors import UserInputError
from maglev_gym.common.paths import results_dir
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


def check_entries_folder(out: str | Path) -> Path:
    """``<out>/entries`` (``benchmark.entries.ENTRIES_DIR``), where ``leaderboard`` and ``verify
    --accept`` store entries, checked by ``check_output`` as an output folder: call it before
    the first episode runs, so an unwritable one is refused before the work, not after."""
    return check_output(Path(out) / ENTRIES_DIR, folder=True)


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


MAKES_FOLDERS = "missing folders on the way are made"
"""What every output option does with missing folders (said in its help): ``check_output``
checks the nearest existing one, the writer makes the rest."""


def add_out_option(parser: argparse.ArgumentParser, kind: str | None) -> None:
    """``--out DIR``, by default ``default_out(kind)``; with ``kind`` None there is no default
    and nothing is written without it."""
    if kind is None:
        parser.add_argument("--out", metavar="DIR", type=output_dir, default=None,
                            help="also write the results and run.json into this folder "
                                 f"({MAKES_FOLDERS})")
    else:  # a str default goes through ``type`` too, so it is checked like a given one
        parser.add_argument("--out", metavar="DIR", type=output_dir, default=str(default_out(kind)),
                            help=f"output folder (default: {shown(default_out(kind))}; "
                                 f"{MAKES_FOLDERS})")


def add_run_options(parser: argparse.ArgumentParser, kind: str | None) -> None:
    """``--out`` (see ``add_out_option``), ``--workers`` and ``--steps``."""
    add_out_option(parser, kind)
    parser.add_argument("--workers", type=bounded_int(1, MAX_WORKERS), default=None, metavar="N",
                        help=f"worker processes, at most {MAX_WORKERS} (default: one per CPU "
                             "core; 1 = serial)")
    parser.add_argument("--steps", type=bounded_int(1, MAX_STEPS), default=None, metavar="N",
                        help=f"override the episode length in steps, at most {MAX_STEPS} "
                             "(quick runs)")


RAY_ADDRESSES = "'auto', host:6379 or ray://host:10001"
"""The forms of a Ray cluster address, for the help of every ``--address``."""


def add_backend_options(parser: argparse.ArgumentParser) -> None:
    """``--backend local|ray`` and ``--address`` (a Ray cluster); read them back with
    ``backend_options(args)``."""
    parser.add_argument("--backend", choices=BACKENDS, default="local",
                        help="where episodes run: local worker processes (default) or Ray tasks "
                             "(the 'distributed' extra; a local Ray with --workers CPUs unless "
                             "--address is given)")
    parser.add_argument("--address", metavar="ADDR", default=None,
                        help=f"with --backend ray: the Ray cluster to use ({RAY_ADDRESSES}, e.g. "
                             "after `ray start --head`)")


def backend_options(args: argparse.Namespace) -> dict[str, Any]:
    """``{"backend": ..., "address": ...}`` from ``add_backend_options``'s options, for
    ``run_episodes(..., **backend_options(args))``; ``--address`` needs ``--backend ray``, and
    the ray backend needs Ray installed (checked here, before any work)."""
    if args.address is not None and args.backend != "ray":
        raise UsageError("--address needs --backend ray")
    if args.backend == "ray":
        from maglev_gym.benchmark.ray_backend import import_ray

        import_ray()
    return {"backend": args.backend, "address": args.address}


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
