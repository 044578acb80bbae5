"""Issue 25, the last holes in bad-input handling: each case gives one clear line (a
``ValueError`` in the library, exit code 2 on the command line) and leaves nothing half-written.
The command-line cases run ``maglev-bench`` in a subprocess."""

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import maglev_gym  # noqa: F401  (registers MaglevEMS-v0)
from maglev_gym.agents.mpc import MPCSettings
from maglev_gym.common import validate
from maglev_gym.common.config import ConfigError, from_dict
from maglev_gym.dynamics.params import MagnetParams

TESTS = Path(__file__).resolve().parent
BIG = 10**400  # an int no float holds: float(BIG) raises OverflowError


def bench(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``maglev-bench ARGS`` in a fresh interpreter (the exit code and the one line matter)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(TESTS), os.environ.get("PYTHONPATH", "")]), "MPLBACKEND": "Agg"}
    env.pop("MAGLEV_BENCH_TRACEBACK", None)
    return subprocess.run([sys.executable, "-m", "maglev_gym.cli.main", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=300)


def one_line_usage_error(r: subprocess.CompletedProcess, *words: str) -> str:
    """Assert exit 2, no traceback, one error line holding ``words``; return that line."""
    assert r.returncode == 2, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "error:" in ln]
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


# -- the env ----------------------------------------------------------------------------------

FLOAT_OPTIONS = ("initial_gap_offset_m", "reward_gap_scale_m", "reward_effort_weight",
                 "current_loop_bandwidth_hz", "voltage_max_v", "dt_s", "substeps")


@pytest.mark.parametrize("option", FLOAT_OPTIONS)
def test_a_huge_int_for_a_float_option_is_an_out_of_range_value_error(option):
    with pytest.raises(ValueError, match=option):
        gym.make("MaglevEMS-v0", **{option: BIG})


@pytest.mark.parametrize("field", [f.name for f in dataclasses.fields(MagnetParams)])
def test_a_huge_int_for_any_magnet_parameter_is_a_value_error(field):
    with pytest.raises(ValueError, match=f"MagnetParams.{field} must be a finite number > 0"):
        gym.make("MaglevEMS-v0", params={field: BIG})


@pytest.mark.parametrize("kwargs, message", [
    ({"load": "step", "load_kwargs": {"magnitude_n": BIG}}, "StepLoad.magnitude_n must be a number"),
    ({"load": "step", "load_kwargs": {"magnitude_n": [0.0, BIG]}},
     "StepLoad.magnitude_n range needs finite low <= high"),
    ({"initial_gap_offset_m": [0.0, BIG]}, "initial_gap_offset_m needs finite low <= high"),
    ({"mismatch": {"mass_factor": [1.0, BIG]}}, "Mismatch.mass_factor range needs finite"),
    ({"sensor": {"gap_noise_std_m": BIG}}, "noise std of gap_m must be a finite number"),
])
def test_a_huge_int_inside_a_range_or_a_nested_option_is_a_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make("MaglevEMS-v0", **kwargs)


def test_the_validators_treat_a_huge_int_as_any_other_non_finite_number():
    for check in (validate.check_positive, validate.check_nonnegative):
        with pytest.raises(ValueError, match="x must be a finite number"):
            check("x", BIG)
    with pytest.raises(ValueError, match=r"x must be a number in \[0, 1\]"):
        validate.check_between("x", BIG, 0.0, 1.0)
    with pytest.raises(ValueError, match="finite low <= high"):
        validate.check_range("x", (-BIG, 0))
    with pytest.raises(ValueError, match="finite"):
        validate.check_number_or_range("x", BIG)
    assert validate.finite_float(BIG) is None and validate.finite_float(float("nan")) is None
    assert validate.finite_float(True) is None and validate.finite_float(2**60) == 2.0**60
    assert validate.check_positive("x", 3) == 3.0  # an int that a float holds is fine


def test_a_huge_int_in_a_config_float_field_is_a_config_error():
    with pytest.raises(ConfigError, match="field 'correction': expected a finite number"):
        from_dict(MPCSettings, {"correction": BIG}, "mpc.yaml")


def test_non_string_load_kwargs_keys_are_one_value_error_naming_them():
    with pytest.raises(ValueError, match=r"load_kwargs keys must be strings .* key\(s\) \[1\]"):
        gym.make("MaglevEMS-v0", load="step", load_kwargs={1: 1, "a": 1})
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['a'\]"):  # then the name
        gym.make("MaglevEMS-v0", load="step", load_kwargs={"a": 1})


def test_max_episode_steps_is_gymnasiums_time_limit_and_minus_one_is_none():
    """The env's own episodes are unlimited; gym.make's TimeLimit gives the 10 000 steps, N
    replaces them, -1 (Gymnasium's documented "no wrapper") leaves the episode unlimited, and
    Gymnasium refuses 0 and other negative numbers (all said in the env's docstring)."""
    assert gym.make("MaglevEMS-v0").spec.max_episode_steps == 10_000
    assert gym.make("MaglevEMS-v0", max_episode_steps=5).spec.max_episode_steps == 5
    unlimited = gym.make("MaglevEMS-v0", max_episode_steps=-1)
    assert unlimited.spec.max_episode_steps is None
    assert not any(isinstance(w, gym.wrappers.TimeLimit) for w in _wrappers(unlimited))
    for bad in (0, -2):
        with pytest.raises(ValueError, match="max_episode_steps"):
            gym.make("MaglevEMS-v0", max_episode_steps=bad)
    doc = maglev_gym.MaglevEMSEnv.__doc__
    assert "max_episode_steps=-1" in doc and "10 000 steps" in doc


def _wrappers(env):
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env


# -- agent settings ---------------------------------------------------------------------------

@pytest.mark.parametrize("correction", [-0.1, 1.5, 5])
def test_mpc_correction_outside_zero_one_is_refused(correction):
    with pytest.raises(ValueError, match=r"field 'correction' must be a number in \[0, 1\]"):
        MPCSettings(correction=correction)


@pytest.mark.parametrize("correction", [0.0, 0.8, 1.0])
def test_mpc_correction_inside_zero_one_is_kept(correction):
    assert MPCSettings(correction=correction).correction == correction


def test_set_correction_5_on_mpc_is_one_line_and_exit_2():
    r = bench("evaluate", "--agent", "mpc", "--scenario", "paper-steady", "--steps", "5",
              "--seeds", "0", "--workers", "1", "--set", "correction=5")
    one_line_usage_error(r, "field 'correction' must be a number in [0, 1], got 5.0")


def _cleanup(path: Path) -> None:  # pragma: no cover - helper for immutable folders
    subprocess.run(["chattr", "-R", "-i", str(path)], capture_output=True)
    shutil.rmtree(path, ignore_errors=True)
