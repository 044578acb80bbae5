"""``maglev-bench stress``: every agent of the leaderboard suite (and any given) on the stress
axes of ``configs/stress/default.yaml``; writes ``stress.md``, ``stress.json``, one
``stress_<axis>.png`` per axis and ``run.json``."""

from __future__ import annotations

import argparse
import sys

from maglev_gym.cli._common import (
    ProgressBar,
    add_backend_options,
    add_run_options,
    backend_options,
    check_marked_section,
    output_file,
    parse_seeds,
    update_marked_section,
)
from maglev_gym.common.files import write_outputs
from maglev_gym.evaluation.agent_spec import SPEC_FORMS
from maglev_gym.leaderboard import report
from maglev_gym.stress import report as stress_report
from maglev_gym.stress.curves import AXES, load_config, run_stress

HELP = ("stress curves: peak gap deviation against the severity of each impairment and each "
        "agent's breaking point")
README_MARK = "stress-table"


def _names(text: str) -> list[str]:
    """Comma-separated axis names."""
    return [s.strip() for s in text.split(",") if s.strip()]


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the command's options to ``parser``."""
    add_run_options(parser, "stress")
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="stress config YAML (default: configs/stress/default.yaml)")
    parser.add_argument("--agent", dest="agents", action="append", default=[], metavar="SPEC",
                        help=f"also stress this agent ({SPEC_FORMS}); repeatable")
    parser.add_argument("--only", action="store_true",
                        help="stress only the --agent SPECs, not the leaderboard suite's agents")
    parser.add_argument("--seeds", type=parse_seeds, default=None, metavar="LIST",
                        help="override the config's seeds")
    parser.add_argument("--axes", type=_names, default=None, metavar="A,B",
                        help=f"run only these axes of the config (of {', '.join(AXES)})")
    add_backend_options(parser)
    parser.add_argument("--update-readme", metavar="FILE", type=output_file,
                        help=f"rewrite the '{README_MARK}' marked section of FILE with the table")


def run(args: argparse.Namespace) -> int:
    """Run the stress axes, write the outputs, print the breaking-point table."""
    backend = backend_options(args)
    if args.update_readme:
        check_marked_section(args.update_readme, README_MARK)
    with ProgressBar("stress") as bar:
        result = run_stress(load_config(args.config), agents=args.agents, only=args.only,
                            seeds=args.seeds, axes=args.axes, steps=args.steps,
                            workers=args.workers, progress=bar.start, **backend)
    files = stress_report.stress_files(result, report.run_record(result.resolved))
    write_outputs(args.out, files, result.resolved, owned=stress_report.STRESS_FILES)
    table = stress_report.stress_table(result)
    if args.update_readme:
        update_marked_section(args.update_readme, README_MARK, table)
    print(table)
    print(f"{len(result.episodes)} episodes in {result.wall_time_s:.0f} s")
    print(f"wrote {args.out}/" + ", ".join([*files, "run.json"]))
    sys.stdout.flush()
    return 0
