"""``maglev-bench vehicle``: the vehicle module's studies, written to ``results/vehicle``:
``baselines`` (the baselines compared with paired 95 % intervals, ``maglev_gym.vehicle.baselines``)
and ``self-excitation`` (the standstill self-excitation's figure and numbers,
``maglev_gym.vehicle.selfexcitation``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from maglev_gym.cli._common import output_dir
from maglev_gym.common.arguments import bounded_int

DEFAULT_OUT = Path("results/vehicle")
"""Where the studies write by default."""
HELP = "the vehicle's studies: its baselines compared, or the standstill self-excitation"


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the command's studies and their options to ``parser``."""
    from maglev_gym.vehicle.baselines import DEFAULT_SEEDS, SCENARIOS

    studies = parser.add_subparsers(dest="study", required=True, metavar="STUDY")
    b = studies.add_parser("baselines", help="the baselines on the load step and the irregularity, "
                           "paired 95 %% intervals (baselines.json, baselines.md)")
    b.add_argument("--seeds", type=bounded_int(2, 10_000), default=DEFAULT_SEEDS, metavar="N",
                   help=f"episodes per scenario and controller, seeds 0..N-1, 2 to 10000 "
                   f"(default {DEFAULT_SEEDS})")
    b.add_argument("--scenario", action="append", dest="scenarios", metavar="NAME",
                   help=f"a vehicle scenario (repeatable; default {list(SCENARIOS)})")
    s = studies.add_parser("self-excitation", help="the soft and the stiff girder at standstill "
                           "(self_excitation.png, self_excitation.json)")
    s.add_argument("--duration", type=float, default=5.0, metavar="S",
                   help="simulated seconds (default 5)")
    for p in (b, s):
        p.add_argument("--out", type=output_dir, default=DEFAULT_OUT, metavar="DIR",
                       help="output folder (default: ./results/vehicle)")


def run(args: argparse.Namespace) -> int:
    """Run the study and print its table (or numbers)."""
    if args.study == "baselines":
        from maglev_gym.vehicle.baselines import SCENARIOS, write

        command = ["maglev-bench", "vehicle", "baselines", "--seeds", str(args.seeds),
                   *(w for name in args.scenarios or () for w in ("--scenario", name)),
                   *(["--out", str(args.out)] if args.out != DEFAULT_OUT else [])]
        print(write(args.seeds, args.scenarios or SCENARIOS, args.out, command), end="")
        return 0
    from maglev_gym.common.errors import UserInputError
    from maglev_gym.vehicle.selfexcitation import write as write_self_excitation

    if not 0.5 <= args.duration <= 60.0:
        raise UserInputError(f"--duration must be 0.5 to 60 simulated seconds, got {args.duration}")
    print(json.dumps(write_self_excitation(args.out, args.duration), indent=2))
    return 0
