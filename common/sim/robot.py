"""A MuJoCo CRANE-X7 built from primitive geometry, and the two task scenes.

The published numbers (RT Corporation's robot description, docs/DESIGN.md "The robot") fix the joint
offsets, axes, ranges, efforts and link masses; links are capsules with their mass at mid-link.
One model holds the follower (in the scene) and, for data collection, the leader (off to the side,
colliding with nothing), so one `mj_step` advances both arms of the bilateral pair.

Simplifications (all listed in docs/RESULTS.md, "Where our simulation differs"):
- The gripper has one actuated finger and a fixed jaw (the real second finger mimics the first).
- Fingers do not collide; what the closing jaws take follows the hand's published geometry
  (`Grasp`: the region the open jaws sweep, pushed to the jaws' centre), and a weld constraint
  holds it until the jaws open wider than the object. Contact between the held object and the
  board/table is fully simulated.
- Each joint has armature standing in for the servo's reflected rotor inertia.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

# Published CRANE-X7 numbers (docs/DESIGN.md): offset along z from the previous joint (m), axis,
# range (rad), effort (N m), child link mass (kg).
DEG = np.pi / 180.0
# Joint 4's lower limit as the maker's ROS 2 description gives it (-2.775 rad; ROS 1: -2.807; the
# -161 deg = -2.810 used before was a rounded degree value). No demo or rollout comes near it
# (the deepest elbow seen is about -2.34 rad), so it changes no result.
JOINT4_LOWER = -2.775
JOINTS = (
    # name, z offset, axis, (lo, hi), effort, mass
    ("joint1", 0.041, (0, 0, 1), (-157 * DEG, 157 * DEG), 10.0, 0.253),
    ("joint2", 0.064, (0, -1, 0), (-90 * DEG, 90 * DEG), 10.0, 0.136),
    ("joint3", 0.065, (0, 0, 1), (-157 * DEG, 157 * DEG), 4.0, 0.321),
    ("joint4", 0.185, (0, -1, 0), (JOINT4_LOWER, 0.0), 4.0, 0.222),
    ("joint5", 0.121, (0, 0, 1), (-157 * DEG, 157 * DEG), 4.0, 0.207),
    ("joint6", 0.129, (0, -1, 0), (-90 * DEG, 90 * DEG), 4.0, 0.140),
    ("joint7", 0.019, (0, 0, 1), (-167 * DEG, 167 * DEG), 4.0, 0.121),
)
GRIPPER_RANGE = (-5 * DEG, 90 * DEG)
GRIPPER_EFFORT = 4.0
FINGER_MASS = 0.0158  # moving finger; the fixed jaw's 0.0139 kg is added to the hand
JAW_MASS = 0.0139
BASE_MASS = 0.388
MOUNT_HEIGHT = 0.005  # base plate
JOINT_FRICTION = 0.2  # N m, arm joints (docs/DESIGN.md)
# The gripper joint's friction, 0.8 N m as published (crane_x7_description; the project's docs).
# MuJoCo's frictionloss is a soft constraint: below a saturation speed it acts as a viscous
# damper (measured at the finger: 2.39 N m s/rad, 0.8 N m reached at 0.33 rad/s; the arm
# joints' larger inertia makes theirs stiffer). The controller's friction model is identified
# against that (common/sim/bilateral.py FINGER_FRICTION_VEL; paper.CHOICES["finger_friction"]).
FINGER_FRICTION = 0.8  # N m
# The maker's velocity limit, every joint (rad/s). Not applied as a constraint: the arm joints stay
# far below it (paper.CHOICES["velocity_limit"]); the finger does not, which belongs to the finger
# study (issue 23, finger friction).
MAX_JOINT_SPEED = 4.81710873
# Choice: servo rotor inertia is not published; 0.01 kg m^2 reflected through the gear is typical
# of Dynamixel XM servos and keeps the 2 ms integration smooth.
ARMATURE = 0.01
EFFORTS = np.array([j[4] for j in JOINTS] + [GRIPPER_EFFORT])
RANGES = np.array([j[3] for j in JOINTS] + [GRIPPER_RANGE])

GRIPPER_OPEN = 1.0  # rad, finger angle of an open hand
GRIPPER_CLOSED = 0.05  # rad, finger angle of a closed hand (fingers pass through objects)
# The home pose: where demos and rollouts start (plus their start-pose variation), where the
# controller's nominal inertia is taken, and the posture the operator's elbow spring keeps.
HOME_Q = np.array([0.0, -0.5, 0.0, -1.9, 0.0, -0.75, 0.0, GRIPPER_OPEN])

# The hand's grasp geometry, from RT Corporation's crane_x7_description
# (urdf/crane_x7_wide_two_finger_gripper.xacro; docs/DESIGN.md "The robot"). Published: the two
# finger pivots at (-/+0.012, 0, 0.024) in the hand's frame (x = the axis the jaws close along,
# z = out of the palm), axes -/+y (finger B mimics A), range -5..90 deg, and each finger's mass,
# centre of mass and inertia tensor. Not published as numbers: the finger's length and width
# (they are in the STL meshes). We derive them from the published inertia (FINGER_INERTIA):
# the uniform box with a finger's mass and principal moments is 66/58 mm long (A/B), 58/56 mm
# wide and 20/21 mm thick, and the centres of mass lie 27/31 mm from the pivots (a uniform
# finger twice that long: 54/62 mm). FINGER_LENGTH is the mean of the four length estimates,
# FINGER_WIDTH of the two widths (tests/sim/test_grasp.py recomputes both).
FINGER_PIVOT = (0.012, 0.024)  # (|x|, z) of the pivots in the hand's frame (m)
FINGER_INERTIA = (  # (mass kg, ixx, iyy, izz kg m^2 in the frame rpy (90 deg, 0, 0), COM z m)
    (0.0158, 1.01e-5, 4.95e-6, 6.24e-6, 0.0269),  # finger A
    (0.0139, 7.48e-6, 4.09e-6, 4.37e-6, 0.0309),  # finger B
)
FINGER_LENGTH = 0.060  # m, pivot to fingertip (derived, above)
FINGER_WIDTH = 0.057  # m, along the pivot axis (derived, above)
# The jaws' inner faces meet at the fingertips at the lower limit (-5 deg): each inner face lies
# JAW_FACE_X from the hand's axis at the pivot's height, and the half-gap between the faces at
# height h above the pivots is JAW_FACE_X + h sin(finger angle) (jaw_half_gap).
JAW_FACE_X = FINGER_LENGTH * np.sin(5 * DEG)
GRASP_SITE_Z = 0.070  # the hand's grasp site (between the fingers), z in the hand's frame
# Grasp attempts (tasks.grasp_attempts) are counted when the finger closes through this angle:
# the open jaws are still wider than either object there (half-gap 31 mm at the grasp site's
# height against the eraser's 25 mm and the block's 20 mm), so the offset recorded is the
# hand's before any jaw touches the object.
GRASP_ATTEMPT_BELOW = 0.6

# Scene geometry (m). The board lies flat on the table in front of the robot; wiping is lateral
# (along y), so joint 1 carries the wiping coordinate.
BOARD_CENTER = (0.30, 0.0)
BOARD_HALF = (0.12, 0.22, 0.005)
BOARD_TOP = 2 * BOARD_HALF[2]
ERASER_HALF = (0.025, 0.05, 0.015)
ERASER_MASS = 0.06
ERASER_FRICTION = 0.35
BLOCK_HALF = (0.02, 0.02, 0.02)
BLOCK_MASS = 0.05
# Pick-and-place: the block starts near the robot; the three placement areas lie on an arc at
# joint-1 angles +/- PLACE_ANGLE (left/right) and 0 (centre).
PICK_XY = (0.22, 0.0)
PLACE_RADIUS = 0.33
PLACE_ANGLE = 0.36  # rad; the spatial reference slope of the paper is -0.725 rad over left->right
PLACE_AREA_HALF = 0.045
LEADER_OFFSET_Y = 1.5


def nominal_object_xy(task: str) -> np.ndarray:
    """Where the task's object (eraser or block) starts before its offset."""
    return np.array(BOARD_CENTER if task == "wiping" else PICK_XY, float)


def place_xy(level: float) -> tuple[float, float]:
    """Centre of the placement area for a spatial level (0 left, 0.5 centre, 1 right)."""
    angle = PLACE_ANGLE * (1.0 - 2.0 * level)
    return PLACE_RADIUS * np.cos(angle), PLACE_RADIUS * np.sin(angle)


def _arm_xml(prefix: str, collide: bool, rgba: str) -> str:
    """The body tree of one arm, from the base link to the fingers."""
    contype = 'contype="2" conaffinity="1"' if collide else 'contype="0" conaffinity="0"'
    radius = 0.03
    nocollide = 'contype="0" conaffinity="0"'
    parts = [f'<body name="{prefix}base" pos="0 0 {MOUNT_HEIGHT}">',
             f'<inertial pos="0 0 0.02" mass="{BASE_MASS}" diaginertia="1e-3 1e-3 1e-3"/>',
             f'<geom type="cylinder" size="0.05 0.018" pos="0 0 0.018" rgba="{rgba}" '
             f'contype="0" conaffinity="0"/>']
    closing = ["</body>"]
    offsets = [j[1] for j in JOINTS] + [0.0]
    for k, (name, dz, axis, (lo, hi), effort, mass) in enumerate(JOINTS):
        next_dz = offsets[k + 1] if k + 1 < len(JOINTS) else 0.03
        extra = JAW_MASS if k == len(JOINTS) - 1 else 0.0
        parts.append(f'<body name="{prefix}link{k + 1}" pos="0 0 {dz if k else dz - MOUNT_HEIGHT}">')
        parts.append(f'<joint name="{prefix}{name}" axis="{axis[0]} {axis[1]} {axis[2]}" '
                     f'range="{lo} {hi}" limited="true" armature="{ARMATURE}" '
                     f'frictionloss="{JOINT_FRICTION}" damping="0.01"/>')
        com = max(next_dz, 0.02) / 2
        inertia = mass * (radius ** 2) / 2
        parts.append(f'<inertial pos="0 0 {com}" mass="{mass + extra}" '
                     f'diaginertia="{inertia + mass * next_dz ** 2 / 12} '
                     f'{inertia + mass * next_dz ** 2 / 12} {inertia}"/>')
        parts.append(f'<geom type="capsule" fromto="0 0 0 0 0 {max(next_dz, 0.01)}" size="{radius * 0.8}" '
                     f'rgba="{rgba}" {contype if k >= 3 else nocollide}/>')
        closing.append("</body>")
    # Hand: the moving finger A and, fixed, the jaw of finger B (which mimics A on the robot);
    # a site at the grasp point between them. Finger A opens away from the hand's axis (axis -y,
    # as published); the fingers are visual only (Grasp models what they take).
    px, pz = FINGER_PIVOT
    half_l, half_w = FINGER_LENGTH / 2, FINGER_WIDTH / 2
    parts.append(f'<geom type="box" size="0.004 {half_w} {half_l}" pos="{px} 0 {pz + half_l}" '
                 f'rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0"/>')
    parts.append(f'<site name="{prefix}grasp" pos="0 0 {GRASP_SITE_Z}" size="0.006" rgba="1 0 0 1"/>')
    parts.append(f'<body name="{prefix}finger" pos="{-px} 0 {pz}">')
    parts.append(f'<joint name="{prefix}gripper" axis="0 -1 0" range="{GRIPPER_RANGE[0]} {GRIPPER_RANGE[1]}" '
                 f'limited="true" armature="{ARMATURE / 4}" frictionloss="{FINGER_FRICTION}" damping="0.01"/>')
    parts.append(f'<inertial pos="0 0 {FINGER_INERTIA[0][4]}" mass="{FINGER_MASS}" diaginertia="4e-6 4e-6 1e-6"/>')
    parts.append(f'<geom type="box" size="0.004 {half_w} {half_l}" pos="0 0 {half_l}" rgba="0.2 0.2 0.2 1" '
                 f'contype="0" conaffinity="0"/>')
    parts.append("</body>")
    return "\n".join(parts + closing[::-1])


def _actuators(prefix: str) -> str:
    names = [j[0] for j in JOINTS] + ["gripper"]
    return "\n".join(
        f'<motor name="{prefix}{n}" joint="{prefix}{n}" ctrllimited="true" '
        f'ctrlrange="{-e} {e}"/>' for n, e in zip(names, EFFORTS))


def scene_xml(task: str, with_leader: bool) -> str:
    """MJCF of the task scene with the follower (and the leader when collecting)."""
    if task not in ("wiping", "pick_and_place"):
        raise ValueError(f"unknown task {task!r}")
    objects = []
    if task == "wiping":
        bx, by = BOARD_CENTER
        objects.append(
            f'<geom name="board" type="box" size="{BOARD_HALF[0]} {BOARD_HALF[1]} {BOARD_HALF[2]}" '
            f'pos="{bx} {by} {BOARD_HALF[2]}" rgba="0.95 0.95 0.95 1" friction="{ERASER_FRICTION} 0.005 0.0001"/>')
        objects.append(
            f'<body name="object" pos="{bx} 0 {BOARD_TOP + ERASER_HALF[2]}"><freejoint name="object"/>'
            f'<geom name="object" type="box" size="{ERASER_HALF[0]} {ERASER_HALF[1]} {ERASER_HALF[2]}" '
            f'mass="{ERASER_MASS}" rgba="0.1 0.3 0.8 1" friction="{ERASER_FRICTION} 0.005 0.0001"/>'
            f'<site name="object_grasp" pos="0 0 {ERASER_HALF[2]}" size="0.005"/></body>')
    else:
        for level, rgba in ((0.0, "0.9 0.6 0.6 1"), (0.5, "0.6 0.9 0.6 1"), (1.0, "0.6 0.6 0.9 1")):
            x, y = place_xy(level)
            objects.append(f'<geom type="box" size="{PLACE_AREA_HALF} {PLACE_AREA_HALF} 0.0005" '
                           f'pos="{x} {y} 0.0005" rgba="{rgba}" contype="0" conaffinity="0"/>')
        objects.append(
            f'<body name="object" pos="{PICK_XY[0]} {PICK_XY[1]} {BLOCK_HALF[2]}"><freejoint name="object"/>'
            f'<geom name="object" type="box" size="{BLOCK_HALF[0]} {BLOCK_HALF[1]} {BLOCK_HALF[2]}" '
            f'mass="{BLOCK_MASS}" rgba="0.9 0.5 0.1 1" friction="0.8 0.005 0.0001"/>'
            f'<site name="object_grasp" pos="0 0 {BLOCK_HALF[2] - 0.015}" size="0.005"/></body>')
    leader = ""
    if with_leader:
        leader = (f'<body name="leader_mount" pos="0 {LEADER_OFFSET_Y} 0">'
                  f'{_arm_xml("l_", collide=False, rgba="0.8 0.4 0.4 1")}</body>')
    return f"""
<mujoco model="crane_x7_{task}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="5"/>
  <default><geom solref="0.005 1" solimp="0.95 0.99 0.001" condim="4"/></default>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0.3 0 1.5" dir="0 0 -1"/>
    <geom name="table" type="plane" size="1 1 0.01" rgba="0.5 0.45 0.4 1" contype="1" conaffinity="3"/>
    {_arm_xml("f_", collide=True, rgba="0.85 0.85 0.85 1")}
    {leader}
    {"".join(objects)}
  </worldbody>
  <equality><weld name="grasp" body1="f_link7" body2="object" active="false"/></equality>
  <actuator>{_actuators("f_")}{_actuators("l_") if with_leader else ""}</actuator>
</mujoco>"""


@dataclass
class Scene:
    """A compiled task scene with index arrays for the follower (and leader) joints."""
    task: str
    model: mujoco.MjModel
    data: mujoco.MjData
    qadr: np.ndarray  # (n_arms*8,) qpos addresses: follower joints 1..8, then leader joints 1..8
    dadr: np.ndarray  # (n_arms*8,) dof addresses
    obj_qadr: int  # qpos address of the object's free joint
    grasp_site: int
    object_site: int
    object_geom: int
    board_geom: int  # -1 in pick-and-place
    weld: int
    n_arms: int


def build_scene(task: str, with_leader: bool = False) -> Scene:
    model = mujoco.MjModel.from_xml_string(scene_xml(task, with_leader))
    data = mujoco.MjData(model)
    names = [j[0] for j in JOINTS] + ["gripper"]
    prefixes = ["f_"] + (["l_"] if with_leader else [])
    jids = [model.joint(p + n).id for p in prefixes for n in names]
    board = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "board")
    return Scene(task=task, model=model, data=data,
                 qadr=np.array([model.jnt_qposadr[j] for j in jids]),
                 dadr=np.array([model.jnt_dofadr[j] for j in jids]),
                 obj_qadr=int(model.jnt_qposadr[model.joint("object").id]),
                 grasp_site=model.site("f_grasp").id, object_site=model.site("object_grasp").id,
                 object_geom=model.geom("object").id, board_geom=board,
                 weld=model.equality("grasp").id, n_arms=len(prefixes))


def jaw_half_gap(finger_angle: float, h: float) -> float:
    """Half the distance between the jaws' inner faces at height h (m) above the finger pivots."""
    return JAW_FACE_X + h * np.sin(finger_angle)


class Grasp:
    """What the closing jaws take, from the hand's geometry (the fingers themselves do not collide).

    The region the jaws sweep: along the jaw axis between the open jaws' inner faces, across it
    within the fingers' width, along the hand between the pivots and the fingertips. As the
    finger closes, a jaw reaches the object's side when the half-gap between the jaws shrinks to
    the object's reach (|offset along the jaw axis| + its half-width along that axis); from then
    the jaws push it towards their centre, and once the half-gap is the object's half-width both
    jaws hold it: a weld then takes it at the jaws' centre (the weld pulls it there, over its
    ~20 ms time constant). Opening before that lets the object go untaken; a hand that is already
    closed takes nothing; opening the jaws wider than the object releases it."""

    def __init__(self, scene: Scene):
        self.s = scene
        m = scene.model
        self.hand, self.obj = m.eq_obj1id[scene.weld], m.eq_obj2id[scene.weld]
        self.obj_half = np.asarray(m.geom_size[scene.object_geom], float).copy()
        self.reset()

    def reset(self) -> None:
        self.held = False
        self.engaged = False  # a closing jaw has reached the object's side, both jaws not yet
        self.s.data.eq_active[self.s.weld] = 0
        self.prev_angle = -np.inf  # no closing motion before the first update
        self.half = 0.0  # the held object's half-width along the jaw axis
        self.h = 0.0  # ... and its grasp point's height above the pivots

    def relative(self) -> tuple[np.ndarray, float]:
        """The object's grasp point in the hand's frame, relative to the grasp site (m), and the
        object's half-width along the jaw axis."""
        d, s = self.s.data, self.s
        rot = d.site_xmat[s.grasp_site].reshape(3, 3)
        gap = rot.T @ (d.site_xpos[s.object_site] - d.site_xpos[s.grasp_site])
        obj_rot = d.xmat[self.obj].reshape(3, 3)
        return gap, float(np.abs(rot[:, 0] @ obj_rot) @ self.obj_half)

    def update(self, finger_angle: float) -> None:
        closing = finger_angle < self.prev_angle
        prev, self.prev_angle = self.prev_angle, finger_angle
        if self.held:
            if not closing and jaw_half_gap(finger_angle, self.h) > self.half:
                self.s.data.eq_active[self.s.weld] = 0  # the jaws opened wider than the object
                self.held = False
            return
        if not (closing or self.engaged):
            return
        gap, half = self.relative()
        h = GRASP_SITE_Z - FINGER_PIVOT[1] + gap[2]
        if not (0.0 <= h <= FINGER_LENGTH and abs(gap[1]) <= FINGER_WIDTH / 2):
            self.engaged = False  # the object is not (or no longer) between the fingers
            return
        jaws, reach = jaw_half_gap(finger_angle, h), abs(gap[0]) + half
        if not self.engaged:
            self.engaged = closing and jaws <= reach < jaw_half_gap(prev, h)
        elif not closing and jaws > reach:
            self.engaged = False  # reopened before both jaws reached it
        if self.engaged and jaws <= half:
            self._take(h, half, float(gap[0]))

    def _take(self, h: float, half: float, x: float) -> None:
        """Weld the object at its pose relative to the hand, moved to the jaws' centre."""
        m, d, s = self.s.model, self.s.data, self.s
        rot_h = d.xmat[self.hand].reshape(3, 3)
        m.eq_data[s.weld, 3:6] = rot_h.T @ (d.xpos[self.obj] - d.xpos[self.hand])
        m.eq_data[s.weld, 3] -= x  # grasp point onto the jaws' centre line
        qinv = np.empty(4)
        mujoco.mju_negQuat(qinv, d.xquat[self.hand])
        rel = np.empty(4)
        mujoco.mju_mulQuat(rel, qinv, d.xquat[self.obj])
        m.eq_data[s.weld, 6:10] = rel
        m.eq_data[s.weld, 0:3] = 0.0
        d.eq_active[s.weld] = 1
        self.held, self.engaged, self.half, self.h = True, False, half, h
