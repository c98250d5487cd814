"""Helpers shared by the tests that run a stage as a user would: by subprocess."""

import contextlib
import os
import select
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_stage(stage: str, *args: str) -> subprocess.CompletedProcess:
    """`python <stage>.py args...` from the repository root, headless and on one thread."""
    env = dict(os.environ, MUJOCO_GL="egl", OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, f"{stage}.py", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


def one_line_error(proc: subprocess.CompletedProcess) -> str:
    """The stage refused its input as the stages do: exit 2, one line on stderr, no traceback."""
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


X_TOOLS = ("Xvfb", "xdotool", "xwd")
NO_X_TOOLS = ("needs Xvfb, xdotool and xwd (apt-get install -y xvfb xdotool x11-apps; "
              ".ci/run installs them where apt-get can)")


def have_x_tools() -> bool:
    import shutil
    return all(shutil.which(t) for t in X_TOOLS)


def _display_base() -> int:
    """A display-number range of this test process's own: under pytest-xdist the two window tests
    run on different workers, and two servers that take turns on one number can interfere (the
    one shutting down can remove the socket file the one starting has just bound: the likely cause
    of a CI failure, "X11: Failed to open display :0")."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    return 20 + 10 * index


@contextlib.contextmanager
def xvfb(size: str = "800x600x24", timeout_s: float = 30.0, attempts: int = 5):
    """A virtual X display for a window test: yields the environment to run clients with
    (DISPLAY set, MUJOCO_GL=glfw). Each try takes the next free number of this process's range,
    waits until the server says it is ready (Xvfb writes the number to -displayfd only once it
    accepts clients, so no fixed sleep can be too short), and checks that a client connects."""
    tried, proc, why = [], None, "every number of its range is locked"
    for number in range(_display_base(), _display_base() + 10):
        if len(tried) == attempts:
            break
        if Path(f"/tmp/.X{number}-lock").exists():
            continue
        tried.append(number)
        proc, why = _start_xvfb(number, size, timeout_s)
        if proc is not None:
            break
    if proc is None:
        raise RuntimeError(f"Xvfb did not start on displays {tried}: {why}")
    try:
        yield dict(os.environ, DISPLAY=f":{number}", MUJOCO_GL="glfw", PYTHONPATH=str(ROOT),
                   OMP_NUM_THREADS="1")
    finally:
        _stop(proc)


def _start_xvfb(number: int, size: str, timeout_s: float):
    """(the server, "") once display :number accepts a client, else (None, why)."""
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(["Xvfb", f":{number}", "-displayfd", str(write_fd), "-screen", "0", size,
                             "-nolisten", "tcp"], pass_fds=(write_fd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    os.close(write_fd)
    try:
        said = b""
        deadline = time.monotonic() + timeout_s
        while not said.endswith(b"\n"):
            ready, _, _ = select.select([read_fd], [], [], max(deadline - time.monotonic(), 0))
            chunk = os.read(read_fd, 64) if ready else b""
            if not chunk:  # timed out, or Xvfb exited without a display
                _stop(proc)
                return None, proc.stderr.read().decode()[-500:]
            said += chunk
    finally:
        os.close(read_fd)
    probe = subprocess.run(["xdotool", "getdisplaygeometry"], capture_output=True, text=True,
                           env=dict(os.environ, DISPLAY=f":{number}"))
    if probe.returncode != 0:
        _stop(proc)
        return None, f"a client could not connect to :{number}: {probe.stderr.strip()[-300:]}"
    return proc, ""


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
    proc.wait()


def find_window(env: dict, name: str, proc: subprocess.Popen, timeout_s: float = 60.0) -> str:
    """The X window id of the first window whose title contains name, once the client has
    opened it; AssertionError with the client's output if it exits or times out first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        win = subprocess.run(["xdotool", "search", "--name", name], env=env,
                             capture_output=True, text=True).stdout.split()
        if win:
            return win[0]
        time.sleep(0.2)
    out = proc.communicate(timeout=10)[0] if proc.poll() is not None else ""
    raise AssertionError(f"no {name!r} window: {out[-2000:] if out else 'timed out'}")


@contextlib.contextmanager
def viewer_client(argv: list[str], env: dict, settle_s: float = 1.0):
    """`python argv...` as a viewer client under Xvfb (env from xvfb()): yields the process once
    its window is up, `settle_s` later, and focused; killed if the test ends before it exits."""
    proc = subprocess.Popen([sys.executable, *argv], env=env, cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        win = find_window(env, "MuJoCo", proc)
        time.sleep(settle_s)
        subprocess.run(["xdotool", "windowfocus", win], env=env, check=True)
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def press(env: dict, *keys: str, pause_s: float = 0.3) -> None:
    """xdotool key presses, one after another, `pause_s` apart."""
    for key in keys:
        subprocess.run(["xdotool", "key", key], env=env, check=True)
        time.sleep(pause_s)


def screen(env: dict) -> bytes:
    """The whole X screen as an XWD image."""
    return subprocess.run(["xwd", "-root", "-silent"], env=env, capture_output=True, check=True).stdout


def exited_cleanly(proc: subprocess.Popen, timeout_s: float = 60.0) -> str:
    """The client's output once it has exited; AssertionError with its tail unless it exited 0."""
    out = proc.communicate(timeout=timeout_s)[0]
    assert proc.returncode == 0, out[-2000:]
    return out


def xwd_image(data: bytes):
    """An XWD screenshot (ZPixmap, 24 or 32 bits per pixel, masks ff0000/ff00/ff) as (H, W, 3)."""
    import numpy as np
    h = np.frombuffer(data[:100], ">u4")
    header, width, height, order, bpp, bpl, ncolors = h[0], h[4], h[5], h[7], h[11], h[12], h[19]
    assert bpp in (24, 32), f"{bpp} bits per pixel"
    raw = np.frombuffer(data[header + 12 * ncolors:], np.uint8, count=height * bpl).reshape(height, bpl)
    px = raw[:, :width * (bpp // 8)].reshape(height, width, bpp // 8)
    rgb = px[..., [2, 1, 0]] if order == 0 else px[..., -3:]  # LSB first: b, g, r(, pad)
    return np.ascontiguousarray(rgb)


def saved_screenshot(data: bytes, path: Path):
    """The XWD screenshot as an image, saved to path (PNG); fails on a blank frame."""
    import numpy as np
    from PIL import Image
    img = xwd_image(data)
    Image.fromarray(img).save(path)
    assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 100, "blank frame"
    return img

