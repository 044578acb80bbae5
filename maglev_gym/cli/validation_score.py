"""``python -m maglev_gym.cli.validation_score``:
the validation score of exported policies on a training config's validation envs, as JSON. A
command, so it may use both the training pipeline (the config) and ``training.validation`` (the
score), which the pipeline itself uses."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from maglev_gym.training.validation import policy_folder_act, validation_score


def main(argv: list[str] | None = None) -> int:
    """``python -m maglev_gym.cli.validation_score --config CFG --policy DIR ...``: the
    validation score of exported policies on a config's validation envs, as JSON."""
    from maglev_gym.common.arguments import bounded_int
    from maglev_gym.common.errors import UserInputError
    from maglev_gym.training.jax_config import load_any_train_config

    parser = argparse.ArgumentParser(prog="python -m maglev_gym.cli.validation_score",
                                     description="validation score of exported policies")
    parser.add_argument("--config", type=Path, required=True,
                        help="training YAML (SB3 or backend: jax)")
    parser.add_argument("--policy", action="append", required=True, metavar="DIR")
    parser.add_argument("--episodes", type=bounded_int(1, 1000), default=None, metavar="N",
                        help="episodes per validation env, 1 to 1000 (default: the config's "
                             "n_eval_episodes); more for a final choice among candidates")
    parser.add_argument("--eval-seed", type=bounded_int(0, 2**31 - 1), default=None, metavar="S",
                        help="first episode seed (default: the config's eval_seed)")
    args = parser.parse_args(argv)
    try:
        config = load_any_train_config(args.config)  # SB3 or JAX recipe
        overrides = {k: v for k, v in (("n_eval_episodes", args.episodes),
                                       ("eval_seed", args.eval_seed)) if v is not None}
        config = dataclasses.replace(config, **overrides)
        out = {p: validation_score(policy_folder_act(p, config), config) for p in args.policy}
    except UserInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
