"""Demonstrate it yourself: a person at the leader records demos with their directive labels.

The person drives the leader CRANE-X7 of the same bilateral pair 01_collect.py's script drives
(common/sim/simulator.py run_bilateral, the 4-channel controller unchanged): keys move a hand
target, the person's arm (the scripted operator's spring, common/sim/person_operator.py) pulls the
leader to it, the follower mirrors the leader and its contact force comes back on the leader. Keys
set each directive's level, which labels the take, and start, stop, save or discard a recording.
A saved take is an episode in the demo format (docs/INTERFACES.md), judged by the task's success
check like a scripted demo and numbered after the demos already in DIR/data/<task>/demos/; a failed
take is kept with its reason (02_label.py skips it) and the save says so. Live, the MuJoCo passive
viewer shows the follower in real time (its mouse perturbation of the leader's hand moves the
target with it); headless (--keys), a timed key script drives the same Session.tick.

Keys (live)                               Key script (--keys "0:level physical=strong; 1:rec")
  Left / Right    hand left / right (y)     left, right, forward, back, up, down [S]: the key held
  Up / Down       hand forward / back (x)     S seconds (default one press, 0.2 s = 2 cm)
  Page Up / Down  hand up / down (z)        wrist+, wrist- [S]
  Insert / Delete wrist roll + / -          grip (toggle), open, close
  Space           grip: close / open        level DIRECTIVE=LEVEL, level low|mid|high, select next
  6               next directive            rec (record; stop when recording), record, stop
  7 / 8 / 9       its level low/mid/high    save, discard, reset
  Enter           record / stop             speed V (m/s), speed slower|faster
  End / Backspace save / discard the take
  Home            reset the scene (a take waiting to be saved stays)
  F8 / F9         jog speed half / double

Outputs under DIR (default results/person):
  DIR/data/<task>/demos/episode_NNNN.npz   each saved take (with `operator` = 'person', `hand_target`)
  DIR/data/<task>/person.json              every saved take: file, success, reason, levels, keys
  DIR/data/<task>/meta.json                written only where there is none (a person-only run)

Usage:  .venv/bin/python 01_collect.py --operator person --task wiping [--run-dir DIR]
        MUJOCO_GL=egl .venv/bin/python scripts/demonstrate.py --task wiping \\
            --keys "0:level physical=strong; 0.2:rec; 0.2:forward 0.1; ..."
"""

from __future__ import annotations

import datetime
import os
import sys
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# A headless run never opens a window: mujoco picks its GL backend once, when first imported
# (through common.sim below), so the default is set here, as in steer.py. The live viewer keeps GLFW.
if any(a in ("--headless", "--keys") or a.startswith("--keys=") for a in sys.argv[1:]):
    os.environ.setdefault("MUJOCO_GL", "egl")

from common import cli, paper  # noqa: E402
from common.io import StageError, check_choice, git_revision, read_json, run_stage, write_json, write_npz  # noqa: E402
from common.live import due as due_actions, parse_keys, run_viewer  # noqa: E402
from common.sim import robot, tasks  # noqa: E402
from common.sim.demos import episode_file, next_episode_index  # noqa: E402
from common.sim.person_operator import JOGS, JOG_SPEED_M_S, TAP_S, KeyTarget, PersonHand  # noqa: E402
from common.sim.scripted_operator import HOME_Q, Variation  # noqa: E402
from common.sim.simulator import Record, Simulator, hand_position, run_bilateral  # noqa: E402

DT = paper.LEARNING_PERIOD_S  # one tick: one recorded sample, 20 control steps of 2 ms
PERSON_SEED_KIND = 3  # a scene reset k draws its start from default_rng([seed, 3, k]) (demos: 0, reference: 1, 2)
CHECK_EVERY = 5  # ticks (0.2 s) between the live success checks of the take
SPEED_RANGE_M_S = (0.0125, 0.4)
LEVELS = {"low": 0.0, "mid": 0.5, "high": 1.0}
# A person-like view: from behind the robot's base and to its right, looking down on the hand, so
# the screen's left is the robot's left (+y, where the "left" area and the leader are).
CAMERA = dict(lookat=(0.28, 0.0, 0.04), distance=0.7, azimuth=25.0, elevation=-50.0)
# GLFW key codes -> actions. The viewer itself uses every letter, the digits 0-5, F1-F7, Tab,
# Esc, [ ] - = and (while a body is selected) Page Up; these keys do nothing else in a passive viewer.
KEYMAP = {263: "left", 262: "right", 265: "forward", 264: "back", 266: "up", 267: "down",
          260: "wrist+", 261: "wrist-", 32: "grip", 54: "select next", 55: "level low",
          56: "level mid", 57: "level high", 257: "rec", 269: "save", 259: "discard",
          268: "reset", 297: "speed slower", 298: "speed faster"}
ACTIONS = ("left right forward back up down [S]; wrist+ wrist- [S]; grip open close; "
           "level D=LEVEL | low|mid|high; select next|D; rec record stop save discard reset; "
           "speed V|slower|faster")


class DemoFailed(StageError):
    """A take was saved (kept with its reason) but failed the task's success check."""


@dataclass
class Config:
    task: str = "wiping"
    """wiping | pick_and_place"""
    run_dir: Path | None = None
    """run directory; takes go to DIR/data/<task>/demos (default results/person)"""
    seed: int = 0
    """the scene's start (pose offset, object offset) after reset k is drawn from [seed, 3, k]"""
    keys: str = ""
    """headless key script 'TIME:ACTION; ...' (s), e.g. '0:level physical=strong; 0.5:rec; 0.5:down 0.1'"""
    duration: float = 0.0
    """seconds to run (0: headless until 1 s after the last scripted key; live until the window closes)"""
    jog_speed: float = JOG_SPEED_M_S
    """m/s: the hand target's speed along an axis while a key is held"""
    headless: bool = False
    """run without a window (implied by --keys)"""
    plain_render: bool = False
    """live: draw without shadows, reflections and skybox (for software GL, e.g. under Xvfb,
    which is slower than real time with them)"""

    def __post_init__(self):
        check_choice("task", self.task, paper.TASKS)
        self.run_dir = cli.as_path(self.run_dir, Path("results/person"))
        if not SPEED_RANGE_M_S[0] <= self.jog_speed <= SPEED_RANGE_M_S[1]:
            raise StageError(f"--jog-speed must be in [{SPEED_RANGE_M_S[0]}, {SPEED_RANGE_M_S[1]}] m/s, "
                             f"got {self.jog_speed}")
        if self.duration < 0:
            raise StageError(f"--duration must be >= 0, got {self.duration}")
        self.headless = self.headless or bool(self.keys)


class Session:
    """The scene, the person's hand, the labels and the take being recorded."""

    def __init__(self, cfg: Config):
        self.cfg, self.task = cfg, cfg.task
        self.names = paper.DIRECTIVES[cfg.task]
        self.levels = [0.5, 0.5]
        self.selected = 0
        self.speed = cfg.jog_speed
        self.sim = Simulator(cfg.task, with_leader=True)
        m = self.sim.m
        # The person acts on the leader alone: the mouse may not push the follower or the object.
        self.not_leader = np.array([i for i in range(m.nbody) if not m.body(i).name.startswith("l_")])
        self.leader_bodies = set(range(m.nbody)) - set(self.not_leader.tolist())
        self.resets = -1
        self.take: Record | None = None
        self.recording = False
        self.saved: list[dict] = []
        self.message, self.check_text, self.feature_text = "", "", ""
        self.ticks = 0
        self.clock = 0.0  # session time (s), across resets
        self.reset_scene()

    # ---- the scene -----------------------------------------------------------------------------
    def reset_scene(self) -> None:
        """The start a scripted demo has (common/sim/scripted_operator.py run_demo: HOME_Q plus a
        drawn pose offset, the object at its nominal place plus a drawn offset), hand open."""
        self.resets += 1
        self.seed_key = (self.cfg.seed, PERSON_SEED_KIND, self.resets)
        self.variation = Variation.draw(np.random.default_rng(list(self.seed_key)))
        q0 = HOME_Q + self.variation.start_dq
        obj_xy = robot.nominal_object_xy(self.task) + np.asarray(self.variation.object_dxy)
        start = hand_position(self.sim, q0)
        self.sim.reset(q0, obj_xy)
        self.target = KeyTarget(start, self.speed)
        self.hand = PersonHand(self.sim, self.target)
        self.t, self.unstable = 0.0, ""
        self.hand_speed, self.last_hand = 0.0, None
        self.tau4 = 0.0

    def mouse(self, active: bool, body: int) -> None:
        """The viewer's mouse perturbation (its sync() puts the force in d.xfrc_applied): kept on
        the leader's bodies only, as the person holds only the leader; while it moves the leader,
        the hand target goes with the hand, so the arm spring does not pull it back."""
        self.sim.d.xfrc_applied[self.not_leader] = 0.0
        if active and body in self.leader_bodies:
            self.target.hold_at(self.hand.leader_hand())

    # ---- keys ------------------------------------------------------------------------------------
    def apply(self, action: str) -> None:
        """Apply one action (a key-script action; live keys map to the same, KEYMAP)."""
        word, arg = parse_action(action, self.names)
        if word in JOGS or word in ("wrist+", "wrist-"):
            self.target.jog(word, arg)
        elif word == "grip":
            self.target.toggle_grip()
            self.message = "grip " + self._grip_text()
        elif word in ("open", "close"):
            self.target.gripper = robot.GRIPPER_OPEN if word == "open" else robot.GRIPPER_CLOSED
            self.message = "grip " + self._grip_text()
        elif word == "select":
            self.selected = (self.selected + 1) % len(self.names) if arg == "next" else self.names.index(arg)
            self.message = f"{self.names[self.selected]} selected"
        elif word == "level":
            j, x = arg
            self.selected = self.selected if j is None else j
            self.levels[self.selected] = x
            self.message = f"{self.names[self.selected]} = {self._level_name(self.selected)}"
        elif word == "speed":
            v = arg if isinstance(arg, float) else self.speed * (0.5 if arg == "slower" else 2.0)
            self.speed = self.target.speed_m_s = float(np.clip(v, *SPEED_RANGE_M_S))
            self.message = f"jog speed {self.speed:.3f} m/s"
        elif word == "rec":
            self.apply("stop" if self.recording else "record")
        elif word == "record":
            self.start_take()
        elif word == "stop":
            if not self.recording:
                raise StageError("stop: not recording")
            self.stop_take()
            self.message = f"take stopped at {self.take_s:.2f} s: save (End) or discard (Backspace)"
        elif word == "save":
            self.save()
        elif word == "discard":
            if self.take is None:
                raise StageError("discard: no take to discard")
            self.take, self.recording, self.check_text = None, False, ""
            self.message = "take discarded"
        elif word == "reset":
            if self.recording:
                self.stop_take()
            self.reset_scene()
            self.message = "scene reset" + (" (the take waits: save or discard it)" if self.take else "")

    def start_take(self) -> None:
        if self.recording:
            raise StageError("record: already recording")
        if self.take is not None:
            raise StageError("record: the last take is not saved: save or discard it first")
        if self.unstable:
            raise StageError("record: the simulation went unstable: reset the scene first")
        self.take, self.recording = Record.empty(), True
        self.take_directive, self.take_target = [], []
        self.take_levels, self.take_seed = tuple(self.levels), self.seed_key
        self.take_variation, self.take_unstable = self.variation, ""
        self.check_text, self.feature_text = "", ""
        self.message = "recording"

    def stop_take(self) -> None:
        """End the recording; the take waits to be saved or discarded, its check final."""
        self.recording = False
        self.check_text, self.feature_text = self.check_now()

    @property
    def take_s(self) -> float:
        return len(self.take.time_s) * DT if self.take is not None else 0.0

    # ---- one tick: 40 ms of the bilateral pair ---------------------------------------------------
    def tick(self, actions=()) -> None:
        """Apply the actions, then 40 ms of the pair (run_bilateral, pushed by the person's hand),
        recording the sample while a take is on."""
        for a in actions:
            self.apply(a)
        if not self.unstable:
            t0 = self.t
            rec, error = run_bilateral(self.sim, lambda t: self.hand.torque(t0 + t), DT)
            if self.recording:
                self._append(rec)
            self.hand_speed = 0.0 if self.last_hand is None else float(
                np.linalg.norm(rec.hand_pos[0] - self.last_hand) / DT)
            self.last_hand = rec.hand_pos[0]
            self.tau4 = float(rec.state[0][tasks.TAU4])
            self.t += DT
            if error:
                self.unstable = error
                if self.recording:
                    self.take_unstable = error
                    self.stop_take()
                self.message = f"{error}: reset the scene (Home)"
        self.ticks += 1
        self.clock += DT
        if self.recording and self.ticks % CHECK_EVERY == 0:
            self.check_text, self.feature_text = self.check_now()

    def _append(self, rec: Record) -> None:
        n = len(self.take.time_s)
        for f in fields(Record):
            getattr(self.take, f.name).extend(getattr(rec, f.name))
        # Sample n of the take at n * 20 control steps, as run_bilateral times a scripted demo's.
        self.take.time_s[n] = n * paper.DOWNSAMPLE * paper.CONTROL_PERIOD_S
        self.take_directive.append(list(self.levels))
        self.take_target.append(self.target.p.copy())

    def take_episode(self) -> dict:
        """The take as an episode: what run_demo returns for a scripted demo, from a person."""
        ep = self.take.arrays()
        n = len(ep["time_s"])
        ep["directive"] = np.asarray(self.take_directive, np.float32).reshape(n, len(self.names))
        ep["unstable"] = self.take_unstable
        # The script's timing, amplitude and force variations do not apply (NaN); the start's
        # object offset does. No habits are drawn (NaN) and no noise is added to the target.
        ep["variation"] = np.array([np.nan, np.nan, np.nan, *self.take_variation.object_dxy])
        ep["habit_draws"] = np.full(4, np.nan)
        ep["target_noise"] = np.zeros((n, 3), np.float32)
        ep["operator"] = np.str_("person")
        ep["hand_target"] = np.asarray(self.take_target, np.float32).reshape(n, 3)
        return ep

    def check_now(self) -> tuple[str, str]:
        """The task's success check and features on the take so far, as the overlay shows them."""
        if self.take is None or len(self.take.time_s) < 2:
            return "", ""
        ep = self.take_episode()
        reason = tasks.check(self.task, ep)
        feats = tasks.features(self.task, ep)
        text = "SUCCESS (End saves)" if reason == "" else f"not yet: {reason}"
        units = {"physical": "N m", "temporal": "s", "spatial": "rad"}
        return text, ", ".join(f"{d} {feats[d]:.2f} {units[d]}" for d in self.names if np.isfinite(feats[d]))

    # ---- saving ----------------------------------------------------------------------------------
    def save(self) -> Path:
        if self.take is None:
            raise StageError("save: nothing recorded (rec starts a take)")
        if self.recording:
            self.stop_take()
        ep = self.take_episode()
        if len(ep["time_s"]) < 2:
            raise StageError("save: the take is empty (it needs at least two samples)")
        rec = episode_file(ep, self.task, self.take_levels, self.take_seed)
        task_dir = self.cfg.run_dir / "data" / self.task
        folder = task_dir / "demos"
        idx = next_episode_index(folder)
        while (folder / f"episode_{idx:04d}.npz").exists():  # never replace a recorded episode
            idx += 1
        path = write_npz(folder / f"episode_{idx:04d}.npz", **rec)
        self._write_logs(task_dir, path, rec)
        self.take, self.check_text, self.feature_text = None, "", ""
        ok, reason = bool(rec["success"]), str(rec["failure_reason"])
        entry = {"episode": idx, "success": ok, "failure_reason": reason}
        self.saved.append(entry)
        if not ok:
            self.message = f"episode_{idx:04d} kept, FAILED: {reason}"
            raise DemoFailed(f"{path} failed its success check ({reason}); kept with its reason, "
                             f"02_label.py skips it")
        self.message = f"saved episode_{idx:04d} (SUCCESS)"
        return path

    def _write_logs(self, task_dir: Path, path: Path, rec: dict) -> None:
        """person.json: one entry per saved take; meta.json where the run has none yet."""
        log_path = task_dir / "person.json"
        log = read_json(log_path) if log_path.exists() else {"stage": "scripts/demonstrate.py",
                                                             "task": self.task, "takes": []}
        log["takes"].append({
            "file": path.name, "success": bool(rec["success"]),
            "failure_reason": str(rec["failure_reason"]), "levels": list(self.take_levels),
            "duration_s": float(rec["time_s"][-1]), "seed": list(self.take_seed),
            "keys": self.cfg.keys or "live", "jog_speed_m_s": self.speed,
            "saved_at": datetime.datetime.now().isoformat(timespec="seconds"),
            "git_revision": git_revision()})
        write_json(log_path, log)
        if not (task_dir / "meta.json").exists():
            write_json(task_dir / "meta.json", {
                "stage": "01_collect", "operator": "person", "task": self.task,
                "directives": list(self.names), "control_period_s": paper.CONTROL_PERIOD_S,
                "sample_period_s": paper.LEARNING_PERIOD_S, "seed": self.cfg.seed,
                "profile": "person", "finger_friction_nm": float(self.sim.m.dof_frictionloss[7]),
                "note": "demos from a person (scripts/demonstrate.py); each take is in person.json"})

    # ---- the overlay -------------------------------------------------------------------------------
    def _level_name(self, j: int) -> str:
        return paper.LEVEL_NAMES[self.names[j]][paper.WEAK_LABEL_LEVELS.index(self.levels[j])]

    def _grip_text(self) -> str:
        return "closed" if self.target.gripper == robot.GRIPPER_CLOSED else "open"

    def overlay(self) -> tuple[str, str]:
        """Levels, recording state and time, tau4, hand speed, the person's press, the check."""
        left = [("> " if j == self.selected else "  ") + d for j, d in enumerate(self.names)]
        right = [self._level_name(j) for j in range(len(self.names))]
        if self.recording:
            state = f"REC {self.take_s:.2f} s (Enter stops)"
        elif self.take is not None:
            state = f"take {self.take_s:.2f} s: End saves, Backspace discards"
        else:
            state = "idle (Enter records)"
        push = self.hand.push_n()
        ok = sum(s["success"] for s in self.saved)
        left += ["take", "check", "features", "follower tau4", "hand speed", "your push", "grip",
                 "saved", "t"]
        right += [state, self.check_text or "--", self.feature_text or "--",
                  f"{self.tau4:+.2f} N m", f"{self.hand_speed:.3f} m/s",
                  f"{-push[2]:+.1f} N down, {np.hypot(push[0], push[1]):.1f} N sideways",
                  self._grip_text() + f"   (jog {self.speed:.3f} m/s)",
                  f"{len(self.saved)} ({ok} successful)", f"{self.t:.2f} s   {self.message}"]
        return "\n".join(left), "\n".join(right)


def parse_action(action: str, names: tuple[str, ...]):
    """(word, argument) of one action, or a one-line StageError saying what is wrong."""
    word, _, arg = " ".join(action.split()).partition(" ")
    if word in JOGS or word in ("wrist+", "wrist-"):
        try:
            seconds = float(arg) if arg else TAP_S
        except ValueError:
            seconds = -1.0
        if not 0 < seconds <= 60:
            raise StageError(f"bad action {action!r}: '{word} S' holds the key S seconds (0 < S <= 60)")
        return word, seconds
    if word in ("grip", "open", "close", "rec", "record", "stop", "save", "discard", "reset") and not arg:
        return word, None
    if word == "select" and (arg == "next" or arg in names):
        return word, arg
    if word == "level":
        if arg in LEVELS:
            return word, (None, LEVELS[arg])
        d, _, name = arg.partition("=")
        if d in names and name in paper.LEVEL_NAMES[d]:
            return word, (names.index(d), paper.WEAK_LABEL_LEVELS[paper.LEVEL_NAMES[d].index(name)])
        choices = "; ".join(f"{d}={'|'.join(paper.LEVEL_NAMES[d])}" for d in names)
        raise StageError(f"bad action {action!r}: level {choices} (or low|mid|high)")
    if word == "speed":
        if arg in ("slower", "faster"):
            return word, arg
        try:
            return word, float(arg)
        except ValueError:
            pass
    raise StageError(f"unknown action {action!r} (actions: {ACTIONS})")


def run_headless(cfg: Config, session: Session | None = None) -> Session:
    """The key script through Session.tick, every action checked before the first tick."""
    session = session or Session(cfg)
    events = parse_keys(cfg.keys, example="1.0:rec")
    for _, a in events:
        parse_action(a, session.names)
    duration = cfg.duration or ((events[-1][0] if events else 0.0) + 1.0)
    due = due_actions(events, DT)
    for k in range(int(round(duration / DT))):
        session.tick(due.get(k, ()))
    return session


def run_live(cfg: Config) -> Session:
    """The passive viewer in real time; its keys go through the same Session.tick. A bad key
    or a failed save is shown in the overlay instead of ending the session."""
    session = Session(cfg)

    def step(actions, viewer) -> bool:
        session.mouse(bool(viewer.perturb.active), int(viewer.perturb.select))
        for a in actions:
            try:
                session.apply(a)
            except DemoFailed:  # kept with its reason; the overlay already says so
                pass
            except StageError as err:
                session.message = str(err)
        session.tick()
        return not (cfg.duration and session.clock >= cfg.duration)

    run_viewer(session.sim.m, session.sim.d, KEYMAP, step, session.overlay, DT, CAMERA,
               plain=cfg.plain_render)
    return session


def main(cfg: Config) -> None:
    if cfg.headless:
        session = run_headless(cfg)
    else:
        if os.environ.get("MUJOCO_GL", "glfw") != "glfw":
            raise StageError("the live viewer needs MUJOCO_GL=glfw (or unset) and a display; "
                             "use --keys to run headless")
        if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                     or os.environ.get("WAYLAND_DISPLAY")):
            raise StageError("the live viewer needs a display (DISPLAY is unset): run it on a "
                             "desktop or under xvfb-run, or use --keys to run headless")
        session = run_live(cfg)
    ok = sum(s["success"] for s in session.saved)
    episodes = ", ".join(f"episode_{s['episode']:04d}" for s in session.saved)
    left = " (the last take was not saved)" if session.take is not None else ""
    print(f"demonstrate {cfg.task}: {len(session.saved)} takes saved, {ok} successful"
          + (f" ({episodes})" if episodes else "") + left
          + f" -> {cfg.run_dir / 'data' / cfg.task / 'demos'}")


def parse_args(argv=None) -> Config:
    return cli.parse(Config, argv, __doc__.split("\n")[0], choices={"task": paper.TASKS})


if __name__ == "__main__":
    run_stage(lambda: main(parse_args()))
