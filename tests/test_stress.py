"""``maglev-bench stress``: the axes' env options, the bisection against a dense sweep, the PID
that breaks with a 1 ms delay and a 100 Hz rate filter, bad configs, and a subprocess smoke run."""

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from maglev_gym.common.config import ConfigError
from maglev_gym.dynamics.params import MU0_H_M, MagnetParams
from maglev_gym.evaluation.agent_spec import AgentSpec
from maglev_gym.evaluation.harness import evaluate
from maglev_gym.evaluation.scenarios import load_scenario
from maglev_gym.stress.curves import (
    AXES,
    AxisConfig,
    StressConfig,
    axis_settings,
    grid,
    load_capacity_n,
    load_config,
    max_bisections,
    midpoint,
    run_stress,
)

TESTS = Path(__file__).resolve().parent


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "stress.yaml"
    path.write_text(text)
    return path


def test_capacity_is_eq4_at_the_current_limit():
    p = MagnetParams()
    force = MU0_H_M * 290**2 * 0.0259 * 60.0**2 / (4 * 0.010**2)  # Eq. 4 with Table 1 and 60 A
    assert load_capacity_n(p) == pytest.approx(force - 330.0 * 9.81, rel=1e-12)
    assert load_capacity_n(p) == pytest.approx(21_397.4, abs=0.1)


def test_axes_set_the_env_options():
    cfg = StressConfig(axes={
        "sensor_delay": AxisConfig([0, 5], 1, options={"sensor": {"rate_filter_hz": 100.0}}),
        "gap_noise": AxisConfig([0, 100], 5),
        "current_loop_bandwidth": AxisConfig([0.5, 50], 0.5),
        "mass": AxisConfig([0, 40], 2), "pole_area": AxisConfig([0, 40], 2),
        "turns": AxisConfig([0, 40], 2, options={"load_kwargs": {"magnitude_n": [2000.0, 5000.0]}}),
        "roughness": AxisConfig([0, 4], 0.1), "load_amplitude": AxisConfig([0, 21.0], 0.5),
        "load_frequency": AxisConfig([0.1, 50], 0.5, scenario="nonlinear-harmonic"),
    })
    st = {s.name: s for s in axis_settings(cfg, steps=100)}
    o = st["sensor_delay"].scenario(3).options
    assert o.sensor == {"delay_steps": 3, "rate_filter_hz": 100.0} and o.load == "step"
    assert st["gap_noise"].scenario(40).options.sensor == {"gap_noise_std_m": pytest.approx(4e-5)}
    o = st["current_loop_bandwidth"].scenario(2.0).options
    assert o.actuator == "voltage_loop" and o.current_loop_bandwidth_hz == pytest.approx(500.0)
    assert st["mass"].scenario(30).options.mismatch == {"mass_factor": pytest.approx(1.3)}
    assert st["pole_area"].scenario(30).options.mismatch == {"pole_area_factor": pytest.approx(0.7)}
    o = st["turns"].scenario(40).options
    assert o.mismatch == {"turns_factor": pytest.approx(0.6)}
    assert o.load_kwargs["magnitude_n"] == (2000.0, 5000.0)  # the config's option kept
    assert st["roughness"].scenario(2).options.track == {"amplitude_scale": 2}
    assert st["load_amplitude"].scenario(7).options.load_kwargs["magnitude_n"] == 7000.0
    o = st["load_frequency"].scenario(10).options
    assert o.load == "harmonic" and o.load_kwargs["frequency_hz"] == 10
    assert o.load_kwargs["mean_n"] == 2000.0  # the base scenario's other load parameters kept
    assert all(s.steps == 100 for s in st.values())
    assert AXES["current_loop_bandwidth"].display(5.0) == pytest.approx(200.0)


def test_grid_midpoint_and_bisection_count():
    delay = AXES["sensor_delay"]
    assert grid(delay, AxisConfig([0, 5], 1, grid_points=4)) == [0.0, 2.0, 3.0, 5.0]
    assert midpoint(delay, 2.0, 5.0) == 3.0 and midpoint(AXES["mass"], 2.0, 5.0) == 3.5
    assert max_bisections(delay, 5, 1) == 3  # 5 -> 3 -> 2 -> 1
    assert max_bisections(AXES["mass"], 10.0, 2.0) == 3  # 10 -> 5 -> 2.5 -> 1.25
    assert grid(AXES["load_frequency"], AxisConfig([0.1, 10], 1, grid_points=3, spacing="log")) \
        == pytest.approx([0.1, 1.0, 10.0])


@pytest.mark.parametrize("axes, message", [
    ("sensor_delay: {range: [2, 2], resolution: 1}", "lo < hi"),
    ("sensor_delay: {range: [], resolution: 1}", "must be [lo, hi]"),
    ("wind: {range: [0, 1], resolution: 1}", "unknown axis ['wind']"),
    ("gap_noise: {range: [-10, 100], resolution: 5}", "severities >= 0"),
    ("gap_noise: {range: [100, 10], resolution: 5}", "lo < hi"),
    ("gap_noise: {range: [0, 100], resolution: 0}", "'resolution' must be > 0"),
    ("gap_noise: {range: [0, 100], resolution: -1.0}", "'resolution' must be > 0"),
    ("sensor_delay: {range: [0, 5], resolution: 0.5}", "integer-valued"),
    ("current_loop_bandwidth: {range: [0, 50], resolution: 1}", "start above 0"),
    ("gap_noise: {range: [0, 100], resolution: 5, colour: red}", "unknown field(s) ['colour']"),
])
def test_bad_configs_are_one_line(tmp_path, axes, message):
    path = write(tmp_path, f"axes:\n  {axes}\n")
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    text = str(exc.value)
    assert message in text and "\n" not in text and str(path) in text


def test_load_over_capacity_and_unknown_axis_selection_refused(tmp_path):
    cfg = load_config(write(tmp_path, "axes:\n  load_amplitude: {range: [0, 25], resolution: 1}\n"))
    with pytest.raises(ConfigError, match=r"capacity .* = 21\.397 kN"):
        axis_settings(cfg)
    with pytest.raises(ValueError, match=r"axis \['mass'\] is not in the config"):
        axis_settings(cfg, ["mass"])


def test_default_config_loads_every_axis():
    cfg = load_config()
    assert set(cfg.axes) == set(AXES)
    settings = axis_settings(cfg)  # every axis's ends build a valid env
    assert len(settings) == len(AXES)


def _failed(scenario, seeds) -> bool:
    rows, _ = evaluate(AgentSpec("pid"), scenario, seeds)
    return any(r["failed"] for r in rows)


def test_bisection_agrees_with_a_dense_sweep():
    """PID on the load-amplitude axis: 3 grid points and bisection to 1 kN against a sweep every
    0.5 kN run directly through the harness."""
    resolution, seeds = 1.0, [0, 1]
    axis_cfg = AxisConfig([0.0, 21.0], resolution, grid_points=3,
                          options={"load_kwargs": {"time_s": 0.2}})
    cfg = StressConfig(axes={"load_amplitude": axis_cfg}, seeds=seeds, steps=600)
    result = run_stress(cfg, agents=["pid"], only=True, workers=1)
    bp = result.curves["pid"]["load_amplitude"]["breaking_point"]
    assert bp["status"] == "found"
    lo, hi = bp["bracket"]
    assert 0 < hi - lo <= resolution and hi == bp["value"]
    base = load_scenario("nonlinear-step").with_steps(600)
    dense = None
    for k in range(43):  # 0, 0.5, ..., 21 kN
        magnitude = 0.5 * k
        sc = dataclasses.replace(base, options=dataclasses.replace(
            base.options, load_kwargs={"magnitude_n": magnitude * 1e3, "time_s": 0.2}))
        if _failed(sc, seeds):
            dense = magnitude
            break
    assert dense is not None
    assert abs(dense - hi) <= resolution


def test_pid_breaks_at_one_period_of_delay_with_a_100hz_rate_filter():
    """The paper's PID holds nonlinear-step with a noise-free sensor and a 100 Hz rate filter,
    and loses levitation with one period (1 ms) of delay: the stress run finds the breaking
    point at 1 ms, and a direct run of the harness says the same."""
    seeds = [0, 1]
    cfg = StressConfig(axes={"sensor_delay": AxisConfig(
        [0, 3], 1, grid_points=2, options={"sensor": {"rate_filter_hz": 100.0}})},
        seeds=seeds, steps=2500)
    result = run_stress(cfg, agents=["pid"], only=True, workers=1)
    curve = result.curves["pid"]["sensor_delay"]
    bp = curve["breaking_point"]
    assert (bp["status"], bp["value"], bp["bracket"]) == ("found", 1.0, [0.0, 1.0])
    assert bp["margin"] == pytest.approx(1.0)  # the robustness suite's own 1 ms
    assert curve["severity"] == [0.0, 1.0, 3.0]
    assert curve["origin"] == ["grid", "bisection", "grid"]
    base = load_scenario("nonlinear-step").with_steps(2500)

    def direct(delay: int):
        return dataclasses.replace(base, options=dataclasses.replace(
            base.options, sensor={"delay_steps": delay, "rate_filter_hz": 100.0}))

    assert not _failed(direct(0), seeds)
    assert _failed(direct(1), seeds)


def bench(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(TESTS), os.environ.get("PYTHONPATH", "")]), "MPLBACKEND": "Agg"}
    env.pop("MAGLEV_BENCH_TRACEBACK", None)
    return subprocess.run([sys.executable, "-m", "maglev_gym.cli.main", *args],
                          capture_output=True, text=True, env=env, cwd=cwd, timeout=300)


def test_stress_smoke_subprocess(tmp_path):
    config = write(tmp_path, "seeds: [0, 1]\nsteps: 400\naxes:\n"
                             "  gap_noise: {range: [0, 100], grid_points: 2, resolution: 50}\n")
    readme = tmp_path / "README.md"
    readme.write_text("# x\n<!-- stress-table:start -->\nold\n<!-- stress-table:end -->\n")
    out = tmp_path / "out"
    r = bench("stress", "--config", str(config), "--only", "--agent", "pid", "--workers", "2",
              "--out", str(out), "--update-readme", str(readme))
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ["run.json", "stress.json", "stress.md", "stress_gap_noise.png"]
    report = json.loads((out / "stress.json").read_text(), parse_constant=pytest.fail)
    assert set(report["axes"]) == {"gap_noise"} and set(report["agents"]) == {"pid"}
    ax = report["axes"]["gap_noise"]
    assert ax["unit"] == "um" and ax["suite_setting"] == 10.0 and ax["grid"] == [0.0, 100.0]
    c = report["agents"]["pid"]["axes"]["gap_noise"]
    n = len(c["severity"])
    assert n >= 2 and c["severity"] == sorted(c["severity"])
    assert len(c["peak_gap_deviation_mm"]["mean"]) == len(c["peak_gap_deviation_mm"]["ci95"]) \
        == len(c["failures"]) == len(c["episodes"]) == n
    assert all(e == 2 for e in c["episodes"])
    bp = c["breaking_point"]
    assert bp["status"] in ("found", "beyond_max", "at_min") and "margin" in bp
    assert len(report["episodes"]) == 2 * n and report["run"]["command"]
    means = c["peak_gap_deviation_mm"]["mean"]
    # no noise, no load within 0.4 s, started at the equilibrium: the gap does not move; with
    # 100 um of noise the controller reacts to it (or the episode fails: no mean)
    assert means[0] == 0.0
    assert means[-1] is None or (math.isfinite(means[-1]) and means[-1] > 0)
    md = (out / "stress.md").read_text()
    assert "Breaking points" in md and "`pid`" in md and "suite setting" in md
    assert "`pid`" in readme.read_text() and "old" not in readme.read_text()
    assert json.loads((out / "run.json").read_text())["config"]["axes"]["gap_noise"]
    assert (out / "stress_gap_noise.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_stress_cli_bad_config_is_one_line(tmp_path, cli):
    config = write(tmp_path, "axes:\n  gap_noise: {range: [0, 100], resolution: 0}\n")
    r = cli("stress", "--config", str(config), "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "'resolution' must be > 0" in r.stderr
    assert not (tmp_path / "out").exists()
    config.write_text("axes:\n  gap_noise: {range: [0, 100], resolution: 5}\n")
    r = cli("stress", "--config", str(config), "--axes", "mass", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "axis ['mass'] is not in the config" in r.stderr
    assert not (tmp_path / "o").exists()
