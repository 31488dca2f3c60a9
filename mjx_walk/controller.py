"""The descriptive controller of Kumar & Ruina (section IV), written ONCE for numpy and jax.numpy.

Four parts, all in :func:`step`:
  1. supervisory state machine over foot contacts (stance leg, touchdown, mid-stance); "flight"
     (no foot on the floor) is only a flag here (``Info.flight``, summed as ``flight_time_s``):
     the controller keeps its stance assignment and laws through it, it changes no torque;
  2. balance: foot placement from an IP policy (theta_sw, push p) chosen at each mid-stance from
     omega_k, and velocity control by a linear policy from the orbital error to stance-ankle torque;
  3. posture: torso pitch (held by the stance hip), stance knee, swing-knee touchdown angle, each a
     policy of (v_des, slope), a table over speed x slope knots (see :mod:`mjx_walk.params`);
  4. joint PD with torque limits.
The robot is never made to track the pendulum: only its IP projection is steered.

No value-dependent Python branching: every choice is an ``xp.where``, so the function jits and
vmaps, and runs unchanged under numpy in the CPU runner.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from mjx_walk import descriptors as desc
from mjx_walk import ip, ip_policy
from mjx_walk.arrays import cond
from mjx_walk.model import RobotSpec
from mjx_walk.params import at_command

G = RobotSpec().gravity
_SPEC = RobotSpec()  # segment lengths for the swing-leg geometry
TORQUE_LIMIT = RobotSpec().torque_limits  # N m, actuator order
N_CANDIDATES = 13  # analytic IP policy: step angles searched around theta*
SEARCH_HALF_WIDTH = 0.12  # rad
SWING_TOE_UP = 0.1  # rad of swing-foot dorsiflexion for clearance
EXTEND_ANGLE = 0.15  # rad: extend the swing knee once the thigh is this close to its target
MAX_SWING = 0.7  # s
COP_TOE = 0.15  # m: usable centre-of-pressure lever ahead of the ankle (toe at 0.18)
COP_HEEL = 0.04  # m: behind the ankle (heel at 0.05)
MIN_STEP = 0.08  # m: the shortest step that counts as a touchdown


class CtrlState(NamedTuple):
    """Supervisory state carried between control steps (one environment)."""

    stance: Any  # int: 0 = left leg is stance, 1 = right
    t_step: Any  # s since the last touchdown
    steps: Any  # int: touchdowns so far
    mid_done: Any  # bool: mid-stance of this stance already passed
    omega_k: Any  # rad/s at the last mid-stance
    theta_sw: Any  # rad: current IP step-angle decision
    push: Any  # N s: current push-off decision
    foot_x: Any  # m: stance foot (ankle) position along the floor


class Info(NamedTuple):
    """Events and signals of one control step, for metrics and logs."""

    touchdown: Any  # bool
    foothold: Any  # m: new stance foot position (valid where touchdown)
    theta: Any  # IP angle of the stance leg
    flight: Any  # bool: no foot on the floor (a flag for metrics; no control mode of its own)
    stance_knee: Any  # rad: stance knee flexion


def nominal(xp, p: dict, v_des, slope, leg, mass):
    """Target gait of the IP for a command: theta*, omega* (mid-stance), push p*.

    ``p`` holds the parameter values at this command (:func:`mjx_walk.params.at_command`).

    omega* makes the pendulum's average speed over a step equal ``v_des``, using the small-angle
    swing time ``t = asinh(k theta / omega) / k`` (k = sqrt(g / l)) of one half-step.
    """
    theta_star = xp.clip(p["step_angle"], 0.05, 0.6)
    k = xp.sqrt(G / leg)
    v = xp.maximum(v_des, 0.05)
    # Closed form instead of ip.steady_omega's bisection: this runs every control step.
    omega_star = k * theta_star / xp.sinh(leg * k * xp.sin(theta_star) / v)
    push_star = ip.steady_push(omega_star, theta_star, g=G, leg=leg, mass=mass)
    return theta_star, omega_star, push_star


def ip_decision(xp, p: dict, omega_k, v_des, slope, leg, mass):
    """Foot placement policy at mid-stance: (theta_sw, push) from the IP state omega_k
    (``p`` at the command, :func:`mjx_walk.params.at_command`).

    Analytic mode: search step angles around theta* with the paper's step-to-step map for the one
    that brings the next mid-stance speed to omega* (one-step deadbeat where viable), then blend by
    ``fp_gain``. Table mode: the learned IP policy of :mod:`mjx_walk.ip_policy`.
    """
    def analytic():
        theta_star, omega_star, push_star = nominal(xp, p, v_des, slope, leg, mass)
        offs = xp.linspace(-SEARCH_HALF_WIDTH, SEARCH_HALF_WIDTH, N_CANDIDATES)
        cand = theta_star[..., None] + offs
        w_next, viable = ip.step_map(omega_k[..., None], cand, push_star[..., None], g=G,
                                     leg=leg[..., None], mass=mass)
        cost = xp.abs(w_next - omega_star[..., None]) + 10.0 * (1.0 - viable)
        best = xp.take_along_axis(cand, xp.argmin(cost, axis=-1)[..., None], axis=-1)[..., 0]
        return theta_star + p["fp_gain"] * (best - theta_star), push_star

    def table():
        return ip_policy.evaluate(p["ip_theta_table"], p["ip_push_table"], omega_k, v_des)

    return cond(xp, p["ip_mode"] > 0.5, table, analytic)


def initial_state(xp, p: dict, v_des, slope, leg: float, mass: float, foot_x) -> CtrlState:
    """Controller state at the start of an episode: left stance, the nominal IP decision."""
    v = xp.asarray(v_des) * 1.0
    p = at_command(xp, p, v, slope)
    theta_star, omega_star, push_star = nominal(xp, p, v, slope, xp.asarray(leg) * 1.0, mass)
    zero = 0.0 * v
    return CtrlState(
        stance=xp.asarray(0),
        t_step=zero,
        steps=xp.asarray(0),
        mid_done=xp.asarray(False),
        omega_k=omega_star,
        theta_sw=theta_star,
        push=push_star,
        foot_x=zero + foot_x,
    )


def _pd(kp_kd, err, rate):
    return kp_kd[0] * err - kp_kd[1] * rate


def step(xp, p: dict, cs: CtrlState, obs: desc.Obs, v_des, slope, dt: float, mass: float):
    """One control step.

    Args:
      xp: numpy or jax.numpy.
      p: parameter dict (:mod:`mjx_walk.params`), unbatched.
      cs: controller state; obs: descriptors of the current instant.
      v_des: commanded speed (m/s); slope (rad, uphill +); dt: control period (s);
      mass: total robot mass (kg).

    Returns:
      ``(ctrl, cs_next, info)`` with ctrl the 6 joint torques (N m) in actuator order
      ``[hip_l, knee_l, ankle_l, hip_r, knee_r, ankle_r]``, clipped to the limits.
    """
    p = at_command(xp, p, v_des, slope)  # the policies' values at this command
    # ---- 1. supervisory: touchdown of the swing foot switches the stance leg ------------------
    st0 = cs.stance
    sw0 = 1 - st0
    sw_contact = xp.where(sw0 == 0, obs.contact[0], obs.contact[1])
    ax_sw0 = xp.where(sw0 == 0, obs.ankle[0, 0], obs.ankle[1, 0])
    # A touchdown needs the swing foot ahead of the stance foot: a trailing toe scuff is no step.
    touchdown = sw_contact & (cs.t_step > p["min_swing"]) & (ax_sw0 > cs.foot_x + MIN_STEP)
    st = xp.where(touchdown, sw0, st0)
    t_step = xp.where(touchdown, 0.0, cs.t_step + dt)
    foot_x = xp.where(touchdown, ax_sw0, cs.foot_x)
    mid_done = cs.mid_done & ~touchdown
    flight = ~(obs.contact[0] | obs.contact[1])

    def leg(a):  # (2, ...) -> (stance, swing) values
        return xp.where(st == 0, a[0], a[1]), xp.where(st == 0, a[1], a[0])

    (h_st, k_st, a_st), (h_sw, k_sw, a_sw) = leg(obs.q)
    (hd_st, kd_st, ad_st), (hd_sw, kd_sw, ad_sw) = leg(obs.qd)

    # ---- 2a. balance: IP projection, mid-stance decision (foot placement policy) -------------
    theta, theta_dot, l_ip = desc.ip_state(xp, obs, foot_x, slope)
    crossing = (~mid_done) & (theta >= 0.0)
    omega_k = xp.where(crossing, theta_dot, cs.omega_k)
    theta_sw, push = cond(
        xp, crossing, lambda: ip_decision(xp, p, theta_dot, v_des, slope, l_ip, mass),
        lambda: (cs.theta_sw, cs.push))
    mid_done = mid_done | crossing

    # ---- 3. posture policies -----------------------------------------------------------------
    torso_target = slope + p["torso"]  # inertial: relative to minus gravity
    st_knee_target = p["st_knee"]
    sw_knee_td = p["sw_knee"]

    # ---- 2b. swing hip places the foot where the IP touches down at theta_sw ------------------
    v_fw = desc.forward_speed(xp, obs, slope)
    th_eff = theta_sw + p["fp_kv"] * (v_fw - v_des)
    x_target = obs.com[0] + obs.com[1] * xp.tan(th_eff - slope)
    # Hip-to-ankle vector of the landing pose; the thigh leads it by the knee's half-angle.
    dz = xp.maximum(obs.hip[1] - 0.06, 0.3)
    leg_angle = xp.arctan2(x_target - obs.hip[0], dz)
    l1, l2 = _SPEC.thigh_length, _SPEC.shank_length
    thigh_target = leg_angle + xp.arctan2(l2 * xp.sin(sw_knee_td), l1 + l2 * xp.cos(sw_knee_td))
    thigh_sw = h_sw - obs.pitch
    # Swing knee: flexed for clearance in early swing and while the thigh is still well short of
    # its landing angle (so the landing point, not a timer, sets the touchdown), then extended to
    # the touchdown angle; MAX_SWING caps the wait so an unreachable target cannot stall the step.
    short = (thigh_sw < thigh_target - EXTEND_ANGLE) & (t_step < MAX_SWING)
    flexed = (t_step < p["flex_time"]) | short
    sw_knee_target = xp.where(flexed, p["sw_flex"], sw_knee_td)
    thigh_sw_rate = hd_sw - obs.pitch_vel
    tau_sw_hip = _pd(p["swing_hip_pd"], thigh_target - thigh_sw, thigh_sw_rate)

    # Torso: the stance hip supplies the torso torque minus what the swing hip already applies.
    tau_torso = _pd(p["torso_pd"], torso_target - obs.pitch, obs.pitch_vel)
    tau_st_hip = tau_torso - tau_sw_hip

    # ---- 2c. velocity control: linear policy on the orbital-state error -> stance ankle --------
    _, omega_star, _ = nominal(xp, p, v_des, slope, l_ip, mass)
    e_now, l_now = desc.orbital(xp, theta, theta_dot, l_ip)
    e_star, l_star = desc.orbital(xp, 0.0 * theta, omega_star, l_ip)
    tau_vel = p["vel_gain"][0] * (e_star - e_now) + p["vel_gain"][1] * (l_star - l_now)
    push_on = theta > p["po_phase"] * theta_sw
    tau_po = xp.where(push_on, -p["po_gain"] * push, 0.0)
    # The ankle can only move the centre of pressure within the foot: clip the velocity-control
    # torque to what the heel/toe levers hold (else the foot rolls and the ankle loses authority),
    # and press a foot that rolled onto its heel back down (toes-up rotation is negative).
    tau_bal = xp.clip(tau_vel + p["vel_bias"], -COP_TOE * mass * G, COP_HEEL * mass * G)
    foot_rot = obs.pitch - h_st + k_st - a_st
    tau_flat = p["foot_flat_kp"] * xp.minimum(foot_rot, 0.0)
    tau_st_ankle = tau_bal + tau_po + tau_flat - p["st_ankle_damp"] * ad_st

    # ---- 4. joint PD ------------------------------------------------------------------------
    tau_st_knee = _pd(p["knee_pd"], st_knee_target - k_st, kd_st)
    tau_sw_knee = _pd(p["swing_knee_pd"], sw_knee_target - k_sw, kd_sw)
    a_sw_target = obs.pitch - h_sw + k_sw + SWING_TOE_UP  # swing foot parallel to the floor
    tau_sw_ankle = _pd(p["ankle_pd"], a_sw_target - a_sw, ad_sw)

    st_t = xp.stack([tau_st_hip, tau_st_knee, tau_st_ankle])
    sw_t = xp.stack([tau_sw_hip, tau_sw_knee, tau_sw_ankle])
    left = xp.where(st == 0, st_t, sw_t)
    right = xp.where(st == 0, sw_t, st_t)
    lim = xp.asarray(TORQUE_LIMIT)
    ctrl = xp.clip(xp.concatenate([left, right]), -lim, lim)

    cs_next = CtrlState(
        stance=st,
        t_step=t_step,
        steps=cs.steps + touchdown.astype(cs.steps.dtype),
        mid_done=mid_done,
        omega_k=omega_k,
        theta_sw=theta_sw,
        push=push,
        foot_x=foot_x,
    )
    info = Info(touchdown=touchdown, foothold=foot_x, theta=theta, flight=flight,
                stance_knee=k_st)
    return ctrl, cs_next, info
