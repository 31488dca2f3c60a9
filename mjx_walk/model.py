"""The sagittal-plane "Ranger Max" humanoid: every physical number in one place, and its MJCF.

No public spec of Ranger Max exists; the paper fixes 30 kg, 9 DoF in the sagittal plane
(x, z, pitch + hip/knee/ankle per leg), joint PD and MuJoCo. Every other number below is an
assumption with its source: human-like segment ratios (Dempster via Winter, "Biomechanics and
Motor Control of Human Movement", table 4.1) for body height H = 1.5 m and mass M = 30 kg.

Conventions (world frame = ground frame; the floor is the plane z = 0 and the slope is made by
rotating gravity, see :mod:`mjx_walk.scenario`):
  * x forward along the ground, z up from the ground, rotation about y.
  * root pitch: positive = torso leans forward.
  * hip: positive = flexion (thigh swings forward).  knee: positive = flexion (0 = straight).
  * ankle: positive = dorsiflexion (toes up).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path

import numpy as np

MODEL_DIR = Path(__file__).resolve().parent.parent / "models"
MODEL_XML = MODEL_DIR / "ranger_max_sagittal.xml"

JOINTS = ("rootx", "rootz", "rooty", "hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r")
ACTUATORS = ("hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r")
# qpos / qvel addresses (the model is built so that nq == nv == 9 with this order).
Q_X, Q_Z, Q_PITCH = 0, 1, 2
Q_LEG = ((3, 4, 5), (6, 7, 8))  # (hip, knee, ankle) of the left, right leg
FOOT_GEOMS = ("heel_l", "toe_l", "heel_r", "toe_r")


@dataclasses.dataclass(frozen=True)
class RobotSpec:
    """Physical parameters of the sagittal Ranger Max. SI units (m, kg, kg m^2, N m, rad)."""

    total_mass: float = 30.0  # paper: Ranger Max weighs 30 kg
    height: float = 1.5  # assumption: H; all lengths below follow Winter's ratios of H
    # Head-arms-trunk: 0.678 M; hip-to-shoulder 0.288 H ~ 0.43 m; CoM 0.626 L above the hip and
    # radius of gyration 0.496 L (controller.md table). Mass is the remainder so the sum is 30 kg.
    hat_length: float = 0.43
    hat_com_frac: float = 0.626
    hat_gyration_frac: float = 0.496
    # Thigh (0.530-0.285) H = 0.37 m, 0.100 M, CoM 0.433 L, gyration 0.323 L.
    thigh_length: float = 0.37
    thigh_mass: float = 3.0
    thigh_com_frac: float = 0.433
    thigh_gyration_frac: float = 0.323
    # Shank (0.285-0.039) H = 0.37 m, 0.0465 M, CoM 0.433 L, gyration 0.302 L.
    shank_length: float = 0.37
    shank_mass: float = 1.4
    shank_com_frac: float = 0.433
    shank_gyration_frac: float = 0.302
    # Foot: ankle height 0.039 H ~ 0.06 m, length 0.152 H ~ 0.23 m, 0.0145 M, gyration 0.475 L.
    ankle_height: float = 0.06
    foot_length: float = 0.23
    heel_back: float = 0.05  # heel contact behind the ankle (human ~ 0.2 of the foot length)
    foot_mass: float = 0.44
    foot_gyration_frac: float = 0.475
    contact_radius: float = 0.02  # heel/toe contact spheres
    # Torque limits (assumptions of controller.md): hip/knee 120 N m, ankle 80 N m.
    hip_torque: float = 120.0
    knee_torque: float = 120.0
    ankle_torque: float = 80.0
    # Joint ranges (rad): human-like, with a hard stop at a straight knee.
    hip_range: tuple[float, float] = (-0.8, 2.0)
    knee_range: tuple[float, float] = (0.0, 2.4)
    ankle_range: tuple[float, float] = (-0.8, 0.6)
    # Numerics: small armature keeps the light foot stable at 2 ms with PD gains; little damping.
    armature: float = 0.02
    joint_damping: float = 0.5
    friction: float = 1.0  # foot-ground Coulomb friction (rubber on floor ~ 1)
    # Simulation: 2 ms Euler without implicit damping, a few Newton iterations (MJX speed).
    timestep: float = 0.002
    iterations: int = 4
    ls_iterations: int = 8
    ctrl_substeps: int = 2  # physics steps per control step: 4 ms (250 Hz) control

    gravity: float = 9.81  # m/s^2, the model's |opt.gravity| (the slope rotates it per env)

    @property
    def control_dt(self) -> float:
        """Control period, s (``timestep`` x ``ctrl_substeps``)."""
        return self.timestep * self.ctrl_substeps

    @property
    def torque_limits(self) -> tuple[float, ...]:
        """Actuator limits (N m) in actuator order [hip_l, knee_l, ankle_l, hip_r, knee_r,
        ankle_r]."""
        leg = (self.hip_torque, self.knee_torque, self.ankle_torque)
        return leg + leg

    @property
    def leg_length(self) -> float:
        """Hip-to-sole length with a straight leg (m)."""
        return self.thigh_length + self.shank_length + self.ankle_height

    @property
    def ip_leg_length(self) -> float:
        """Standing CoM height above the soles (m): the inverted pendulum's leg length for the
        IP model of foot placement (the robot's CoM-to-foot distance in stance is about this)."""
        hip = self.leg_length
        knee = self.shank_length + self.ankle_height
        parts = [(self.hat_mass, hip + self.hat_com_frac * self.hat_length),
                 (2 * self.thigh_mass, hip - self.thigh_com_frac * self.thigh_length),
                 (2 * self.shank_mass, knee - self.shank_com_frac * self.shank_length),
                 (2 * self.foot_mass, self.ankle_height / 2)]
        return sum(m * z for m, z in parts) / self.total_mass

    @property
    def hat_mass(self) -> float:
        """Head-arms-trunk mass (kg), the remainder of the total mass."""
        return self.total_mass - 2.0 * (self.thigh_mass + self.shank_mass + self.foot_mass)


def _inertia(mass: float, length: float, frac: float) -> str:
    i = mass * (frac * length) ** 2
    return f"{i:.6g} {i:.6g} {0.1 * i:.6g}"


def build_mjcf(spec: RobotSpec = RobotSpec()) -> str:
    """Generate the MJCF string of the sagittal robot from ``spec``."""
    s = spec
    r = s.contact_radius
    hat_i = _inertia(s.hat_mass, s.hat_length, s.hat_gyration_frac)
    th_i = _inertia(s.thigh_mass, s.thigh_length, s.thigh_gyration_frac)
    sh_i = _inertia(s.shank_mass, s.shank_length, s.shank_gyration_frac)
    ft_i = _inertia(s.foot_mass, s.foot_length, s.foot_gyration_frac)
    toe_x = s.foot_length - s.heel_back
    foot_com = 0.5 * s.foot_length - s.heel_back

    def leg(side: str, y: float, rgba: str) -> str:
        return f"""
      <body name="thigh_{side}" pos="0 {y} 0">
        <joint name="hip_{side}" type="hinge" axis="0 -1 0" range="{s.hip_range[0]} {s.hip_range[1]}"/>
        <inertial pos="0 0 {-s.thigh_com_frac * s.thigh_length:.4f}" mass="{s.thigh_mass}" diaginertia="{th_i}"/>
        <geom name="thigh_{side}" type="capsule" fromto="0 0 0 0 0 {-s.thigh_length}" size="0.045" rgba="{rgba}" mass="0"/>
        <body name="shank_{side}" pos="0 0 {-s.thigh_length}">
          <joint name="knee_{side}" type="hinge" axis="0 1 0" range="{s.knee_range[0]} {s.knee_range[1]}"/>
          <inertial pos="0 0 {-s.shank_com_frac * s.shank_length:.4f}" mass="{s.shank_mass}" diaginertia="{sh_i}"/>
          <geom name="shank_{side}" type="capsule" fromto="0 0 0 0 0 {-s.shank_length}" size="0.035" rgba="{rgba}" mass="0"/>
          <body name="foot_{side}" pos="0 0 {-s.shank_length}">
            <joint name="ankle_{side}" type="hinge" axis="0 -1 0" range="{s.ankle_range[0]} {s.ankle_range[1]}"/>
            <inertial pos="{foot_com:.4f} 0 {-0.5 * s.ankle_height:.4f}" mass="{s.foot_mass}" diaginertia="{ft_i}"/>
            <geom name="sole_{side}" type="capsule" fromto="{-s.heel_back} 0 {-s.ankle_height + r} {toe_x} 0 {-s.ankle_height + r}" size="{r}" rgba="{rgba}" mass="0"/>
            <geom name="heel_{side}" class="contact" pos="{-s.heel_back} 0 {-s.ankle_height + r}"/>
            <geom name="toe_{side}" class="contact" pos="{toe_x} 0 {-s.ankle_height + r}"/>
          </body>
        </body>
      </body>"""

    return f"""<!-- Generated by mjx_walk.model.build_mjcf from RobotSpec: edit model.py, not this file. -->
<mujoco model="ranger_max_sagittal">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="{s.timestep}" iterations="{s.iterations}" ls_iterations="{s.ls_iterations}"
          integrator="Euler" cone="pyramidal" jacobian="dense">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <joint armature="{s.armature}" damping="{s.joint_damping}" limited="true"/>
    <geom contype="0" conaffinity="0" condim="3" friction="{s.friction} 0.005 0.0001"/>
    <motor ctrllimited="true"/>
    <default class="contact">
      <geom type="sphere" size="{r}" contype="0" conaffinity="1" condim="3" rgba="0.9 0.2 0.2 1" mass="0"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 -3 3" dir="0 1 -1"/>
    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="0" rgba="0.8 0.85 0.8 1"/>
    <body name="torso" pos="0 0 {s.leg_length}">
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" armature="0" damping="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" armature="0" damping="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" armature="0" damping="0"/>
      <inertial pos="0 0 {s.hat_com_frac * s.hat_length:.4f}" mass="{s.hat_mass:.4f}" diaginertia="{hat_i}"/>
      <geom name="trunk" type="capsule" fromto="0 0 0 0 0 {s.hat_length}" size="0.09" rgba="0.3 0.4 0.7 1" mass="0"/>
      <geom name="head" type="sphere" pos="0 0 {s.hat_length + 0.12}" size="0.1" rgba="0.3 0.4 0.7 1" mass="0"/>{leg("l", 0.08, "0.2 0.6 0.3 1")}{leg("r", -0.08, "0.7 0.5 0.2 1")}
    </body>
  </worldbody>
  <actuator>
    <motor name="hip_l" joint="hip_l" ctrlrange="{-s.hip_torque} {s.hip_torque}"/>
    <motor name="knee_l" joint="knee_l" ctrlrange="{-s.knee_torque} {s.knee_torque}"/>
    <motor name="ankle_l" joint="ankle_l" ctrlrange="{-s.ankle_torque} {s.ankle_torque}"/>
    <motor name="hip_r" joint="hip_r" ctrlrange="{-s.hip_torque} {s.hip_torque}"/>
    <motor name="knee_r" joint="knee_r" ctrlrange="{-s.knee_torque} {s.knee_torque}"/>
    <motor name="ankle_r" joint="ankle_r" ctrlrange="{-s.ankle_torque} {s.ankle_torque}"/>
  </actuator>
</mujoco>
"""


def load_model(spec: RobotSpec | None = None):
    """Compile the robot into a ``mujoco.MjModel`` (from the shipped XML for the default spec)."""
    import mujoco

    if spec is None and MODEL_XML.exists():
        return mujoco.MjModel.from_xml_path(str(MODEL_XML))
    return mujoco.MjModel.from_xml_string(build_mjcf(spec or RobotSpec()))


def model_hash(spec: RobotSpec = RobotSpec()) -> str:
    """Short content hash of the generated MJCF (recorded in policy files)."""
    return hashlib.sha256(build_mjcf(spec).encode()).hexdigest()[:16]


# MuJoCo solver settings a run may override on the compiled model (``grid --solver``; issue 43's
# levers): the robot and its policy stay the same (the policy's model hash is the nominal
# model's), only how the physics is solved changes.
SOLVER_KEYS = {"iterations": int, "ls_iterations": int, "impratio": float, "cone": str,
               "integrator": str}
_CONES = {"pyramidal": "mjCONE_PYRAMIDAL", "elliptic": "mjCONE_ELLIPTIC"}  # mujoco.mjtCone
_INTEGRATORS = {"Euler": "mjINT_EULER", "RK4": "mjINT_RK4", "implicit": "mjINT_IMPLICIT",
                "implicitfast": "mjINT_IMPLICITFAST"}  # mujoco.mjtIntegrator
# The cheaper solver settings measured against the nominal one (4 Newton iterations, 8
# line-search iterations, pyramidal cone, Euler), one at a time: name -> ``--solver`` text.
# ``bench --levers`` times each, ``experiments/solver_levers.py`` grades the shipped policy's
# grid under each.
SOLVER_LEVERS = {
    "nominal": "",
    "iterations 2, ls 4": "iterations=2,ls_iterations=4",
    "iterations 1, ls 4": "iterations=1,ls_iterations=4",
    "elliptic cone": "cone=elliptic",
    "implicitfast integrator": "integrator=implicitfast",
}


def parse_solver(text: str | None) -> tuple[tuple[str, object], ...]:
    """``KEY=VALUE[,KEY=VALUE...]`` of :data:`SOLVER_KEYS` -> sorted pairs (ValueError with one
    line on an unknown key or a bad value); None or '' -> ()."""
    if not text:
        return ()
    out = {}
    for part in text.split(","):
        k, sep, v = part.partition("=")
        k = k.strip()
        if not sep or k not in SOLVER_KEYS:
            raise ValueError(f"--solver: {part!r} is not KEY=VALUE with KEY one of "
                             f"{sorted(SOLVER_KEYS)}")
        v = v.strip()
        if k == "cone":
            if v not in _CONES:
                raise ValueError(f"--solver: cone must be one of {sorted(_CONES)}, got {v!r}")
        elif k == "integrator":
            if v not in _INTEGRATORS:
                raise ValueError(f"--solver: integrator must be one of {sorted(_INTEGRATORS)}, "
                                 f"got {v!r}")
        else:
            try:
                num = float(v)
            except ValueError:
                raise ValueError(f"--solver: {k} must be a number, got {v!r}") from None
            if not np.isfinite(num) or num <= 0 or (SOLVER_KEYS[k] is int and num != int(num)):
                raise ValueError(f"--solver: {k} must be a positive "
                                 f"{'whole number' if SOLVER_KEYS[k] is int else 'number'}, "
                                 f"got {v!r}")
            v = SOLVER_KEYS[k](num)
        out[k] = v
    return tuple(sorted(out.items()))


def apply_solver(m, solver: tuple[tuple[str, object], ...] = ()):
    """Write solver settings (:func:`parse_solver`) into a compiled ``mujoco.MjModel``'s
    ``opt`` in place; returns ``m``."""
    import mujoco

    for k, v in solver:
        if k == "cone":
            m.opt.cone = getattr(mujoco.mjtCone, _CONES[v])
        elif k == "integrator":
            m.opt.integrator = getattr(mujoco.mjtIntegrator, _INTEGRATORS[v])
        else:
            setattr(m.opt, k, v)
    return m


# RobotSpec fields a robot file may not change: the simulation and control rate (the control
# period and the actuation-delay steps are 4 ms throughout) and the solver (bench --levers).
SIM_FIELDS = ("timestep", "ctrl_substeps", "iterations", "ls_iterations", "gravity")


def spec_from_overrides(over: dict) -> RobotSpec:
    """A :class:`RobotSpec` with the field overrides of a robot file (``{"total_mass": 36.0}``):
    ValueError with one line for an unknown field, a non-number or a non-finite/non-positive
    value (``--robot ROBOT.json``, interface.md)."""
    if not isinstance(over, dict):
        raise ValueError("a robot file must hold a JSON object of RobotSpec fields")
    fields = {f.name: f for f in dataclasses.fields(RobotSpec)}
    unknown = sorted(set(over) - set(fields))
    if unknown:
        raise ValueError(f"robot: unknown fields {unknown}")
    fixed = sorted(set(over) & set(SIM_FIELDS))
    if fixed:
        raise ValueError(f"robot: {fixed} are simulation settings, not robot fields (the "
                         "controller runs at 250 Hz on 2 ms physics steps)")
    kw = {}
    for k, v in over.items():
        base = getattr(RobotSpec(), k)
        vals = v if isinstance(base, tuple) else [v]
        if isinstance(base, tuple) and (not isinstance(v, list) or len(v) != len(base)):
            raise ValueError(f"robot: {k} must be a list of {len(base)} numbers")
        if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in vals):
            raise ValueError(f"robot: {k} must be a number, got {v!r}")
        if not all(math.isfinite(x) for x in vals):
            raise ValueError(f"robot: {k} must be finite, got {v!r}")
        if not isinstance(base, tuple) and base > 0 and v <= 0:
            raise ValueError(f"robot: {k} must be > 0, got {v!r}")
        kw[k] = tuple(float(x) for x in v) if isinstance(base, tuple) else type(base)(v)
    return dataclasses.replace(RobotSpec(), **kw)


BODY_GEOMS = ("trunk", "head", "thigh_l", "shank_l", "thigh_r", "shank_r")


@dataclasses.dataclass(frozen=True)
class ModelConsts:
    """Index and mass tables the descriptors need, read once from an ``MjModel`` (numpy), and
    the spec's numbers the controller uses (lengths, torque limits, gravity): every robot
    constant the controller and descriptors see comes from here, so a ``--robot`` spec reaches
    them all."""

    body_mass: np.ndarray  # (nbody,)
    total_mass: float
    foot_geom_ids: np.ndarray  # (2, 2): [leg][heel, toe]
    foot_body_ids: np.ndarray  # (2,)
    shank_body_ids: np.ndarray  # (2,)
    torso_body_id: int
    contact_radius: float
    leg_length: float
    thigh_length: float
    shank_length: float
    hat_length: float  # m, hip to the top of the trunk (the head-height fall check)
    ankle_height: float  # m, ankle above the sole
    toe_lever: float  # m, the toe contact ahead of the ankle
    heel_lever: float  # m, the heel contact behind the ankle
    torque_limit: np.ndarray  # (6,) N m, actuator order (the controller's clip)
    gravity: float  # m/s^2
    # Every geom that is not a foot contact (trunk, head, thighs, shanks), for the fall check:
    # they do not collide with the floor, so touching it is detected geometrically.
    body_geom_ids: np.ndarray  # (n,)
    body_geom_half: np.ndarray  # (n,) capsule half-length (0 for a sphere), m
    body_geom_radius: np.ndarray  # (n,) m


def model_consts(mj_model, spec: RobotSpec = RobotSpec()) -> ModelConsts:
    """Read the index/mass tables from a compiled model."""
    import mujoco

    def gid(n: str) -> int:
        return mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, n)

    def bid(n: str) -> int:
        return mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, n)

    return ModelConsts(
        body_mass=np.asarray(mj_model.body_mass, dtype=np.float64).copy(),
        total_mass=float(np.sum(mj_model.body_mass)),
        foot_geom_ids=np.array([[gid("heel_l"), gid("toe_l")], [gid("heel_r"), gid("toe_r")]]),
        foot_body_ids=np.array([bid("foot_l"), bid("foot_r")]),
        shank_body_ids=np.array([bid("shank_l"), bid("shank_r")]),
        torso_body_id=bid("torso"),
        contact_radius=spec.contact_radius,
        leg_length=spec.leg_length,
        thigh_length=spec.thigh_length,
        shank_length=spec.shank_length,
        hat_length=spec.hat_length,
        ankle_height=spec.ankle_height,
        toe_lever=spec.foot_length - spec.heel_back,
        heel_lever=spec.heel_back,
        torque_limit=np.asarray(spec.torque_limits, dtype=np.float64),
        gravity=spec.gravity,
        body_geom_ids=np.array(ids := [gid(n) for n in BODY_GEOMS]),
        body_geom_half=np.array([float(mj_model.geom_size[i, 1]) if
                                 mj_model.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
                                 for i in ids]),
        body_geom_radius=np.array([float(mj_model.geom_size[i, 0]) for i in ids]),
    )
