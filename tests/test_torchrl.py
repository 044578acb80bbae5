"""MaglevEMS-v0 through the wrapper libraries' ordinary entry points (TorchRL's GymEnv, SB3's
make_vec_env, rl_zoo3's env factory), and the Gymnasium-standard keywords they may pass."""

import importlib.util
import inspect
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import maglev_gym
from maglev_gym.envs.options import GYMNASIUM_KEYWORDS, EnvOptions, UnknownOptionError
from maglev_gym.envs.single import MaglevEMSEnv


def _repeated(env_kwargs, actions, repeat, seed):
    """Independent action repeat on a plain gym.make env: rewards summed over each repeat."""
    env = gym.make(maglev_gym.ENV_ID, **env_kwargs)
    obs, _ = env.reset(seed=seed)
    out = []
    for a in actions:
        total = 0.0
        for _ in range(repeat):
            obs, r, term, trunc, _ = env.step(np.asarray(a, dtype=np.float32))
            total += r
            if term or trunc:
                break
        out.append((obs.copy(), total))
    return out


def test_torchrl_gymenv_by_id_passes_check_env_specs():
    pytest.importorskip("torchrl")
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(maglev_gym.ENV_ID)  # passes frameskip=1: refused by the env, done by TorchRL
    check_env_specs(env)
    assert env.wrapper_frame_skip == 1
    env = GymEnv(maglev_gym.ENV_ID, plant="linear", load="harmonic", observe_integral=True)
    check_env_specs(env)
    assert env.observation_spec["observation"].shape == (3,)


@pytest.mark.parametrize("frame_skip", [1, 3])
def test_torchrl_frame_skip_equals_repeating_the_action(frame_skip):
    pytest.importorskip("torchrl")
    import torch
    from tensordict import TensorDict
    from torchrl.envs import GymEnv

    # a start at 10 mm and a fixed load: the episode does not depend on the seed
    kwargs = dict(plant="linear", load="step", load_kwargs={"time_s": 0.002},
                  initial_gap_offset_m=0.0)
    env = GymEnv(maglev_gym.ENV_ID, frame_skip=frame_skip, **kwargs)
    assert env.wrapper_frame_skip == frame_skip  # the env refused frameskip; TorchRL repeats
    env.reset()
    actions = [[0.3], [-0.2], [0.1], [0.0]]
    got = []
    for a in actions:
        td = TensorDict({"action": torch.tensor(a, dtype=torch.float32)}, batch_size=[])
        td = env.step(td)["next"]
        got.append((td["observation"].numpy(), float(td["reward"])))
    want = _repeated(kwargs, actions, frame_skip, seed=0)
    for (obs_t, r_t), (obs_w, r_w) in zip(got, want):
        np.testing.assert_allclose(obs_t, obs_w, rtol=0, atol=0)
        assert r_t == pytest.approx(r_w, rel=1e-6)  # TorchRL sums in float32


@pytest.mark.parametrize("name", sorted(GYMNASIUM_KEYWORDS) + ["speed"])
def test_standard_keywords_are_refused_with_one_line(name):
    for make in (lambda: gym.make(maglev_gym.ENV_ID, **{name: 1}),
                 lambda: MaglevEMSEnv(**{name: 1})):
        with pytest.raises(UnknownOptionError) as exc:
            make()
        err = exc.value
        assert isinstance(err, ValueError) and isinstance(err, TypeError)
        text = str(err)
        assert "\n" not in text
        assert f"got an unexpected keyword argument '{name}'" in text  # what TorchRL looks for
        assert "allowed: ['plant'" in text
        if name in GYMNASIUM_KEYWORDS:
            assert GYMNASIUM_KEYWORDS[name] in text


def test_render_mode_is_honoured_and_the_signature_lists_the_options():
    env = gym.make(maglev_gym.ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    plain = gym.make(maglev_gym.ENV_ID)
    plain.reset(seed=0)
    assert plain.render() is None
    with pytest.raises(ValueError, match="render_mode"):
        gym.make(maglev_gym.ENV_ID, render_mode="ansi")
    params = inspect.signature(MaglevEMSEnv).parameters
    assert list(params) == ["render_mode", *EnvOptions.names()]
    defaults = EnvOptions()
    for name in EnvOptions.names():
        assert params[name].kind is inspect.Parameter.KEYWORD_ONLY
        assert params[name].default == getattr(defaults, name)


def test_sb3_make_vec_env_by_id():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.env_util import make_vec_env

    check_env(gym.make(maglev_gym.ENV_ID))
    vec = make_vec_env(maglev_gym.ENV_ID, n_envs=2, seed=5, env_kwargs={"plant": "linear"})
    assert vec.get_attr("render_mode") == ["rgb_array", "rgb_array"]  # SB3's default, honoured
    obs = vec.reset()
    for j in range(2):  # SB3 seeds sub-env j with seed + j
        want, _ = gym.make(maglev_gym.ENV_ID, plant="linear").reset(seed=5 + j)
        np.testing.assert_array_equal(obs[j], want)
    obs, reward, done, info = vec.step(np.zeros((2, 1), dtype=np.float32))
    assert obs.shape == (2, 2) and reward.shape == (2,) and not done.any()
    with pytest.raises(UnknownOptionError, match="frameskip"):
        make_vec_env(maglev_gym.ENV_ID, n_envs=1, env_kwargs={"frameskip": 2})


def test_rl_zoo3_builds_the_env_by_id():
    # in a subprocess: importing rl_zoo3 patches gymnasium's TimeLimit for the process (so
    # find_spec, not importorskip, which would import it here and break later tests' infos)
    if importlib.util.find_spec("rl_zoo3") is None:
        pytest.skip("rl_zoo3 is not installed")
    code = (
        "import maglev_gym, numpy as np\n"
        "from rl_zoo3.utils import create_test_env\n"
        "env = create_test_env('MaglevEMS-v0', n_envs=2, seed=3, hyperparams={}, should_render=False,\n"
        "                      env_kwargs={'plant': 'linear', 'load': 'harmonic'})\n"
        "obs = env.reset()\n"
        "obs, r, done, info = env.step(np.zeros((2, 1), dtype=np.float32))\n"
        "print(obs.shape, r.shape, bool(done.any()))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().splitlines()[-1] == "(2, 2) (2,) False"
