"""Vehicle scenario files (configs/scenarios/vehicle-*.yaml, maglev_gym.vehicle.scenarios): each
loads, builds its env with its options and runs under a PD per magnet; bad files name the file;
the single magnet's loader is unchanged."""

import numpy as np
import pytest

from maglev_gym.common.config import ConfigError
from maglev_gym.evaluation.scenarios import load_scenario
from maglev_gym.vehicle.scenarios import available_vehicle_scenarios, load_vehicle_scenario

EXPECTED = {"vehicle-load-step", "vehicle-irregularity-300", "vehicle-irregularity-430",
            "vehicle-flexible-standstill", "vehicle-span-joints", "vehicle-robust-noise",
            "vehicle-robust-mismatch"}


def test_every_issue_scenario_is_shipped():
    assert EXPECTED <= set(available_vehicle_scenarios())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_scenario_runs_a_few_steps_under_a_pd(name):
    scenario = load_vehicle_scenario(name)
    assert scenario.description and scenario.steps == 5000
    env = scenario.make_env()
    core = env.unwrapped.core
    assert env.spec.max_episode_steps == 5000
    options = scenario.options
    assert core.vehicle.guideway.speed_m_s == options.get("speed_m_s", 0.0)
    assert (core.vehicle.guideway.beam is not None) == (options["guideway"] == "flexible")
    assert (core.track is not None) == ("track" in options)
    assert (core.sensor is not None) == ("sensor" in options)
    obs, info = env.reset(seed=0)
    for _ in range(200):  # a PD per magnet (docs/vehicle.md's example)
        action = (6000.0 * (info["measured_gap_m"] - 0.010) + 40.0 * info["measured_rate_m_s"]) / 40.0
        obs, reward, terminated, truncated, info = env.step(np.clip(action, -1, 1).astype(np.float32))
        assert not terminated and 0.0 <= reward <= 1.0
    assert np.all(np.abs(info["gap_m"] - 0.010) < 0.002)
    env.close()


def test_bad_files_name_the_file(tmp_path):
    bad = tmp_path / "vehicle-bad.yaml"
    bad.write_text("plant: nonlinear\nsteps: 100\n")
    with pytest.raises(ConfigError, match="vehicle-bad.yaml: unknown field"):
        load_vehicle_scenario(bad)
    bad.write_text("guideway: wobbly\n")
    with pytest.raises(ConfigError, match="vehicle-bad.yaml: guideway must be one of"):
        load_vehicle_scenario(bad)
    bad.write_text("steps: 0\n")
    with pytest.raises(ConfigError, match="'steps'"):
        load_vehicle_scenario(bad)
    with pytest.raises(ConfigError, match="unknown vehicle scenario 'nonlinear-step'"):
        load_vehicle_scenario("nonlinear-step")
    assert load_scenario("nonlinear-step").plant == "nonlinear"  # the single magnet's loader
