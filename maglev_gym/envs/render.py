"""An rgb_array drawing of track, magnet and air gap (numpy only, no display needed), and a
video recorder that plays in real time.

The envs render one frame per control period, so their ``metadata["render_fps"]`` is the control
rate (1000 at the paper's 1 ms). Gymnasium's ``RecordVideo`` then writes an honest-time video of
1000 frames per second of simulation (and keeps them all in memory: about 230 kB a frame).
``RecordRealTimeVideo`` keeps every k-th frame instead (k = control rate / ``fps``), so the video
plays in real time at a frame rate players handle, with k times less memory:

>>> env = RecordRealTimeVideo(gym.make("MaglevEMS-v0", render_mode="rgb_array"), "videos")
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import RecordVideo

WIDTH, HEIGHT = 320, 240
_TRACK, _MAGNET, _COIL, _OK, _BAD, _BG = (
    (90, 90, 100), (40, 90, 190), (200, 120, 40), (60, 170, 80), (210, 50, 50), (245, 245, 245))


def draw_magnet(gap_m: float, reference_gap_m: float, gap_max_m: float, band_m: float,
                disturbance_n: float, load_scale_n: float = 10_000.0) -> np.ndarray:
    """Return an (HEIGHT, WIDTH, 3) uint8 image; the gap is drawn to scale (1 px = 0.1 mm).

    The track sits at the top; the magnet hangs below it at the current gap. A bar on the left
    shows the gap against the reference (green inside the operational band, red outside), and
    an arrow-shaped bar under the magnet shows the disturbance force (downward positive).
    """
    img = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
    img[:] = _BG
    px_per_m = 1e4
    track_bottom = 40
    img[10:track_bottom, 40:WIDTH - 20] = _TRACK
    gap_px = int(np.clip(gap_m, 0.0, gap_max_m * 1.2) * px_per_m)
    top = track_bottom + gap_px
    img[top:top + 60, 80:WIDTH - 60] = _MAGNET
    img[top + 15:top + 45, 100:WIDTH - 80] = _COIL
    ref = track_bottom + int(reference_gap_m * px_per_m)
    img[ref, 40:WIDTH - 20] = (0, 0, 0)
    colour = _OK if abs(gap_m - reference_gap_m) <= band_m else _BAD
    img[track_bottom:top, 20:32] = colour
    load_px = int(np.clip(disturbance_n / load_scale_n, -1.0, 1.0) * 60)
    mid = WIDTH // 2
    y0 = min(HEIGHT - 1, top + 70)
    if load_px > 0:
        img[y0:min(HEIGHT, y0 + load_px), mid - 4:mid + 4] = _BAD
    elif load_px < 0:
        img[max(0, top - 2 + load_px):top - 2, mid - 4:mid + 4] = _OK
    return img


def check_render_mode(render_mode: str | None, allowed: list[str]) -> None:
    """ValueError unless ``render_mode`` is None or one of ``allowed``."""
    if render_mode is not None and render_mode not in allowed:
        raise ValueError(f"render_mode must be None or one of {allowed}, got {render_mode!r}")


def control_rate_hz(dt_s: float) -> int:
    """Frames per second of one frame per control period (``render_fps``)."""
    return max(1, round(1.0 / dt_s))


class RecordRealTimeVideo(RecordVideo):
    """``gymnasium.wrappers.RecordVideo`` that records every k-th control period so the video
    plays in real time at ``fps`` frames per second (k = the env's ``render_fps`` / ``fps``,
    rounded; the video's frame rate is ``render_fps / k``). Other arguments as ``RecordVideo``
    (it needs ``moviepy``: ``pip install "maglev-gym[video]"``)."""

    def __init__(self, env: gym.Env, video_folder: str, fps: int = 50, **kwargs: Any) -> None:
        rate = env.metadata.get("render_fps", 1000)
        if not isinstance(fps, int) or isinstance(fps, bool) or not 1 <= fps <= rate:
            raise ValueError(f"fps must be an integer in [1, {rate}] (the control rate), "
                             f"got {fps!r}")
        self.frame_every = max(1, round(rate / fps))
        super().__init__(env, video_folder, fps=rate / self.frame_every, **kwargs)
        self._periods = 0

    def start_recording(self, video_name: str) -> None:
        """Start a recording; its first frame is the next one captured."""
        super().start_recording(video_name)
        self._periods = 0

    def _capture_frame(self) -> None:
        if self._periods % self.frame_every == 0:
            super()._capture_frame()
        self._periods += 1
