"""Headless snapshots of recorded episodes (MuJoCo's renderer; MUJOCO_GL=egl on a server)."""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from common import robot
from common.io import save_figure


def render_states(task: str, ep: dict, indices, path: Path, titles=None) -> Path:
    """Render the follower and the object at the given sample indices side by side into a PNG."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    scene = robot.build_scene(task, with_leader=False)
    m, d = scene.model, scene.data
    cam = mujoco.MjvCamera()
    cam.lookat[:] = (0.25, 0.0, 0.08)
    cam.distance, cam.azimuth, cam.elevation = 0.8, 200.0, -30.0
    frames = []
    with mujoco.Renderer(m, 360, 480) as r:
        for i in indices:
            d.qpos[:8] = ep["state"][i, :8]
            d.qpos[scene.obj_qadr:scene.obj_qadr + 3] = ep["object_pos"][i]
            mujoco.mj_forward(m, d)
            r.update_scene(d, camera=cam)
            frames.append(r.render().copy())
    fig, axes = plt.subplots(1, len(frames), figsize=(4 * len(frames), 3.2))
    for k, (ax, img) in enumerate(zip(np.atleast_1d(axes), frames)):
        ax.imshow(img)
        ax.axis("off")
        t = ep["time_s"][indices[k]]
        ax.set_title(titles[k] if titles else f"t = {t:.1f} s", fontsize=9)
    return save_figure(path, fig)
