"""Descriptors: the projection P from the full state to the IP description, for both backends.

Every function takes the array namespace ``xp`` (numpy or jax.numpy) and reads only fields that
``mujoco.MjData`` and ``mujoco.mjx.Data`` share (``qpos, qvel, xpos, xipos, cvel, subtree_com,
geom_xpos``), so the same code runs on CPU and in MJX. After ``mj_step``/``mjx.step`` the derived
fields (positions, ``cvel``) belong to the state at the start of that step: both runners read
them the same way, so they see the same (one physics step old) kinematics.

Slope frame: the floor is z = 0 and x runs along it; "up" for the pendulum is minus gravity,
``u = (sin sigma, cos sigma)`` in (x, z), forward along gravity's horizontal ``f = (cos, -sin)``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from mjx_walk import model as robot

CONTACT_EPS = 0.004  # m: a heel/toe sphere this close to the floor counts as touching
BODY_TOUCH = 0.005  # m: a non-foot geom this close to the floor is on it (a fall)
FALL_HIP_Z = 0.45  # m: a hip lower than this is a fall (x leg length / 0.80 m)
FALL_HEAD_Z = 0.6  # m: a head lower than this is a fall (x leg length / 0.80 m)
FALL_KNEE_Z = 0.08  # m: a knee lower than this is a fall
_NOMINAL_LEG = robot.RobotSpec().leg_length  # m, the leg the heights above are set for
_Q_LEG = np.asarray(robot.Q_LEG)  # (2, 3) qpos / qvel addresses [leg][hip, knee, ankle]
_XZ = np.array([0, 2])  # the x and z components of a 3-vector


class Obs(NamedTuple):
    """What the controller and the metrics see of one environment at one instant (SI units)."""

    com: Any  # (2,) CoM (x along ground, z above ground)
    com_vel: Any  # (2,)
    hip: Any  # (2,) hip (torso origin) position
    pitch: Any  # torso pitch about +y, rad (+ = lean forward), in the ground frame
    pitch_vel: Any
    q: Any  # (2, 3) [leg][hip, knee, ankle] joint angles
    qd: Any  # (2, 3)
    ankle: Any  # (2, 2) ankle positions [leg][x, z]
    contact: Any  # (2,) bool: the foot touches the floor
    knee_z: Any  # (2,) knee heights
    head_z: Any  # top of the trunk capsule height
    body_clearance: Any  # lowest point of any non-foot geom (trunk, head, thighs, shanks), m


def observe(xp, mc: robot.ModelConsts, d, ground_z=None) -> Obs:
    """Read an :class:`Obs` from ``mujoco.MjData`` or ``mjx.Data`` (single environment).

    ``ground_z``: None for the flat floor z = 0, or a function giving the ground height (m) at
    positions x (m) (a step terrain, :func:`mjx_walk.terrain.ground_z`); then foot contact,
    knee and head heights and the body clearance are measured from the ground under each point,
    as foot switches and a fall detector would measure them. Every other field is in world
    coordinates either way (the controller stays blind to the ground height)."""
    root = mc.torso_body_id
    c = d.subtree_com[root]
    cvel = d.cvel
    # Linear velocity of each body CoM = lin (at the tree's CoM) + ang x (xipos - c).
    v = cvel[:, 3:6] + xp.cross(cvel[:, 0:3], d.xipos - c)
    com_vel = xp.sum(xp.asarray(mc.body_mass)[:, None] * v, axis=0) / mc.total_mass
    qpos, qvel = d.qpos, d.qvel
    # Gathers (copies), never slices of d's arrays: on the CPU those are views of MjData, which
    # the next mj_step overwrites under the controller state that keeps them. A column first,
    # then a 1-D gather: numpy's 2-D fancy index costs three times as much.
    q, qd = qpos[_Q_LEG], qvel[_Q_LEG]
    fid = mc.foot_geom_ids  # (2, 2): [leg][heel, toe]
    geom_xpos = d.geom_xpos
    gz = geom_xpos[:, 2][fid]
    if ground_z is not None:
        gz = gz - ground_z(geom_xpos[:, 0][fid])
    # the lower of heel and toe (the radius after the min: rounding is monotone, so the same)
    contact = xp.minimum(gz[:, 0], gz[:, 1]) - mc.contact_radius < CONTACT_EPS
    xpos = d.xpos
    ankle = xpos[xp.asarray(mc.foot_body_ids)[:, None], _XZ]  # (2, 2) [leg][x, z]
    knee_ids = xp.asarray(mc.shank_body_ids)
    knee_z = xpos[:, 2][knee_ids]
    hip = xpos[root][_XZ]
    pitch = qpos[robot.Q_PITCH]
    head_z = xpos[root, 2] + mc.hat_length * xp.cos(pitch)
    # Lowest point of each capsule/sphere: centre height - |axis_z| * half-length - radius
    # (geom_xmat is (ngeom, 9) in MjData and (ngeom, 3, 3) in mjx.Data).
    gids = xp.asarray(mc.body_geom_ids)
    xmat = d.geom_xmat.reshape(-1, 9)
    axis_z = xmat[:, 8][gids]
    half = xp.asarray(mc.body_geom_half)
    low = geom_xpos[:, 2][gids] - xp.abs(axis_z) * half - xp.asarray(mc.body_geom_radius)
    if ground_z is not None:
        # the ground under the lower end of the capsule's axis (under its centre, a shank
        # whose ankle end stands before a kerb would read the kerb's height)
        x_low = geom_xpos[:, 0][gids] - xp.where(axis_z < 0.0, -1.0, 1.0) * half * xmat[:, 2][gids]
        low = low - ground_z(x_low)
        knee_z = knee_z - ground_z(xpos[:, 0][knee_ids])
        head_z = head_z - ground_z(hip[0])
    return Obs(
        com=c[_XZ],
        com_vel=com_vel[0::2],
        hip=hip,
        pitch=pitch,
        pitch_vel=qvel[robot.Q_PITCH],
        q=q,
        qd=qd,
        ankle=ankle,
        contact=contact,
        knee_z=knee_z,
        head_z=head_z,
        body_clearance=xp.min(low),
    )


def gravity_frame(xp, vec_x, vec_z, slope):
    """Components (forward, up) of a ground-frame (x, z) vector in the gravity frame."""
    s, c = xp.sin(slope), xp.cos(slope)
    return vec_x * c - vec_z * s, vec_x * s + vec_z * c


def ip_state(xp, obs: Obs, foot_x, slope):
    """IP leg angle theta (rad, + = CoM ahead of the foot), rate (rad/s) and length (m).

    The stance foot point is the ankle's projection on the floor, ``(foot_x, 0)``.
    """
    rf, ru = gravity_frame(xp, obs.com[0] - foot_x, obs.com[1], slope)
    vf, vu = gravity_frame(xp, obs.com_vel[0], obs.com_vel[1], slope)
    l2 = rf * rf + ru * ru
    theta = xp.arctan2(rf, ru)
    theta_dot = (ru * vf - rf * vu) / l2
    return theta, theta_dot, xp.sqrt(l2)


def orbital(xp, theta, theta_dot, leg, g: float = robot.RobotSpec().gravity):
    """Orbital parameters of the current stance, per unit mass: energy E (J/kg) and angular
    momentum about the stance foot L (m^2/s). Between stance changes (no ankle torque) the point
    -mass pendulum conserves E; a stance change switches orbits."""
    energy = 0.5 * leg * leg * theta_dot * theta_dot + g * leg * xp.cos(theta)
    momentum = leg * leg * theta_dot
    return energy, momentum


def forward_speed(xp, obs: Obs, slope):
    """CoM speed along the gravity-frame forward direction, m/s."""
    vf, _ = gravity_frame(xp, obs.com_vel[0], obs.com_vel[1], slope)
    return vf


def fallen(xp, obs: Obs, slope, mc: robot.ModelConsts):
    """True if the robot fell: any non-foot body (trunk, head, thigh, shank) touches the floor,
    the torso is low or pitched over, a knee is near the floor, or the state is non-finite.
    The hip and head heights scale with the robot's leg (:data:`FALL_HIP_Z`, :data:`FALL_HEAD_Z`
    are the shipped robot's, 0.80 m legs)."""
    bad = xp.logical_not(xp.all(xp.isfinite(
        xp.concatenate([obs.com, obs.com_vel, obs.q.reshape(-1)]))))
    touch = obs.body_clearance < BODY_TOUCH
    s = mc.leg_length / _NOMINAL_LEG  # exactly 1.0 for the shipped robot
    low = (touch | (obs.hip[1] < FALL_HIP_Z * s) | (xp.min(obs.knee_z) < FALL_KNEE_Z)
           | (obs.head_z < FALL_HEAD_Z * s))
    pitched = xp.abs(obs.pitch) > 1.0
    return bad | low | pitched
