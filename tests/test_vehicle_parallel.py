"""The PettingZoo ParallelEnv of MaglevVehicle-v0: PettingZoo's own API test, the agents' views
of the centralised env, and the team and local rewards."""

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test  # noqa: E402

from maglev_gym.vehicle import parallel_env  # noqa: E402
from maglev_gym.vehicle.env import MaglevVehicleEnv  # noqa: E402


@pytest.mark.parametrize("kwargs", [{}, {"n_magnets": 4, "observe_neighbours": True,
                                         "local_weight": 0.5, "guideway": "flexible"}],
                         ids=["K=2", "K=4 neighbours"])
def test_parallel_api_test(kwargs):
    parallel_api_test(parallel_env(**kwargs), num_cycles=200)


def test_agents_see_the_centralised_env_and_share_its_reward():
    env = parallel_env(observe_neighbours=True, local_weight=0.5, max_episode_steps=30)
    central = MaglevVehicleEnv()
    obs, _ = env.reset(seed=3)
    full, _ = central.reset(seed=3)
    assert env.agents == ["magnet_0", "magnet_1"]
    np.testing.assert_array_equal(env.state(), full)
    np.testing.assert_array_equal(obs["magnet_1"], np.concatenate([full[3:], full[:3]]))
    for _ in range(30):
        actions = {"magnet_0": np.array([0.1], np.float32), "magnet_1": np.array([-0.1], np.float32)}
        obs, rewards, terms, truncs, _ = env.step(actions)
        full, team, terminated, _, _ = central.step(np.array([0.1, -0.1], np.float32))
        np.testing.assert_array_equal(env.state(), full)
        for j, agent in enumerate(["magnet_0", "magnet_1"]):
            assert rewards[agent] == pytest.approx(team + 0.5 * central.magnet_rewards[j], abs=1e-15)
        if terminated:
            assert all(terms.values()) and env.agents == []
            break
    else:
        assert all(truncs.values()) and env.agents == []
    own = parallel_env()
    assert own.observation_space("magnet_0").shape == (3,)


def test_bad_arguments_are_refused():
    for kwargs, words in (({"local_weight": -1.0}, "local_weight"),
                          ({"observe_neighbours": "yes"}, "observe_neighbours"),
                          ({"n_magnets": 3}, "n_magnets")):
        with pytest.raises(ValueError, match=words):
            parallel_env(**kwargs)
