"""What one episode is, independent of the simulator: initial state, external forces, and the
per-control-step bookkeeping. The MJX rollout and the CPU runner both call these functions, so a
scenario means exactly the same thing on either backend."""

from __future__ import annotations

import numpy as np

from mjx_walk import controller, descriptors, metrics, params, variation
from mjx_walk import model as robot
from mjx_walk.scenario import Scenario, extra_gravity_force

CTRL_SUBSTEPS = robot.RobotSpec().ctrl_substeps  # physics steps per control step (4 ms control)
INIT_NOISE = 0.01  # rad / rad/s: per-seed initial-state noise (seed 0 has none)
LEAN0 = 0.03  # rad: standing start leans the straight legs forward about the ankles


def nominal_state(xp, speed, slope, walking, spec: robot.RobotSpec | None = None):
    """Noise-free initial (qpos (9,), qvel (9,)) of a scenario, for numpy or jax.numpy.

    ``rest``: standing still on both flat feet, legs straight and tilted LEAN0 forward.
    ``walking``: the same pose moving at the commanded speed ``speed`` (m/s), pivoting about the
    feet (the torso translates; hips and ankles rotate so the feet stay on the floor).
    Upright with respect to gravity: on a slope (rad) the torso pitches by the slope and the
    straight legs lean LEAN0 beyond it, so the CoM starts just ahead of the feet in the gravity
    frame.
    """
    spec = spec or robot.RobotSpec()
    leg = spec.leg_length
    lean = LEAN0 + slope
    v = xp.where(walking, speed, 0.0)
    w = v / leg
    zero = 0.0 * lean
    qpos, qvel = [zero] * 9, [zero] * 9
    qpos[robot.Q_Z] = leg * xp.cos(lean) - leg + 0.001
    qpos[robot.Q_PITCH] = zero + slope
    qvel[robot.Q_X] = zero + v
    for hip, _knee, ankle in robot.Q_LEG:
        qpos[hip] = slope - lean
        qpos[ankle] = zero + lean
        qvel[hip] = 0.0 - w  # +0.0 at rest, as the zeros around it
        qvel[ankle] = zero + w
    return xp.stack(qpos), xp.stack(qvel)


INIT_QVEL_NOISE_WEIGHTS = np.r_[5.0, 0.0, 1.0, np.ones(6)]  # x, z, pitch, joints (per unit noise)


def initial_state(scn: Scenario, spec: robot.RobotSpec | None = None):
    """Initial (qpos, qvel) as numpy arrays for one scenario: :func:`nominal_state`, plus the
    seed's initial-state noise (seed 0 has none)."""
    qpos, qvel = nominal_state(np, float(scn.speed), float(scn.slope), bool(scn.walking), spec)
    seed = int(scn.seed)
    if seed:
        rng = np.random.default_rng(seed)
        qpos[3:] += INIT_NOISE * rng.standard_normal(6)
        qvel[:] += INIT_NOISE * rng.standard_normal(9) * INIT_QVEL_NOISE_WEIGHTS
    return qpos, qvel


def push_on(xp, scn: Scenario, t):
    """True while the push acts at time ``t`` (s): ``[push_start, push_start + push_duration)``."""
    return (t >= scn.push_start) & (t < scn.push_start + scn.push_duration)


def external_forces(xp, mc: robot.ModelConsts, scn: Scenario, t, *, on=None):
    """(nbody, 6) ``xfrc_applied``: slope gravity on every body plus the push on the torso.

    The push is horizontal (perpendicular to gravity), forward positive, active in
    ``[push_start, push_start + push_duration)`` (:func:`push_on`). The slope force follows the
    scenario's ``mass_scale`` (the bodies it acts on are that much heavier). ``on``: the push
    state instead of the time (``t`` unused): the forces are constant in an episode but for
    the push, so the CPU runner computes both once.
    """
    f = extra_gravity_force(xp, xp.asarray(mc.body_mass) * scn.mass_scale, scn.slope)
    if on is None:
        on = push_on(xp, scn, t)
    fp = xp.where(on, scn.push_force, 0.0)
    push = xp.stack([fp * xp.cos(scn.slope), 0.0 * fp, -fp * xp.sin(scn.slope)])
    sel = (xp.arange(f.shape[0]) == mc.torso_body_id)[:, None]
    f = f + xp.where(sel, push[None, :], 0.0)
    return xp.concatenate([f, xp.zeros_like(f)], axis=1)


def policy_at(xp, p: dict, scn: Scenario) -> dict:
    """The policy's values at the scenario's command (:func:`mjx_walk.params.at_command`): what
    :func:`start` and :func:`act` take, resolved once per episode."""
    return params.at_command(xp, p, scn.speed, scn.slope)


def start(xp, p: dict, mc: robot.ModelConsts, d, scn: Scenario, duration: float):
    """Controller state and metric accumulators at t = 0 (``d`` after forward kinematics;
    ``p`` from :func:`policy_at`)."""
    obs = descriptors.observe(xp, mc, d)
    cs = controller.initial_state(xp, p, scn.speed, scn.slope, mc.leg_length,
                                  mc.total_mass, obs.ankle[0, 0], obs.qd, obs.pitch_vel,
                                  obs.com[0])
    acc = metrics.init(xp, obs.com[0], duration)
    return cs, acc


def act(xp, p: dict, mc: robot.ModelConsts, cs, d, scn: Scenario, dt: float, *,
        noise_step=None, ground=None):
    """Observe and run the controller (``p`` from :func:`policy_at`): (obs, ctrl, cs_next,
    info). ``noise_step`` (the control-step index, int): the controller sees the joint angles
    and rates with the scenario's ``obs_noise`` (:func:`mjx_walk.variation.noisy`); the returned
    ``obs`` is always the true state (for the metrics and the fall check). ``ground``: the
    ground profile (m) of uneven terrain (:func:`mjx_walk.terrain.ground_z`): contacts and the
    fall check are measured from the ground under each point."""
    gz = None
    if ground is not None:
        from mjx_walk import terrain

        gz = terrain.ground_z(xp, ground)
    obs = descriptors.observe(xp, mc, d, gz)
    seen = obs if noise_step is None else variation.noisy(xp, obs, scn.obs_noise, scn.seed,
                                                          noise_step)
    ctrl, cs, info = controller.step(xp, p, cs, seen, scn.speed, scn.slope, dt, mc)
    return obs, ctrl, cs, info


def record(xp, acc: metrics.Acc, obs, ctrl, info, scn: Scenario, t, dt: float, qd_act,
           mc: robot.ModelConsts, diverged=False):
    """Update the metric accumulators after one control period ending at ``t``; ``diverged``
    marks a physics step that produced a non-finite state (counted as a fall)."""
    return metrics.update(
        xp, acc, t=t, dt=dt, com_x=obs.com[0],
        v_fw=obs.com_vel[0],  # along the ground, as every speed metric
        fell_now=descriptors.fallen(xp, obs, scn.slope, mc) | diverged,
        touchdown=info.touchdown, tau_max=mc.torque_limit,
        foothold=info.foothold, ctrl=ctrl, qd_act=qd_act, stance_knee=info.stance_knee,
        flight=info.flight, push_start=xp.where(scn.push_force != 0.0, scn.push_start, 1e9),
        push_sign=xp.where(scn.push_force < 0.0, -1.0, 1.0),
    )


def summarize(xp, acc, scn: Scenario, mc: robot.ModelConsts) -> dict:
    return metrics.summarize(xp, acc, speed_cmd=scn.speed, push_start=scn.push_start,
                             push_force=scn.push_force,
                             total_mass=mc.total_mass * scn.mass_scale)
