"""The batched MaglevEMSVectorEnv: equivalence to N single envs, autoreset, seeding, info, SB3."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import maglev_gym
from maglev_gym.envs.options import INFO_KEYS
from maglev_gym.envs.vector import MaglevEMSVectorEnv

N = 4


def make_pair(n: int = N, max_episode_steps: int | None = 60,
              autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP, **kwargs):
    vec = gym.make_vec(maglev_gym.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                       max_episode_steps=max_episode_steps, autoreset_mode=autoreset_mode,
                       **kwargs)
    limit = -1 if max_episode_steps is None else max_episode_steps
    sync = SyncVectorEnv([lambda: gym.make(maglev_gym.ENV_ID, max_episode_steps=limit, **kwargs)
                          for _ in range(n)], autoreset_mode=autoreset_mode)
    return vec, sync


def policy_actions(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Half the sub-envs under a stabilizing PD on the observation, half random (they crash)."""
    n = len(obs)
    a = rng.uniform(-1.3, 1.3, (n, 1))
    half = n // 2
    a[:half, 0] = 0.7 * obs[:half, 0] + 0.03 * obs[:half, 1]
    return a.astype(np.float32)


def assert_close(x, y, what: str) -> None:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    assert x.shape == y.shape, what
    np.testing.assert_array_equal(x, y, err_msg=what)  # bit for bit


def step_pair(vec, sync, actions: np.ndarray, t: int) -> tuple[np.ndarray, np.ndarray]:
    """Step both vector envs; every output equal (info where SyncVectorEnv's masks say).
    Returns SyncVectorEnv's observation and the sub-envs that ended."""
    obs_v, rew_v, term_v, trunc_v, info_v = vec.step(actions)
    obs_s, rew_s, term_s, trunc_s, info_s = sync.step(actions)
    assert_close(obs_v, obs_s, f"obs at {t}")
    assert_close(rew_v, rew_s, f"reward at {t}")
    np.testing.assert_array_equal(term_v, term_s, err_msg=f"terminated at {t}")
    np.testing.assert_array_equal(trunc_v, trunc_s, err_msg=f"truncated at {t}")
    assert_infos_equal(info_v, info_s, f"step {t}")
    return obs_s, term_s | trunc_s


def run_equivalence(steps: int, seed: int = 3, **kwargs) -> int:
    vec, sync = make_pair(**kwargs)
    obs_v, info_v = vec.reset(seed=seed)
    obs_s, info_s = sync.reset(seed=seed)
    assert_close(obs_v, obs_s, "reset obs")
    assert info_v.keys() == info_s.keys()
    for k in info_s:
        assert_close(info_v[k], info_s[k], f"reset info {k}")
    rng = np.random.default_rng(seed)
    ended = 0
    for t in range(steps):
        obs_s, done = step_pair(vec, sync, policy_actions(obs_s, rng), t)
        ended += int(np.count_nonzero(done))
    vec.close()
    sync.close()
    return ended


RANGED_HARMONIC = {"amplitude_n": (1000.0, 3000.0), "phase_rad": (0.0, 6.28),
                   "frequency_hz": (0.5, 5.0)}


@pytest.mark.parametrize("plant", ["nonlinear", "linear"])
@pytest.mark.parametrize("load, load_kwargs, extra", [
    ("steady", None, {}),
    ("harmonic", None, {"observe_disturbance": True}),
    ("harmonic", RANGED_HARMONIC, {"observe_disturbance": True, "observe_integral": True}),
    ("step", {"time_s": (0.0, 0.05), "magnitude_n": (-2000.0, 3000.0)}, {}),
    ("mixed", None, {"observe_integral": True}),
    ("none", None, {"initial_gap_offset_m": 0.0}),
])
def test_same_trajectories_as_single_envs(plant, load, load_kwargs, extra):
    ended = run_equivalence(150, plant=plant, load=load, load_kwargs=load_kwargs, **extra)
    assert ended >= N  # episodes ended (terminations and truncations): autoresets were covered


@pytest.mark.parametrize("kwargs", [
    {"plant": "nonlinear", "substeps": 3, "load": "harmonic", "load_kwargs": RANGED_HARMONIC},
    {"plant": "nonlinear", "dt_s": 0.0005, "params": {"mass_kg": 300.0},
     "initial_gap_offset_m": (-0.001, 0.0002)},
    {"plant": "linear", "reward_gap_scale_m": 0.001, "reward_effort_weight": 0.5},
])
def test_same_trajectories_with_other_options(kwargs):
    run_equivalence(80, **kwargs)


def test_same_trajectories_past_the_load_table_without_time_limit():
    # no time limit: the batched env grows its load table beyond its first 1024 steps
    vec, sync = make_pair(n=2, max_episode_steps=None, plant="linear", load="harmonic")
    obs_v, _ = vec.reset(seed=0)
    obs_s, _ = sync.reset(seed=0)
    for _ in range(1100):
        a = np.clip(0.7 * obs_s[:, :1] + 0.03 * obs_s[:, 1:2], -1, 1).astype(np.float32)
        obs_v, _, term_v, trunc_v, info_v = vec.step(a)
        obs_s, _, term_s, trunc_s, info_s = sync.step(a)
        assert not (term_s.any() or trunc_v.any())
    assert_close(info_v["gap_m"], info_s["gap_m"], "gap")
    assert_close(info_v["disturbance_n"], info_s["disturbance_n"], "disturbance")


def test_make_vec_returns_the_native_env():
    envs = gym.make_vec(maglev_gym.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, MaglevEMSVectorEnv)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert envs.num_envs == 3 and envs.max_episode_steps == maglev_gym.MAX_EPISODE_STEPS
    single = gym.make(maglev_gym.ENV_ID)
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space.shape == (3, 2) and envs.action_space.shape == (3, 1)
    obs, _ = envs.reset(seed=0)
    assert obs.dtype == np.float32 and envs.observation_space.contains(obs)


def test_next_step_autoreset_ignores_the_action():
    envs = MaglevEMSVectorEnv(num_envs=2, plant="linear", max_episode_steps=5)
    envs.reset(seed=1)
    zero = np.zeros((2, 1), np.float32)
    for _ in range(4):
        _, _, term, trunc, _ = envs.step(zero)
        assert not (term.any() or trunc.any())
    obs, _, term, trunc, info = envs.step(zero)
    assert trunc.all() and not term.any()
    last_obs = obs.copy()
    # the next step resets: two different actions give the same result
    states = []
    for a in (-1.0, 1.0):
        copy = MaglevEMSVectorEnv(num_envs=2, plant="linear", max_episode_steps=5)
        copy.reset(seed=1)
        for _ in range(5):
            copy.step(zero)
        states.append(copy.step(np.full((2, 1), a, np.float32)))
    (obs_a, rew_a, term_a, trunc_a, info_a), (obs_b, *_rest) = states
    np.testing.assert_array_equal(obs_a, obs_b)
    assert not np.array_equal(obs_a, last_obs)
    np.testing.assert_array_equal(rew_a, 0.0)
    assert not (term_a.any() or trunc_a.any())
    np.testing.assert_array_equal(info_a["time_s"], 0.0)
    np.testing.assert_array_equal(info_a["current_a"], envs.plant.operating_current_a)
    # then it runs again, from step 1
    _, _, _, _, info = copy.step(zero)
    np.testing.assert_allclose(info["time_s"], 0.001)


def test_termination_is_reported_then_reset():
    envs = MaglevEMSVectorEnv(num_envs=3, plant="nonlinear", initial_gap_offset_m=0.0)
    envs.reset(seed=0)
    down = np.full((3, 1), -1.0, np.float32)  # no current: the magnet drops away
    for _ in range(200):
        obs, rew, term, trunc, info = envs.step(down)
        if term.any():
            break
    assert term.all() and info["levitation_lost"].all() and not info["touchdown"].any()
    assert (info["gap_m"] >= envs.params.gap_max_m).all()
    obs, rew, term, trunc, info = envs.step(down)
    assert not term.any()
    np.testing.assert_array_equal(info["gap_m"], 0.01)


def test_seeding_is_deterministic_and_per_env():
    def rollout(seed):
        envs = MaglevEMSVectorEnv(num_envs=3, load="harmonic", load_kwargs=RANGED_HARMONIC,
                                  max_episode_steps=20)
        out = [envs.reset(seed=seed)[0]]
        for _ in range(45):
            out.append(envs.step(np.zeros((3, 1), np.float32))[0])
        return np.array(out)

    a, b, c = rollout(5), rollout(5), rollout(6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(a[:, 1], c[:, 0])  # sub-env j is seeded with seed + j
    envs = MaglevEMSVectorEnv(num_envs=3)
    envs.reset(seed=[7, None, 9])
    assert envs.np_random_seed[0] == 7 and envs.np_random_seed[2] == 9
    assert len(envs.np_random) == 3
    with pytest.raises(ValueError, match="seed"):
        envs.reset(seed=[1, 2])


def test_reset_mask_resets_only_the_masked_envs():
    envs = MaglevEMSVectorEnv(num_envs=3, plant="linear")
    envs.reset(seed=0)
    for _ in range(3):
        obs, *_ = envs.step(np.full((3, 1), 0.2, np.float32))
    mask = np.array([True, False, True])
    obs2, info = envs.reset(options={"reset_mask": mask, "gap_m": [0.011, 0.0, 0.009]})
    np.testing.assert_array_equal(obs2[1], obs[1])
    np.testing.assert_allclose(info["gap_m"][[0, 2]], [0.011, 0.009])
    np.testing.assert_array_equal(info["time_s"], [0.0, 0.003, 0.0])
    np.testing.assert_array_equal(info["_gap_m"], mask)


def test_info_arrays():
    envs = MaglevEMSVectorEnv(num_envs=5, observe_disturbance=True)
    _, info = envs.reset(seed=0)
    keep = info["gap_m"]
    saved = keep.copy()
    _, _, _, _, info = envs.step(np.ones((5, 1), np.float32))
    assert list(INFO_KEYS) == [k for k in info if not k.startswith("_")]
    for k in INFO_KEYS:
        assert info[k].shape == (5,)
        assert info["_" + k].all()
    for k in ("gap_constraint_violated", "current_saturated", "touchdown", "levitation_lost"):
        assert info[k].dtype == np.bool_
    assert info["current_saturated"].all()  # a = 1 asks for 61.75 A > 60 A
    np.testing.assert_array_equal(keep, saved)  # handed-out arrays are never changed later
    with pytest.raises(ValueError):
        info["gap_m"][0] = 1.0  # read-only: they are the env's state


def test_gymnasium_vector_wrappers_run_on_it():
    envs = gym.make_vec(maglev_gym.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point",
                        max_episode_steps=30)
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    envs = gym.wrappers.vector.NormalizeObservation(envs)
    envs.reset(seed=0)
    episodes = 0
    for _ in range(70):
        _, _, _, _, info = envs.step(np.zeros((4, 1), np.float32))
        episodes += int(info.get("_episode", np.zeros(4, bool)).sum())
    assert episodes >= 4


@pytest.mark.parametrize("kwargs, match", [
    ({"num_envs": 0}, "num_envs"),
    ({"num_envs": 2.5}, "num_envs"),
    ({"num_envs": True}, "num_envs"),
    ({"num_envs": 2, "max_episode_steps": 0}, "max_episode_steps"),
    ({"num_envs": 2, "plant": "quantum"}, "plant"),
    ({"num_envs": 2, "load": "steady", "load_kwargs": {"magnitude_n": 1e6}}, "holds at most"),
    ({"num_envs": 2, "render_mode": "human"}, "render_mode"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MaglevEMSVectorEnv(**kwargs)


def test_bad_step_and_reset_input():
    envs = MaglevEMSVectorEnv(num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros((2, 1)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        envs.step(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="finite"):
        envs.step(np.array([[np.inf], [0.0]]))
    with pytest.raises(ValueError, match="unknown reset option"):
        envs.reset(options={"gap": 0.01})
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(options={"reset_mask": np.array([1, 0])})
    with pytest.raises(ValueError, match="gap_m"):
        envs.reset(options={"gap_m": 0.05})


def test_render_gives_one_frame_per_env():
    envs = MaglevEMSVectorEnv(num_envs=2, render_mode="rgb_array")
    envs.reset(seed=0)
    frames = envs.render()
    assert len(frames) == 2 and frames[0].ndim == 3


# -- SB3 adapter -------------------------------------------------------------------------------
def test_sb3_adapter_matches_dummy_vec_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maglev_gym.envs.sb3_vec import make_sb3_vec_env

    kwargs = {"plant": "linear", "load": "harmonic", "load_kwargs": {"amplitude_n": (0.0, 3000.0)},
              "max_episode_steps": 50}
    ours = make_sb3_vec_env(N, seed=3, info_keys=("gap_m", "disturbance_n"), monitor=False,
                            **kwargs)
    ref = DummyVecEnv([lambda: gym.make(maglev_gym.ENV_ID, **kwargs) for _ in range(N)])
    ref.seed(3)
    obs_a, obs_b = ours.reset(), ref.reset()
    np.testing.assert_array_equal(obs_a, obs_b)
    rng = np.random.default_rng(0)
    dones = 0
    for t in range(160):
        actions = policy_actions(obs_b, rng)
        obs_a, rew_a, done_a, infos_a = ours.step(actions)
        obs_b, rew_b, done_b, infos_b = ref.step(actions)
        np.testing.assert_array_equal(obs_a, obs_b, err_msg=f"obs at {t}")
        np.testing.assert_array_equal(rew_a, rew_b)
        np.testing.assert_array_equal(done_a, done_b)
        assert rew_a.dtype == np.float32 and len(infos_a) == N
        for ia, ib in zip(infos_a, infos_b):
            assert ("terminal_observation" in ia) == ("terminal_observation" in ib)
            if "terminal_observation" in ib:
                np.testing.assert_array_equal(ia["terminal_observation"], ib["terminal_observation"])
                assert ia["TimeLimit.truncated"] == ib["TimeLimit.truncated"]
            assert ia["gap_m"] == ib["gap_m"] and ia["disturbance_n"] == ib["disturbance_n"]
        dones += int(done_b.sum())
    assert dones >= N
    assert ours.get_attr("render_mode") == [None] * N
    assert ours.env_is_wrapped(gym.Wrapper) == [False] * N


def test_sb3_ppo_trains_on_the_adapter():
    """No glue: PPO logs episode statistics and evaluate_policy runs without warnings."""
    pytest.importorskip("stable_baselines3")
    import warnings

    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize

    from maglev_gym.envs.sb3_vec import make_sb3_vec_env

    venv = VecNormalize(make_sb3_vec_env(8, seed=0, plant="linear", max_episode_steps=100))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, device="cpu", seed=0)
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512
    assert len(model.ep_info_buffer) > 0 and "r" in model.ep_info_buffer[0]  # ep_rew_mean
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (8, 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mean, _ = evaluate_policy(model, make_sb3_vec_env(4, seed=1, plant="linear",
                                                          max_episode_steps=50),
                                  n_eval_episodes=4)
    assert 0.0 <= mean <= 50.0


def test_sb3_adapter_rejects_other_envs():
    pytest.importorskip("stable_baselines3")
    from maglev_gym.envs.sb3_vec import MaglevSB3VecEnv

    with pytest.raises(ValueError, match="MaglevEMSVectorEnv"):
        MaglevSB3VecEnv(gym.make(maglev_gym.ENV_ID))
    with pytest.raises(ValueError, match="info key"):
        MaglevSB3VecEnv(MaglevEMSVectorEnv(num_envs=2), info_keys=("nope",))


def assert_infos_equal(info_v: dict, info_s: dict, what: str) -> None:
    """Equal keys; equal values wherever SyncVectorEnv's mask says an entry is there."""
    assert info_v.keys() == info_s.keys(), what
    for k, value in info_s.items():
        if k == "final_obs":
            for j, obs in enumerate(value):
                assert (obs is None) == (info_v[k][j] is None), f"{what}: final_obs {j}"
                if obs is not None:
                    assert_close(info_v[k][j], obs, f"{what}: final_obs {j}")
        elif isinstance(value, dict):
            assert_infos_equal(info_v[k], value, f"{what}: {k}")
        elif k.startswith("_"):
            np.testing.assert_array_equal(info_v[k], value, err_msg=f"{what}: {k}")
        else:
            mask = info_s["_" + k]
            assert_close(info_v[k][mask], value[mask], f"{what}: {k}")


@pytest.mark.parametrize("mode", list(AutoresetMode))
@pytest.mark.parametrize("kwargs", [{"plant": "nonlinear"},
                                    {"plant": "linear", "load": "mixed", "observe_integral": True,
                                     "sensor": {"gap_noise_std_m": 1e-5}}])
def test_each_autoreset_mode_matches_sync_vector_env(mode, kwargs):
    vec, sync = make_pair(autoreset_mode=mode, max_episode_steps=40, **kwargs)
    assert vec.autoreset_mode is mode and vec.metadata["autoreset_mode"] is mode
    obs_v, info_v = vec.reset(seed=11)
    obs_s, info_s = sync.reset(seed=11)
    assert_close(obs_v, obs_s, "reset obs")
    assert_infos_equal(info_v, info_s, "reset")
    rng = np.random.default_rng(0)
    ended = 0
    for t in range(120):
        actions = policy_actions(obs_s, rng)
        obs_s, done = step_pair(vec, sync, actions, t)
        ended += int(done.sum())
        if mode is AutoresetMode.DISABLED and done.any():
            with pytest.raises(RuntimeError, match="reset_mask"):
                vec.step(actions)
            obs_v, info_v = vec.reset(options={"reset_mask": done})
            obs_s, info_s = sync.reset(options={"reset_mask": done})
            assert_close(obs_v, obs_s, f"masked reset obs at {t}")
            assert_infos_equal(info_v, info_s, f"masked reset at {t}")
    assert ended >= 4


def test_bad_autoreset_mode_is_refused():
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        MaglevEMSVectorEnv(num_envs=2, autoreset_mode="sometimes")


def test_registry_groups_the_env_under_its_own_name():
    text = gym.pprint_registry(disable_print=True)
    block = text[text.index("===== MaglevEMS ====="):]
    assert "MaglevEMS-v0" in block.split("\n\n")[0]


def test_sb3_subproc_workers_that_never_imported_maglev_gym():
    """``"maglev_gym:MaglevEMS-v0"`` imports the package in each worker (forkserver/spawn)."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = SubprocVecEnv([lambda: gym.make("maglev_gym:MaglevEMS-v0", plant="linear")
                          for _ in range(2)], start_method="spawn")
    try:
        venv.seed(0)
        obs = venv.reset()
        obs, rewards, dones, infos = venv.step(np.zeros((2, 1), np.float32))
        assert obs.shape == (2, 2) and rewards.shape == (2,)
    finally:
        venv.close()


def test_torchrl_wraps_both_envs_without_glue():
    """TorchRL (optional test extra): check_env_specs on the single and the batched env (its
    vector wrapper needs SAME_STEP or DISABLED autoreset), and its info reader on numpy info."""
    pytest.importorskip("torchrl")
    import torch
    from torchrl.data import Categorical, Unbounded
    from torchrl.envs import GymWrapper
    from torchrl.envs.libs.gym import default_info_dict_reader
    from torchrl.envs.utils import check_env_specs

    torch.set_num_threads(1)
    check_env_specs(GymWrapper(gym.make(maglev_gym.ENV_ID)))
    keys = ["gap_m", "current_a", "touchdown"]
    single = GymWrapper(gym.make(maglev_gym.ENV_ID))
    single.set_info_dict_reader(default_info_dict_reader(keys))  # reads info[k].dtype
    rollout = single.rollout(20, break_when_any_done=False)
    assert rollout["next", "gap_m"].dtype == torch.float64
    assert rollout["next", "touchdown"].dtype == torch.bool
    # with the info specs given (TorchRL's unspecified default is float32), the checker passes
    spec = {"gap_m": Unbounded(shape=(), dtype=torch.float64),
            "current_a": Unbounded(shape=(), dtype=torch.float64),
            "touchdown": Categorical(2, shape=(), dtype=torch.bool)}
    single = GymWrapper(gym.make(maglev_gym.ENV_ID))
    single.set_info_dict_reader(default_info_dict_reader(keys, spec=spec))
    check_env_specs(single)
    for mode in (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
        batched = GymWrapper(gym.make_vec(maglev_gym.ENV_ID, num_envs=4, autoreset_mode=mode,
                                          vectorization_mode="vector_entry_point"))
        check_env_specs(batched)
        rollout = batched.rollout(120, break_when_any_done=False)  # episodes end and restart
        assert rollout.batch_size == torch.Size([4, 120])
        assert bool(rollout["next", "done"].any())
