"""Helpers shared by the evaluate, reproduce and leaderboard commands."""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml

import maglev_gym
from maglev_gym.benchmark.agent_spec import AgentSpec, AgentSpecError
from maglev_gym.benchmark.harness import EpisodeResult
from maglev_gym.benchmark.scenarios import Scenario
from maglev_gym.common import files as io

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


def add_run_options(parser: argparse.ArgumentParser, default_out: str | None) -> None:
    parser.add_argument("--out", metavar="DIR", default=default_out,
                        help="output folder" + (f" (default: {default_out})" if default_out else ""))
    parser.add_argument("--workers", type=positive_int, default=None, metavar="N",
                        help="worker processes (default: one per CPU core; 1 = serial)")
    parser.add_argument("--steps", type=positive_int, default=None, metavar="N",
                        help="override the episode length in steps (quick runs)")


def check_agent(spec: AgentSpec, scenario: Scenario) -> Any:
    """Build the agent once on ``scenario`` (fails fast, before any output is written)."""
    env = scenario.make_env()
    try:
        return spec.build(env)
    except AgentSpecError:
        raise
    except (TypeError, ValueError) as exc:
        raise AgentSpecError(f"cannot build agent {spec.spec!r}: {exc}") from None
    finally:
        env.close()


def progress_bar(total: int, desc: str) -> tuple[Callable[[EpisodeResult], None], Any]:
    """A tqdm bar on stderr (hidden when stderr is not a terminal) and its per-episode callback."""
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="episode", file=sys.stderr, disable=None,
               dynamic_ncols=True)

    def advance(result: EpisodeResult) -> None:
        bar.set_postfix_str(f"{result.row['agent']} {result.row['scenario']} "
                            f"seed {result.row['seed']}", refresh=False)
        bar.update(1)

    return advance, bar


def json_safe(obj: Any) -> Any:
    """Replace NaN and infinities with None (strict JSON), recursively; round floats to 9
    significant digits for readable, stable files."""
    if isinstance(obj, float):
        return None if not math.isfinite(obj) else float(f"{obj:.9g}")
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and getattr(obj, "ndim", 1) == 0:
        return json_safe(obj.item())
    if hasattr(obj, "tolist"):
        return json_safe(obj.tolist())
    return obj


def env_info() -> dict[str, str]:
    return {"id": maglev_gym.ENV_ID, "maglev_gym": maglev_gym.__version__}


def run_record(config: Any, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """What every output carries: command line, resolved config, env, versions, hardware."""
    return {"command": list(sys.argv if argv is None else argv), "config": json_safe(config),
            "env": env_info(), "versions": io.versions(), "hardware": io.hardware()}


def write_outputs(out_dir: str | Path, files: dict[str, Any], config: Any) -> list[Path]:
    """Write ``files`` (name -> JSON object, str or bytes) and ``run.json`` atomically."""
    out = Path(out_dir)
    written = []
    for name, content in files.items():
        path = out / name
        if isinstance(content, bytes):
            written.append(io.atomic_write_bytes(path, content))
        elif isinstance(content, str):
            written.append(io.atomic_write_text(path, content))
        else:
            written.append(io.atomic_write_json(path, json_safe(content)))
    written.append(io.write_run_record(out, json_safe(config)))
    return written


def fmt_ci(mean: float | None, ci: float | None, digits: int = 2) -> str:
    """``1.23 ± 0.04`` (``1.23`` when the CI is undefined, ``n/a`` when the mean is)."""
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "n/a"
    if ci is None or (isinstance(ci, float) and math.isnan(ci)):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {ci:.{digits}f}"


def update_marked_section(path: str | Path, mark: str, text: str) -> Path:
    """Replace what lies between ``<!-- mark:start -->`` and ``<!-- mark:end -->`` in a file
    (such as README.md) with ``text``; the markers must already be there."""
    path = Path(path)
    start, end = f"<!-- {mark}:start -->", f"<!-- {mark}:end -->"
    content = path.read_text()
    i, j = content.find(start), content.find(end)
    if i < 0 or j < i:
        raise ValueError(f"{path}: no '{start}' ... '{end}' markers to update")
    new = content[:i + len(start)] + "\n" + text.rstrip("\n") + "\n" + content[j:]
    return io.atomic_write_text(path, new)
