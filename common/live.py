"""What the live tools share (scripts/steer.py, scripts/demonstrate.py): a timed key script that
stands in for a person's keys, and the MuJoCo passive viewer run in real time.

A tool keeps its own state in a session whose tick(actions) runs one learning step (40 ms);
headless, the key script's actions reach the same tick at their times (`due`), live, the viewer's
keys do, through the tool's key map. So a headless test drives the live path's logic.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Callable

from common.io import StageError


def parse_keys(text: str, example: str = "2.0:z1=strong") -> list[tuple[float, str]]:
    """'2.0:z1=strong; 8.0:z2=fast' -> [(2.0, 'z1=strong'), (8.0, 'z2=fast')] (sorted by time;
    actions at one time keep their order)."""
    out = []
    for part in filter(None, (p.strip() for p in text.split(";"))):
        t, sep, action = part.partition(":")
        try:
            t = float(t)
        except ValueError:
            sep = ""
        if not sep or not action.strip() or not t >= 0:
            raise StageError(f"bad key {part!r}: expected TIME:ACTION with TIME >= 0 s, e.g. {example}")
        out.append((t, action.strip()))
    return sorted(out, key=lambda e: e[0])


def due(events: list[tuple[float, str]], period_s: float) -> dict[int, list[str]]:
    """The key script's actions by the tick (of period_s) at which they act."""
    out: dict[int, list[str]] = {}
    for t, a in events:
        out.setdefault(int(round(t / period_s)), []).append(a)
    return out


def set_camera(cam, camera: dict) -> None:
    """Point an MjvCamera as common/sim/render.py CAMERA does (lookat, distance, azimuth, elevation)."""
    cam.lookat[:] = camera["lookat"]
    cam.distance, cam.azimuth, cam.elevation = camera["distance"], camera["azimuth"], camera["elevation"]


def run_viewer(m, d, keymap: dict[int, str], step: Callable, overlay: Callable[[], tuple[str, str]],
               period_s: float, camera: dict, plain: bool = False) -> None:
    """The passive viewer in real time. Each period: the keys pressed since the last one (GLFW key
    codes, mapped by keymap; others are ignored), then step(actions, viewer) under the viewer's
    lock (it returns False to end the run), the overlay (left: names, right: values) and a sync,
    which also applies the viewer's mouse perturbation to d.xfrc_applied. Ends when the window
    closes or step says so. plain: no shadows, reflections or skybox (the sync waits for the
    frame, and software GL, as under Xvfb, draws one in about 100 ms with them: slower than real
    time; common/sim/render.py measured 136 ms against 17 ms)."""
    import mujoco
    import mujoco.viewer

    keys: queue.Queue = queue.Queue()
    before = set(threading.enumerate())
    with mujoco.viewer.launch_passive(m, d, key_callback=keys.put,
                                      show_left_ui=False, show_right_ui=False) as viewer:
        set_camera(viewer.cam, camera)
        if plain:
            from common.sim.render import SLOW_FLAGS
            with viewer.lock():
                for flag in SLOW_FLAGS:
                    viewer.user_scn.flags[flag] = False
        next_t = time.perf_counter()
        while viewer.is_running():
            actions = []
            while not keys.empty():
                code = keys.get()
                if code in keymap:
                    actions.append(keymap[code])
            with viewer.lock():
                go_on = step(actions, viewer)
            left, right = overlay()
            viewer.set_texts((mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT,
                              left, right))
            viewer.sync()
            if not go_on:
                break
            next_t += period_s
            lag = next_t - time.perf_counter()
            if lag > 0:
                time.sleep(lag)
            elif lag < -0.5:  # slower than real time: do not try to catch up
                next_t = time.perf_counter()
    # Leaving the block only asks the viewer's (daemon) thread to exit. Wait for it: otherwise GLFW's
    # atexit glfw.terminate() can run on this thread while that one still renders, which aborted or
    # segfaulted the process in about one run in three under Xvfb (CI, 2026-12-16).
    for t in set(threading.enumerate()) - before:
        t.join(timeout=10.0)
