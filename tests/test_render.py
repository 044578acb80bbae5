"""Rendering honest about time: render_fps is the control rate, and a real-time video of a
1 s episode lasts 1 s."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import maglev_gym
from maglev_gym.envs.render import RecordRealTimeVideo


def test_render_fps_is_the_control_rate():
    assert gym.make(maglev_gym.ENV_ID).metadata["render_fps"] == 1000
    assert gym.make(maglev_gym.ENV_ID, dt_s=0.002).metadata["render_fps"] == 500
    envs = gym.make_vec(maglev_gym.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert envs.metadata["render_fps"] == 1000


@pytest.mark.parametrize("fps, every", [(50, 20), (25, 40), (1000, 1)])
def test_real_time_recorder_keeps_every_kth_frame(tmp_path, fps, every):
    pytest.importorskip("moviepy")
    env = RecordRealTimeVideo(gym.make(maglev_gym.ENV_ID, render_mode="rgb_array",
                                       max_episode_steps=1000), str(tmp_path / "videos"), fps=fps)
    assert env.frame_every == every and env.frames_per_sec == 1000 / every
    env.close()


def test_a_recorded_one_second_episode_gives_a_one_second_video(tmp_path):
    pytest.importorskip("moviepy")
    from moviepy import VideoFileClip

    env = RecordRealTimeVideo(gym.make(maglev_gym.ENV_ID, render_mode="rgb_array",
                                       initial_gap_offset_m=0.0, max_episode_steps=1000),
                              str(tmp_path / "videos"), fps=50, episode_trigger=lambda e: e == 0)
    obs, _ = env.reset(seed=0)
    spec = env.unwrapped.control_spec
    frames = 0
    for _ in range(1000):  # 1 s at 1 kHz under a PD law: the episode is truncated at 1 s
        x = spec.observation.decode(obs)
        action = spec.current_to_action(spec.operating_current_a + 7000.0 * x["gap_error"]
                                        + 800.0 * x["gap_rate"])
        obs, _, terminated, truncated, _ = env.step(action)
        frames += 1
        if terminated or truncated:
            break
    assert truncated and frames == 1000
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    clip = VideoFileClip(str(video))
    try:
        assert clip.fps == pytest.approx(50.0)
        assert clip.duration == pytest.approx(1.0, abs=0.05)
        frame = clip.get_frame(0.5)
        assert frame.shape[2] == 3 and np.asarray(frame).std() > 0
    finally:
        clip.close()


def test_bad_video_rate_is_refused(tmp_path):
    pytest.importorskip("moviepy")
    with pytest.raises(ValueError, match="fps must be an integer"):
        RecordRealTimeVideo(gym.make(maglev_gym.ENV_ID, render_mode="rgb_array"), str(tmp_path),
                            fps=5000)
