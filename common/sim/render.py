"""Headless pictures of recorded episodes (MuJoCo's renderer; MUJOCO_GL=egl on a server): still
frames side by side (PNG) and short videos (MP4, through imageio-ffmpeg's bundled ffmpeg)."""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from common.sim import robot
from common.io import pyplot, save_figure
from common.paper import LEARNING_PERIOD_S

CAMERA = dict(lookat=(0.25, 0.0, 0.08), distance=0.8, azimuth=200.0, elevation=-30.0)
# Shadows, reflections and the skybox are what make software EGL slow: 136 ms a frame with them,
# 17 ms without (320x240, measured on the 2-core machine); videos go without them.
SLOW_FLAGS = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
              mujoco.mjtRndFlag.mjRND_SKYBOX)
VIDEO_SIZE = (240, 320)  # height, width
VIDEO_EVERY = 2  # every 2nd 25 Hz sample: 12.5 frames per second, played in real time


class EpisodeRenderer:
    """Draws an episode's recorded follower joints and object position, one sample at a time."""

    def __init__(self, task: str, height: int, width: int, fast: bool = False):
        self.scene = robot.build_scene(task, with_leader=False)
        self.cam = mujoco.MjvCamera()
        self.cam.lookat[:] = CAMERA["lookat"]
        self.cam.distance, self.cam.azimuth = CAMERA["distance"], CAMERA["azimuth"]
        self.cam.elevation = CAMERA["elevation"]
        self.fast = fast
        self.renderer = mujoco.Renderer(self.scene.model, height, width)

    def frame(self, ep: dict, i: int) -> np.ndarray:
        m, d, oq = self.scene.model, self.scene.data, self.scene.obj_qadr
        d.qpos[:8] = ep["state"][i, :8]
        d.qpos[oq:oq + 3] = ep["object_pos"][i]
        mujoco.mj_forward(m, d)
        self.renderer.update_scene(d, camera=self.cam)
        if self.fast:
            for flag in SLOW_FLAGS:
                self.renderer.scene.flags[flag] = False
        return self.renderer.render().copy()

    def __enter__(self) -> "EpisodeRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.renderer.close()


def render_states(task: str, ep: dict, indices, path: Path, titles=None) -> Path:
    """Render the follower and the object at the given sample indices side by side into a PNG."""
    plt = pyplot()
    with EpisodeRenderer(task, 360, 480) as r:
        frames = [r.frame(ep, i) for i in indices]
    fig, axes = plt.subplots(1, len(frames), figsize=(4 * len(frames), 3.2))
    for k, (ax, img) in enumerate(zip(np.atleast_1d(axes), frames)):
        ax.imshow(img)
        ax.axis("off")
        t = ep["time_s"][indices[k]]
        ax.set_title(titles[k] if titles else f"t = {t:.1f} s", fontsize=9)
    return save_figure(path, fig)


def write_video(task: str, ep: dict, path: Path, caption: str, overlay=None) -> Path:
    """An MP4 of the episode in real time with the caption, the time and z_cmd drawn on it.

    overlay: optional callable, sample index -> lines drawn under the caption instead of the
    time and z_cmd line (scripts/steer.py: z_cmd, its level, the live feature, success)."""
    import imageio_ffmpeg
    from PIL import Image, ImageDraw

    height, width = VIDEO_SIZE
    fps = 1.0 / (LEARNING_PERIOD_S * VIDEO_EVERY)
    z = np.asarray(ep.get("z_cmd", np.zeros((0, 3))))
    tmp = path.with_name(f".{path.name}.partial.mp4")
    writer = imageio_ffmpeg.write_frames(str(tmp), (width, height), fps=fps, codec="libx264",
                                         quality=6, macro_block_size=8, ffmpeg_log_level="error")
    writer.send(None)
    try:
        with EpisodeRenderer(task, height, width, fast=True) as r:
            for i in range(0, len(ep["time_s"]), VIDEO_EVERY):
                img = Image.fromarray(r.frame(ep, i))
                draw = ImageDraw.Draw(img)
                if overlay is not None:
                    lines = list(overlay(i))
                else:
                    line = f"t = {ep['time_s'][i]:5.2f} s"
                    if len(z):
                        zi = z[min(i, len(z) - 1)]
                        line += "   z_cmd = (" + ", ".join(f"{v:+.0f}" for v in zi) + ")"
                    lines = [line]
                draw.rectangle((0, 0, width, 13 + 11 * len(lines)), fill=(0, 0, 0))
                draw.text((4, 1), caption, fill=(255, 255, 255))
                for k, line in enumerate(lines):
                    draw.text((4, 12 + 11 * k), line, fill=(255, 255, 0))
                writer.send(np.ascontiguousarray(np.asarray(img)))
    finally:
        writer.close()
    os.replace(tmp, path)
    return path
