"""``maglev-bench evaluate``: one agent on one scenario over a seed list."""

from __future__ import annotations

import argparse
import sys

from maglev_gym.cli._common import (
    MAKES_FOLDERS,
    MAX_SEEDS,
    ProgressBar,
    add_backend_options,
    add_run_options,
    backend_options,
    output_file,
    parse_assignment,
    parse_seeds,
)
from maglev_gym.common import files as io
from maglev_gym.evaluation.agent_spec import SPEC_FORMS, AgentSpec
from maglev_gym.evaluation.harness import (
    ENV_BACKENDS,
    EpisodeTask,
    check_agent,
    make_env,
    run_episodes,
)
from maglev_gym.evaluation.metrics import aggregate
from maglev_gym.evaluation.scenarios import load_scenario
from maglev_gym.leaderboard.report import EVALUATE_FILES, fmt_ci, run_record

HELP = "evaluate one agent on one scenario over seeds (metrics per episode, mean and 95 % CI)"

SUMMARY = ("peak_gap_deviation_mm", "rms_gap_error_mm", "iae_gap_error_mm_s", "settling_time_s",
           "rms_current_a", "coil_energy_j", "rms_acceleration_m_s2", "failed",
           "compute_median_us", "compute_p99_us")


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the command's options to ``parser``."""
    parser.add_argument("--agent", required=True, metavar="SPEC",
                        help=f"the agent, run in its own process: {SPEC_FORMS}")
    parser.add_argument("--label", default=None, metavar="NAME",
                        help="the agent's label in the results (default: from the SPEC)")
    parser.add_argument("--in-process", action="store_true",
                        help="debugging: run the agent inside the harness process (rows marked "
                             "isolation: in-process, never ranked)")
    parser.add_argument("--scenario", required=True, metavar="NAME",
                        help="a scenario of configs/scenarios/ or a path to a scenario YAML")
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-4"), metavar="LIST",
                        help=f"seeds, e.g. 0-4 (default), 0,1,5 or 3; at most {MAX_SEEDS}, "
                             "each 0 <= seed < 2**32")
    parser.add_argument("--set", dest="overrides", type=parse_assignment, action="append",
                        default=[], metavar="KEY=VALUE", help="agent constructor override")
    parser.add_argument("--json", metavar="FILE", type=output_file,
                        help=f"write the results as JSON to FILE ({MAKES_FOLDERS})")
    parser.add_argument("--env-backend", choices=ENV_BACKENDS, default="numpy",
                        help="what steps the env: numpy (default) or jax (the same episode draws, "
                             "the JAX backend's step; needs maglev-gym[jax])")
    add_run_options(parser, None)
    add_backend_options(parser)


def run(args: argparse.Namespace) -> int:
    """Evaluate the agent, write the JSON asked for, print the summary."""
    scenario = load_scenario(args.scenario)
    if args.steps:
        scenario = scenario.with_steps(args.steps)
    backend = backend_options(args)
    spec = AgentSpec(args.agent, dict(args.overrides), args.label or "")
    isolation = "in-process" if args.in_process else "process"
    if args.in_process:
        print(f"debug mode: {spec.label} runs inside the harness process (isolation: in-process; "
              "such rows are never ranked)")
    information = check_agent(spec, scenario, isolation).information
    if args.env_backend != "numpy":  # JAX there, the scenario runs on it: one line if not
        make_env(scenario, args.env_backend).close()

    tasks = [EpisodeTask(spec.label, spec, scenario, s, isolation=isolation,
                         env_backend=args.env_backend) for s in args.seeds]
    with ProgressBar(f"evaluate {spec.label}") as bar:
        results = run_episodes(tasks, args.workers, bar.start(len(tasks)), **backend)
    rows = [r.row for r in results]
    agg = aggregate(rows)
    config = {"agent": {"spec": spec.spec, "overrides": dict(spec.overrides),
                        "information": information, "isolation": isolation},
              "scenario": scenario.as_dict(), "seeds": list(args.seeds)}
    if args.env_backend != "numpy":
        config["env_backend"] = args.env_backend
    report = {"agent": spec.label, "scenario": scenario.name, "information": information,
              "isolation": isolation,
              "seeds": list(args.seeds), "aggregate": agg, "rows": rows,
              "diagnostics": [r.diagnostics for r in results], "run": run_record(config)}

    if args.json:
        io.atomic_write_json(args.json, io.json_safe(report))
    if args.out:
        io.write_outputs(args.out, {"evaluate.json": report}, config, owned=EVALUATE_FILES)
    on = "" if args.env_backend == "numpy" else f", env backend {args.env_backend}"
    print(f"{spec.label} on {scenario.name}, seeds {args.seeds} (information: {information}{on})")
    for key in SUMMARY:
        if key in agg:
            print(f"  {key:28s} {fmt_ci(agg[key]['mean'], agg[key]['ci95'], 3)}")
    sys.stdout.flush()
    return 0
