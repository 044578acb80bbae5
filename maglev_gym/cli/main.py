"""``maglev-bench``: evaluate, reproduce, leaderboard, verify, stress, bench, train, sweep, sandbox,
validation-score, curves, seed-spread, tune-pid, demo.

Bad input (unknown agent, scenario, seed syntax, malformed config: a ``UserInputError``) prints
one line ``maglev-bench <command>: error: ...`` to stderr and exits with code 2, without a
traceback (set ``MAGLEV_BENCH_TRACEBACK=1`` to see one). Any other exception is a bug: it
propagates with its traceback (exit code 1).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from types import ModuleType
from typing import NoReturn

from maglev_gym.common.errors import UserInputError

SUBCOMMANDS = {
    "evaluate": "maglev_gym.cli.evaluate",
    "reproduce": "maglev_gym.cli.reproduce",
    "leaderboard": "maglev_gym.cli.leaderboard",
    "bench": "maglev_gym.cli.bench",
    "train": "maglev_gym.cli.train",
    "verify": "maglev_gym.cli.verify",
    "sweep": "maglev_gym.cli.sweep",
    "stress": "maglev_gym.cli.stress",
    "sandbox": "maglev_gym.cli.sandbox",
    "validation-score": "maglev_gym.cli.validation_score",
    "curves": "maglev_gym.cli.curves",
    "seed-spread": "maglev_gym.cli.seed_spread",
    "tune-pid": "maglev_gym.cli.tune_pid",
    "demo": "maglev_gym.cli.demo",
    "vehicle": "maglev_gym.cli.vehicle",
}


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr (exit code 2)."""

    def error(self, message: str) -> NoReturn:
        """Print ``message`` as one line and exit with code 2."""
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def version_line() -> str:
    """What ``--version`` prints: the package's version and the env id it registers."""
    from maglev_gym import ENV_ID, __version__

    return f"maglev-bench (maglev-gym) {__version__}, env {ENV_ID}"


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, ModuleType]]:
    """The ``maglev-bench`` parser and the module of each subcommand."""
    parser = OneLineParser(
        prog="maglev-bench", description="The maglev-gym benchmark suite for MaglevEMS-v0.")
    parser.add_argument("--version", action="version", version=version_line(),
                        help="print the maglev-gym version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=OneLineParser)
    modules = {}
    for name, module_name in SUBCOMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP.replace("%", "%%"), description=module.HELP)
        module.configure(p)
        modules[name] = module
    return parser, modules


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into an exception so the command unwinds (its workers are stopped and no
    output folder is half-written)."""


def _terminate(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: list[str] | None = None) -> int:
    """Run ``maglev-bench`` with ``argv`` (default: the command line); the exit code."""
    parser, modules = build_parser()
    args = parser.parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(modules[args.command].run(args) or 0)
    except UserInputError as exc:
        if os.environ.get("MAGLEV_BENCH_TRACEBACK"):
            raise
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"maglev-bench {args.command}: error: {message}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except Terminated:
        print(f"maglev-bench {args.command}: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"maglev-bench {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
