"""``maglev-bench reproduce``: the paper's experiment (Section 4, Figs. 4-5) beside its numbers.

PID, MPC and MPC-fd on the paper's steady and harmonic loads (``maglev_gym.leaderboard.paper``).
Writes ``report.md`` (the table of peak gap deviations and reductions against PID, paper beside
ours, what agrees and what does not, and the choices made where the paper is silent), the
figures ``fig4_steady.png`` and ``fig5_harmonic.png``, ``reproduce.json`` (the data behind them)
and ``run.json``.
"""

from __future__ import annotations

import argparse
import sys

from maglev_gym.cli._common import (
    ProgressBar,
    add_run_options,
    check_marked_section,
    output_file,
    update_marked_section,
)
from maglev_gym.common.files import write_outputs
from maglev_gym.leaderboard import report
from maglev_gym.leaderboard.paper import CONTROLLERS, run_reproduction

HELP = "reproduce the paper's PID / MPC / MPC-fd comparison (table, Figs. 4-5, JSON)"
README_MARK = "paper-table"


def _controller(text: str) -> tuple[str, str]:
    """``NAME=SPEC`` with NAME one of the paper's controllers."""
    name, sep, spec = text.partition("=")
    if not sep or name not in CONTROLLERS or not spec:
        raise argparse.ArgumentTypeError(
            f"expected NAME=SPEC with NAME in {list(CONTROLLERS)}, got {text!r}")
    return name, spec


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the command's options to ``parser``."""
    add_run_options(parser, "paper")
    parser.add_argument("--controller", dest="controllers", type=_controller, action="append",
                        default=[], metavar="NAME=SPEC",
                        help="replace a controller (pid, mpc, mpc-fd) by another agent SPEC")
    parser.add_argument("--update-readme", metavar="FILE", type=output_file,
                        help=f"rewrite the '{README_MARK}' marked section of FILE with the table")


def run(args: argparse.Namespace) -> int:
    """Run the reproduction, write the outputs, print the table and the findings."""
    if args.update_readme:
        check_marked_section(args.update_readme, README_MARK)
    with ProgressBar("reproduce") as bar:
        result = run_reproduction(dict(args.controllers), steps=args.steps, workers=args.workers,
                                  progress=bar.start)
    files = report.reproduction_files(result, report.run_record(result.config))
    write_outputs(args.out, files, result.config, owned=report.REPRODUCTION_FILES)
    if args.update_readme:
        update_marked_section(args.update_readme, README_MARK, report.paper_summary(result))
    print(report.paper_table(result) + "\n" + "\n".join(result.findings))
    print(f"wrote {args.out}/" + ", ".join([*files, "run.json"]))
    sys.stdout.flush()
    return 0
