"""``maglev-bench verify FILE``: check an outside leaderboard entry and (``--accept``) store it.

The entry is validated against the schema, then a sample of its episodes (``--sample K`` seeds
per scenario, drawn with ``--seed``) is re-run here and every metric compared within a relative
1e-6 / absolute 1e-9 (compute-time metrics excluded). A malformed entry, one made with another
env version or scenarios, an agent whose hash differs, or an episode that differs is refused:
one line, exit code 2. An entry point agent (``module:Class``) or an agent YAML file is code:
it runs only with ``--agent`` naming that same SPEC, or ``--allow-code``. Accepted with
``--accept``, the entry is stored (marked verified) in ``<out>/entries/``, where
``maglev-bench leaderboard --out <out>`` ranks it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from maglev_gym.benchmark import entries, verification
from maglev_gym.cli._common import (
    MAX_REPEATS,
    ProgressBar,
    add_out_option,
    bounded_int,
    output_file,
    seed_int,
)
from maglev_gym.common import files as io
from maglev_gym.common.errors import UserInputError

HELP = "verify an outside leaderboard entry by re-running a sample of its episodes"


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the command's options to ``parser``."""
    parser.add_argument("file", metavar="FILE", help="the entry JSON (entries/<agent>.json)")
    parser.add_argument("--agent", metavar="SPEC", default=None,
                        help="the agent to re-run: where the entry's policy folder lies here, or "
                             "the entry's own entry point / agent file (permits running its code)")
    parser.add_argument("--allow-code", action="store_true",
                        help="permit running the entry point or agent file the entry names")
    parser.add_argument("--sample", type=bounded_int(1, MAX_REPEATS), default=1, metavar="K",
                        help="seeds re-run per scenario (default 1)")
    parser.add_argument("--seed", type=seed_int, default=0, metavar="N",
                        help="seed of the choice of the episodes to re-run (default 0)")
    parser.add_argument("--accept", action="store_true",
                        help="store the entry, marked verified, in <out>/entries/ if it matches")
    add_out_option(parser, "leaderboard")
    parser.add_argument("--workers", type=bounded_int(1, 256), default=None, metavar="N",
                        help="worker processes (default: one per CPU core; 1 = serial)")
    parser.add_argument("--json", metavar="FILE", type=output_file,
                        help="write the verification (episodes compared) as JSON to FILE")


def run(args: argparse.Namespace) -> int:
    """Validate, re-run the sample, compare; store with ``--accept``."""
    entry = entries.load_entry(args.file)
    target = entries.entry_path(Path(args.out) / entries.ENTRIES_DIR, entry["label"])
    if args.accept and target.exists():
        try:
            existing = entries.load_entry(target)
        except entries.EntryError:
            existing = None
        verification.check_storable(existing, entry)
    with ProgressBar(f"verify {entry['label']}") as bar:
        result = verification.verify_entry(entry, agent=args.agent, allow_code=args.allow_code,
                                           sample=args.sample, seed=args.seed,
                                           workers=args.workers, progress=bar.start)
    print(verification.summary_table(result))
    if args.json:
        io.atomic_write_json(args.json, io.json_safe({
            "file": str(args.file), "label": result.label, "accepted": result.accepted,
            "episodes": result.episodes, "tolerance": result.tolerance}))
    if not result.accepted:
        raise UserInputError(f"{args.file}: refused: {verification.first_difference(result)}")
    if args.accept:
        entries.write_entry(target.parent, {**entry, "verification": result.record()})
        print(f"accepted {entry['label']!r} ({len(result.episodes)} episodes match); stored as "
              f"{target}")
    else:
        print(f"accepted {entry['label']!r} ({len(result.episodes)} episodes match); not stored "
              "(pass --accept to store it)")
    sys.stdout.flush()
    return 0
