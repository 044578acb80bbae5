"""``maglev-bench sweep``: seed and hyperparameter sweeps of ``maglev-bench train`` on Ray Tune
(see ``maglev_gym.training.sweep``); writes ``sweep.md``, ``sweep.json``,
``validation_curves.png`` and ``run.json`` beside the trial run folders and Tune's state."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from maglev_gym.cli._common import RAY_ADDRESSES, check_output, default_out, output_dir, shown
from maglev_gym.common.files import write_outputs

HELP = "sweep training seeds and hyperparameters with Ray Tune (the 'distributed' extra)"
OUT_KIND = "sweeps"


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the command's options to ``parser``."""
    parser.add_argument("--config", required=True, type=Path, metavar="FILE",
                        help="sweep YAML, e.g. configs/sweeps/ppo-seeds.yaml")
    parser.add_argument("--out", type=output_dir, default=None, metavar="DIR",
                        help=f"output folder (default: {shown(default_out(OUT_KIND))}/<config name>)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the interrupted sweep in --out (Tuner.restore); trials "
                             "cut off mid-run resume from their checkpoints, which are "
                             "unpickled: use it only on sweeps this tool wrote")
    parser.add_argument("--address", metavar="ADDR", default=None,
                        help=f"a Ray cluster ({RAY_ADDRESSES}); default: a local Ray on all "
                             "cores")


def run(args: argparse.Namespace) -> int:
    """Run (or resume) the sweep and write its summary."""
    from maglev_gym.evaluation.ray_backend import import_ray, ray_session
    from maglev_gym.training import sweep as sw

    import_ray("maglev-bench sweep")
    config = sw.load_sweep(args.config)
    out = args.out or check_output(default_out(OUT_KIND) / config.name, folder=True)
    sw.check_resume(out, args.resume)
    with ray_session(args.address) as _:
        grid, unfinished = sw.fit(config, out, args.resume)
    if unfinished:
        print(f"sweep interrupted with {len(unfinished)} of {sw.expected_trials(config)} trials "
              "unfinished; "
              f"continue it with: maglev-bench sweep --config {args.config} --out {out} --resume",
              file=sys.stderr)
        raise KeyboardInterrupt
    summary = sw.summarize(config, out, grid)
    record = {"sweep": config.as_dict(), "resumed": bool(args.resume)}
    files = {"sweep.md": sw.summary_markdown(summary), "sweep.json": {**summary, "config": record},
             "validation_curves.png": sw.curves_png(summary)}
    write_outputs(out, files, record, owned=sw.SWEEP_FILES)
    print(files["sweep.md"])
    print(f"wrote {out}/" + ", ".join([*files, "run.json"]))
    sys.stdout.flush()
    return 0
