"""The harness on the JAX backend: the same agents, episodes and metrics as on numpy."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("jax")

from maglev_gym.evaluation.agent_spec import AgentSpec  # noqa: E402
from maglev_gym.evaluation.harness import EpisodeTask, evaluate, run_episodes  # noqa: E402
from maglev_gym.evaluation.scenarios import load_scenario  # noqa: E402

TIMINGS = ("compute_", "deadline_misses", "isolation")
"""Row entries that measure the run, not the episode."""


def _close(a: dict, b: dict, rtol: float = 1e-9) -> list[str]:
    """The metric entries of two rows that differ by more than ``rtol`` (relative to the
    larger, absolute below 1): name, both values."""
    bad = []
    for k, x in a.items():
        if k.startswith(TIMINGS) or k == "env_backend":
            continue
        y = b[k]
        if isinstance(x, float) and isinstance(y, float):
            if math.isnan(x) and math.isnan(y):
                continue
            if not abs(x - y) <= rtol * max(1.0, abs(x), abs(y)):
                bad.append(f"{k}: {x!r} vs {y!r}")
        elif x != y:
            bad.append(f"{k}: {x!r} vs {y!r}")
    return bad


RTOL = 1e-6
"""Not the issue's 1e-9: the states agree to ~1e-13 (parity), but an agent sees float32
observations, and a rounding-level difference flips one's last bit now and then; the actions
differ in their last float32 bit from there, and the metrics by up to ~6e-8 seen (docs/jax.md)."""


@pytest.mark.parametrize("scenario", ["nonlinear-harmonic", "robust-track"])
@pytest.mark.parametrize("agent", ["lqr", "pid"])
def test_jax_backend_gives_the_numpy_metrics(agent: str, scenario: str) -> None:
    """lqr and pid on a main-suite and a robustness-suite scenario of the leaderboard, full
    episodes, two seeds: every metric of every row within ``RTOL`` of the numpy backend's (the
    same draws), the counts and flags equal."""
    sc = load_scenario(scenario)
    spec = AgentSpec(agent)
    rows = {}
    for backend in ("numpy", "jax"):
        rows[backend], _ = evaluate(spec, sc, [0, 1], isolation="in-process", env_backend=backend)
    for a, b in zip(rows["numpy"], rows["jax"]):
        assert b["env_backend"] == "jax" and "env_backend" not in a
        assert a["steps"] == b["steps"] == sc.steps
        assert _close(a, b, RTOL) == []


def test_the_jax_env_takes_the_numpy_draws_and_refuses_like_it() -> None:
    """reset(seed) gives the numpy env's observation and info (the same draws), noise included;
    a bad action is refused as the numpy env refuses it."""
    from maglev_gym.jax.single import make_env

    sc = load_scenario("robust-noise-delay")
    ours, theirs = make_env(sc), sc.make_env()
    o1, i1 = ours.reset(seed=7)
    o2, i2 = theirs.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    assert o1.dtype == o2.dtype == np.float32
    assert list(i1) == list(i2) and all(type(i1[k]) is type(i2[k]) for k in i1)
    for k in i1:
        assert i1[k] == pytest.approx(i2[k], rel=1e-12, abs=1e-15), k
    for _ in range(50):  # quantized readings: equal for a while (docs/jax.md)
        o1, r1, t1, u1, i1 = ours.step(np.array([0.1], np.float32))
        o2, r2, t2, u2, i2 = theirs.step(np.array([0.1], np.float32))
        assert i1["measured_gap_m"] == i2["measured_gap_m"]
        assert r1 == pytest.approx(r2, rel=1e-12) and (t1, u1) == (t2, u2)
    with pytest.raises(ValueError, match="action"):
        ours.step(np.array([0.1, 0.2]))


def test_unknown_env_backend_is_refused() -> None:
    with pytest.raises(ValueError, match="env backend"):
        EpisodeTask("x", AgentSpec("pid"), load_scenario("paper-steady"), 0, env_backend="torch")


def test_process_isolated_agent_and_cli(tmp_path) -> None:
    """The default isolation (the agent in its own process) on the JAX backend, and
    ``maglev-bench evaluate --env-backend jax`` (a subprocess): the rows say their backend
    and match the numpy backend's."""
    sc = load_scenario("paper-steady").with_steps(300)
    task = EpisodeTask("pid", AgentSpec("pid"), sc, 3, env_backend="jax")
    (jax_row,) = [r.row for r in run_episodes([task], workers=1)]
    (np_row,) = [r.row for r in run_episodes([EpisodeTask("pid", AgentSpec("pid"), sc, 3)],
                                             workers=1)]
    assert jax_row["isolation"] == "process" and _close(np_row, jax_row) == []
    out = tmp_path / "r.json"
    run = subprocess.run([sys.executable, "-m", "maglev_gym.cli", "evaluate", "--agent", "pid",
                          "--scenario", "paper-steady", "--seeds", "0", "--steps", "200",
                          "--env-backend", "jax", "--workers", "1", "--json", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "env backend jax" in run.stdout
    report = json.loads(out.read_text())
    assert report["rows"][0]["env_backend"] == "jax"
    assert report["run"]["config"]["env_backend"] == "jax"
