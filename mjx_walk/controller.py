"""The descriptive controller of Kumar & Ruina (section IV), written ONCE for numpy and jax.numpy.

Four parts, each a small pure function that :func:`step` composes (:func:`supervise`,
:func:`balance` + :func:`swing_leg` + :func:`velocity`, :func:`posture`, joint PD in each):
  1. supervisory state machine over foot contacts (stance leg, touchdown, mid-stance); "flight"
     (no foot on the floor) is only a flag here (``Info.flight``, summed as ``flight_time_s``):
     the controller keeps its stance assignment and laws through it, it changes no torque; a
     back step (``back_step`` on, controller_version 4) catches a pendulum that swings back
     behind the stance foot (a backward push it cannot vault, or a standing start that drifts
     backward and never steps: from rest only after ``START_BACK_T``): the swing foot goes
     behind the capture point and its landing there is a touchdown;
  2. balance: foot placement from an IP policy (theta_sw, push p) chosen at each mid-stance from
     omega_k, and velocity control by a linear policy from the orbital error to stance-ankle torque;
     with ``speed_trim`` on (controller_version 7) both aim at the command plus an integral of
     the step speed's error (:func:`speed_trim`);
  3. posture: torso pitch (held by the stance hip), stance knee, swing-knee touchdown angle, each a
     policy of (v_des, slope), a table over speed x slope knots (see :mod:`mjx_walk.params`);
  4. joint PD with torque limits; with ``pred_lead`` > 0 (controller_version 6) the joint loops
     act on the joint state predicted that far ahead (:func:`predict`), against actuation
     latency; with ``pred_smith`` > 0 (controller_version 8) the prediction also counts the
     torques already commanded that have not acted yet (a Smith predictor).
The robot is never made to track the pendulum: only its IP projection is steered.

No value-dependent Python branching: every choice is an ``xp.where``, so the function jits and
vmaps, and runs unchanged under numpy in the CPU runner (there under :data:`mjx_walk.arrays.fnp`,
numpy with fast paths for scalars: hence ``xp.logical_not`` rather than ``~`` on the flags).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from mjx_walk import descriptors as desc
from mjx_walk import ip, ip_policy
from mjx_walk.arrays import cond, shortcut
from mjx_walk.model import ModelConsts, RobotSpec

# Every robot number (mass, segment lengths, foot levers, torque limits) comes from the
# ModelConsts that step() takes (built from the robot's RobotSpec): nothing here is tuned for
# one robot's 0.80 m legs or 30 kg, but SMITH_B (the predictor's torque-to-acceleration table,
# measured on the shipped robot; its term is off, pred_smith 0, in every policy but the
# latency one).
G = RobotSpec().gravity  # m/s^2, physics (not a robot field: model.SIM_FIELDS)
N_CANDIDATES = 13  # analytic IP policy: step angles searched around theta*
SEARCH_HALF_WIDTH = 0.12  # rad
SWING_TOE_UP = 0.1  # rad of swing-foot dorsiflexion for clearance
EXTEND_ANGLE = 0.15  # rad: extend the swing knee once the thigh is this close to its target
MAX_SWING = 0.7  # s
PRED_ACC_LIMIT = 200.0  # rad/s^2: clip of the finite-difference accelerations of predict()
# The Smith term of predict(): d(acceleration of the stance hip, knee, ankle, swing hip, knee,
# ankle and the torso pitch)/d(torque at the stance hip, knee, ankle, swing hip, knee, ankle),
# rad/s^2 per N m, of this robot in single stance, contacts on (MuJoCo's qacc by finite
# differences at 277 instants of nominal walks at 0.4-1.6 m/s, mean;
# the smith probe of docs/history.md)
SMITH_B = (
    (3.958, 4.910, 1.860, 1.617, 0.269, -0.170),
    (4.910, 9.310, 4.615, 0.492, 0.301, -0.005),
    (1.863, 4.609, 5.159, -0.035, 0.194, 0.086),
    (1.619, 0.475, -0.047, 4.548, 5.415, -0.177),
    (0.269, 0.301, 0.192, 5.348, 16.169, 2.197),
    (-0.169, -0.003, 0.086, -0.177, 2.222, 31.053),
    (1.033, 0.163, -0.123, 0.988, 0.046, -0.104),
)
PRED_PERIODS = 3  # the torque history of the Smith term: up to 12 ms of lead at 4 ms
COP_TOE_MARGIN = 0.03  # m: the usable centre-of-pressure lever stops this short of the toe
COP_HEEL_MARGIN = 0.01  # m: and this short of the heel (shipped robot: 0.15 and 0.04 m)
MIN_STEP = 0.08  # m: the shortest step that counts as a touchdown
BACK_RATE = 0.05  # rad/s: the IP swinging back (theta < 0) faster than this calls a back step
BACK_MARGIN = 0.05  # m: a back step lands this far behind the capture point
START_BACK_T = 0.5  # s: before the first touchdown a back step is called only after this long
BACK_HIP = 40.0  # N m: swing-hip torque limit of a back step
TRIM_START_STEPS = 4  # the speed trim integrates from this many touchdowns on (past the start)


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
    back: Any  # bool: a back step is under way (the IP falls back behind the foot)
    qd_prev: Any  # (2, 3) joint rates seen at the last control step (predict())
    pitch_vel_prev: Any  # torso pitch rate seen at the last control step
    v_trim: Any  # m/s: the speed trim, added to the command the IP layer aims at (v_ref)
    x_td: Any  # m: CoM position along the floor at the last touchdown (the trim's step speed)
    u_hist: Any  # (PRED_PERIODS + 1, 6): torques commanded 1, 2, ... periods ago (predict())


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
    theta_star, omega_star = nominal_omega(xp, p, v_des, leg)
    push_star = ip.steady_push(omega_star, theta_star, g=G, leg=leg, mass=mass)
    return theta_star, omega_star, push_star


def nominal_omega(xp, p: dict, v_des, leg):
    """theta* (rad) and omega* (rad/s) of :func:`nominal`, without the push (what the velocity
    law needs every control step)."""
    theta_star = xp.clip(p["step_angle"], 0.05, 0.6)
    k = xp.sqrt(G / leg)
    v = xp.maximum(v_des, 0.05)
    # Closed form instead of ip.steady_omega's bisection: this runs every control step.
    omega_star = k * theta_star / xp.sinh(leg * k * xp.sin(theta_star) / v)
    return theta_star, omega_star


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
        # expand_dims, not x[..., None]: on the CPU (arrays.fnp) a scalar may be a Python float
        def col(x):
            return xp.expand_dims(x, -1)

        cand = col(theta_star) + offs
        w_next, viable = ip.step_map(col(omega_k), cand, col(push_star), g=G, leg=col(leg),
                                     mass=mass)
        cost = xp.abs(w_next - col(omega_star)) + 10.0 * (1.0 - viable)
        best = xp.take_along_axis(cand, xp.argmin(cost, axis=-1)[..., None], axis=-1)[..., 0]
        return theta_star + p["fp_gain"] * (best - theta_star), push_star

    def table():
        return ip_policy.evaluate(p["ip_theta_table"], p["ip_push_table"], omega_k, v_des)

    return cond(xp, p["ip_mode"] > 0.5, table, analytic)


def initial_state(xp, p: dict, v_des, slope, leg: float, mass: float, foot_x, qd=None,
                  pitch_vel=None, com_x=None) -> CtrlState:
    """Controller state at the start of an episode: left stance, the nominal IP decision
    (``p`` at the command, :func:`mjx_walk.params.at_command`); ``qd`` (2, 3) and
    ``pitch_vel``: the rates at t = 0 (zero if None), the predictor's first "last rates";
    ``com_x``: the CoM along the floor at t = 0 (``foot_x`` if None); the speed trim starts
    at 0."""
    v = xp.asarray(v_des) * 1.0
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
        back=xp.asarray(False),
        qd_prev=(xp.zeros((2, 3)) if qd is None else xp.asarray(qd)) + zero,
        pitch_vel_prev=(zero if pitch_vel is None else xp.asarray(pitch_vel) + zero),
        v_trim=zero,
        x_td=zero + (foot_x if com_x is None else com_x),
        u_hist=xp.zeros((PRED_PERIODS + 1, 6)) + zero,
    )


def speed_trim(xp, p: dict, cs: CtrlState, obs: desc.Obs, ph: Phase, v_des, dt: float):
    """The speed trim (controller_version 7): an integral of the step speed's error, added to
    the command that the IP layer (foot placement, stance-ankle velocity law) aims at, so that
    the walker's steady speed meets the command where the IP model's target gait does not
    (the robot is not an IP). At each touchdown from the :data:`TRIM_START_STEPS`-th on (not
    ending a back step): ``v_trim += gain * clip(v_des - step speed, +-err_max)``, clipped to
    ``+-max``, with ``p["speed_trim"] = [gain, max, err_max]`` (gain 0: off, bit for bit the
    controller before). The error clip keeps a push (a large, brief error, the IP layer's job)
    from winding the trim up: it corrects a steady bias at most ``gain * err_max`` a step.
    Returns ``(v_trim, x_td)`` after this control step."""
    gain, cap, err_max = p["speed_trim"][0], p["speed_trim"][1], p["speed_trim"][2]
    v_step = (obs.com[0] - cs.x_td) / xp.maximum(cs.t_step + dt, 1e-3)
    err = xp.clip(v_des - v_step, -err_max, err_max)
    use = ph.touchdown & (cs.steps >= TRIM_START_STEPS) & xp.logical_not(cs.back)
    trim = xp.where(use, xp.clip(cs.v_trim + gain * err, -cap, cap), cs.v_trim)
    return trim, xp.where(ph.touchdown, obs.com[0], cs.x_td)


def predict(xp, p: dict, cs: CtrlState, obs: desc.Obs, dt: float) -> desc.Obs:
    """The joint loops' view against actuation latency: joint angles, rates and torso pitch
    (and its rate) predicted ``p["pred_lead"]`` seconds ahead at second order, from the rates
    and the accelerations of the last control period (finite differences of the rates seen,
    clipped to +-``PRED_ACC_LIMIT``): ``x + lead xd + lead^2 xdd / 2``, ``xd + lead xdd``.
    A lead of 0 returns the same values (bit for bit).

    With ``p["pred_smith"]`` = s > 0 (controller_version 8) the prediction over the lead's
    k = round(lead / dt) periods also counts the torques already commanded that have not acted
    yet (a Smith predictor): the last period's acceleration acted under the command of k + 1
    periods ago, so period j of the lead accelerates by
    ``s * SMITH_B @ (u[k - 1 - j] - u[k])`` more (``u[r]``: the command of r + 1 periods ago,
    :data:`SMITH_B` in the stance/swing frame of the present stance leg). s = 0 adds exactly
    nothing. A lead that is not the actuation delay mispredicts: the lead is the robot's
    latency, a property of the robot (docs/history.md, the Smith term)."""
    lead = p["pred_lead"]

    def ahead():
        acc = xp.clip((obs.qd - cs.qd_prev) / dt, -PRED_ACC_LIMIT, PRED_ACC_LIMIT)
        acc_p = xp.clip((obs.pitch_vel - cs.pitch_vel_prev) / dt, -PRED_ACC_LIMIT,
                        PRED_ACC_LIMIT)
        h = 0.5 * lead * lead
        dx, dv = cond(xp, p["pred_smith"] != 0.0, lambda: _smith(xp, p, cs, lead, dt),
                      lambda: (xp.zeros(7), xp.zeros(7)))  # numpy skips the term when off
        return obs._replace(q=obs.q + lead * obs.qd + h * acc + dx[:6].reshape(2, 3),
                            qd=obs.qd + lead * acc + dv[:6].reshape(2, 3),
                            pitch=obs.pitch + lead * obs.pitch_vel + h * acc_p + dx[6],
                            pitch_vel=obs.pitch_vel + lead * acc_p + dv[6])

    return shortcut(xp, lead != 0.0, ahead, obs)  # lead 0: obs itself, numpy skips the sums


_B_LEFT = np.asarray(SMITH_B)  # left leg in stance: the stance/swing frame is actuator order
_SWAP = np.array([3, 4, 5, 0, 1, 2])
# C order, as np.where of the two has always returned it: B @ u rounds differently for a
# Fortran-ordered B, and arrays.fnp.where hands back the table itself
_B_RIGHT = np.ascontiguousarray(np.concatenate([_B_LEFT[:6][_SWAP][:, _SWAP],
                                                _B_LEFT[6:][:, _SWAP]]))


def _smith(xp, p: dict, cs: CtrlState, lead, dt: float):
    """The Smith term of :func:`predict`: the change of the predicted angles (and pitch) and
    rates, ``(dx, dv)`` of shape (7,), that the torques in flight make over the lead."""
    b_act = xp.where(cs.stance == 0, xp.asarray(_B_LEFT), xp.asarray(_B_RIGHT))
    k = xp.round(lead / dt)
    rows = xp.arange(PRED_PERIODS + 1)
    u_old = xp.sum((rows == k)[:, None] * cs.u_hist, axis=0)
    dx = dv = xp.zeros(7)
    for j in range(PRED_PERIODS):
        def period(j=j, dx=dx, dv=dv):
            u_j = xp.sum((rows == k - 1 - j)[:, None] * cs.u_hist, axis=0)
            da = xp.where(j < k, p["pred_smith"] * (b_act @ (u_j - u_old)), 0.0)
            return dx + (k - j - 0.5) * dt * dt * da, dv + dt * da

        # a period beyond the lead adds zeros: numpy skips it
        dx, dv = shortcut(xp, j < k, period, (dx, dv))
    return dx, dv


def _pd(kp_kd, err, rate):
    return kp_kd[0] * err - kp_kd[1] * rate


class Phase(NamedTuple):
    """The supervisor's view of this control step (one environment)."""

    touchdown: Any  # bool: the swing foot landed, the legs switch now
    stance: Any  # int: stance leg after the switch
    t_step: Any  # s since the last touchdown
    foot_x: Any  # m: stance foot (ankle) position along the floor
    mid_done: Any  # bool: mid-stance of this stance already passed (before this step)
    flight: Any  # bool: no foot on the floor (a flag)


class Legs(NamedTuple):
    """Joint angles and rates of the stance and swing legs, each ``(hip, knee, ankle)``."""

    st: Any
    sw: Any
    st_rate: Any
    sw_rate: Any


class Balance(NamedTuple):
    """The IP projection of this step and the foot-placement decision in force."""

    theta: Any  # rad, stance-leg IP angle
    theta_dot: Any  # rad/s
    leg: Any  # m, IP leg length
    omega_k: Any  # rad/s at the last mid-stance
    theta_sw: Any  # rad, step angle decision
    push: Any  # N s, push-off decision
    mid_done: Any  # bool, mid-stance passed (after this step)
    back: Any  # bool, a back step is under way


def supervise(xp, p: dict, cs: CtrlState, obs: desc.Obs, dt: float) -> Phase:
    """1. Supervisory state machine: a touchdown of the swing foot (after ``min_swing`` and ahead
    of the stance foot: a trailing toe scuff is no step; during a back step, behind it) switches
    the stance leg."""
    sw0 = 1 - cs.stance
    sw_contact = xp.where(sw0 == 0, obs.contact[0], obs.contact[1])
    ax_sw0 = xp.where(sw0 == 0, obs.ankle[0, 0], obs.ankle[1, 0])
    landed = sw_contact & (cs.t_step > p["min_swing"])
    back_td = landed & cs.back & (ax_sw0 < cs.foot_x - MIN_STEP)
    touchdown = (landed & (ax_sw0 > cs.foot_x + MIN_STEP)) | back_td
    return Phase(
        touchdown=touchdown,
        stance=xp.where(touchdown, sw0, cs.stance),
        t_step=xp.where(touchdown, 0.0, cs.t_step + dt),
        foot_x=xp.where(touchdown, ax_sw0, cs.foot_x),
        # a back step lands behind the CoM: that stance starts past its mid-stance
        mid_done=(cs.mid_done & xp.logical_not(touchdown)) | back_td,
        flight=xp.logical_not(obs.contact[0] | obs.contact[1]),
    )


def split_legs(xp, obs: desc.Obs, stance) -> Legs:
    """Joint states of the stance and swing legs for stance leg ``stance`` (0 left, 1 right)."""
    def leg(a):
        return xp.where(stance == 0, a[0], a[1]), xp.where(stance == 0, a[1], a[0])

    st, sw = leg(obs.q)
    st_rate, sw_rate = leg(obs.qd)
    return Legs(st, sw, st_rate, sw_rate)


def balance(xp, p: dict, cs: CtrlState, obs: desc.Obs, ph: Phase, v_des, slope,
            mass: float) -> Balance:
    """2a. The IP projection; at mid-stance (theta crosses 0) the foot-placement policy picks
    the next step angle and push-off from omega_k (:func:`ip_decision`)."""
    theta, theta_dot, l_ip = desc.ip_state(xp, obs, ph.foot_x, slope)
    crossing = xp.logical_not(ph.mid_done) & (theta >= 0.0)
    theta_sw, push = cond(
        xp, crossing, lambda: ip_decision(xp, p, theta_dot, v_des, slope, l_ip, mass),
        lambda: (cs.theta_sw, cs.push))
    # Back step: the IP swings back behind the stance foot (a backward push that it cannot vault);
    # from the first touchdown on, or from rest once START_BACK_T has passed without one (a
    # standing start on an uphill sways back briefly before its first step; one nudged backward
    # never steps at all and falls), latched until the swing foot lands behind the stance foot.
    started = (cs.steps >= 1) | (cs.t_step > START_BACK_T)
    falls_back = (p["back_step"] > 0.5) & (theta < 0.0) & (theta_dot < -BACK_RATE) & started
    back = xp.logical_not(ph.touchdown) & (cs.back | falls_back)
    return Balance(theta=theta, theta_dot=theta_dot, leg=l_ip,
                   omega_k=xp.where(crossing, theta_dot, cs.omega_k), theta_sw=theta_sw,
                   push=push, mid_done=ph.mid_done | crossing, back=back)


def swing_leg(xp, p: dict, obs: desc.Obs, legs: Legs, bal: Balance, t_step, v_des, slope,
              mc: ModelConsts):
    """2b. Foot placement by the swing leg: the swing hip drives the thigh to the landing pose
    where the IP touches down at theta_sw (with CoM-speed feedback ``fp_kv``); the swing knee is
    flexed for clearance, then extended to the touchdown policy's angle; the swing foot is held
    parallel to the floor. During a back step the landing point is ``BACK_MARGIN`` behind the
    LIP capture point (CoM + velocity / sqrt(g / z)) and the swing hip's torque is capped at
    ``BACK_HIP`` (the swing foot starts loaded on the floor: a full-gain hip swing pushes the
    robot over it). Returns ``(tau_hip, tau_knee, tau_ankle)`` of the swing leg (N m)."""
    h_sw, k_sw, a_sw = legs.sw
    hd_sw, kd_sw, ad_sw = legs.sw_rate
    sw_knee_td = p["sw_knee"]
    v_fw = desc.forward_speed(xp, obs, slope)
    th_eff = bal.theta_sw + p["fp_kv"] * (v_fw - v_des)
    x_target = obs.com[0] + obs.com[1] * xp.tan(th_eff - slope)
    # Back step: the IP falls back behind the stance foot; land behind the capture point
    x_cp = obs.com[0] + obs.com_vel[0] * xp.sqrt(xp.maximum(obs.com[1], 0.3) / G)
    x_target = xp.where(bal.back, x_cp - BACK_MARGIN, x_target)
    # Hip-to-ankle vector of the landing pose; the thigh leads it by the knee's half-angle.
    dz = xp.maximum(obs.hip[1] - mc.ankle_height, 0.3)
    leg_angle = xp.arctan2(x_target - obs.hip[0], dz)
    l1, l2 = mc.thigh_length, mc.shank_length
    thigh_target = leg_angle + xp.arctan2(l2 * xp.sin(sw_knee_td), l1 + l2 * xp.cos(sw_knee_td))
    thigh_sw = h_sw - obs.pitch
    # Swing knee: flexed for clearance in early swing and while the thigh is still well short of
    # its landing angle (so the landing point, not a timer, sets the touchdown), then extended to
    # the touchdown angle; MAX_SWING caps the wait so an unreachable target cannot stall the step.
    far = xp.where(bal.back, xp.abs(thigh_sw - thigh_target), thigh_target - thigh_sw)
    short = (far > EXTEND_ANGLE) & (t_step < MAX_SWING)
    flexed = (t_step < p["flex_time"]) | short
    sw_knee_target = xp.where(flexed, p["sw_flex"], sw_knee_td)
    tau_hip = _pd(p["swing_hip_pd"], thigh_target - thigh_sw, hd_sw - obs.pitch_vel)
    tau_hip = xp.where(bal.back, xp.clip(tau_hip, -BACK_HIP, BACK_HIP), tau_hip)
    tau_knee = _pd(p["swing_knee_pd"], sw_knee_target - k_sw, kd_sw)
    a_sw_target = obs.pitch - h_sw + k_sw + SWING_TOE_UP  # swing foot parallel to the floor
    tau_ankle = _pd(p["ankle_pd"], a_sw_target - a_sw, ad_sw)
    return tau_hip, tau_knee, tau_ankle


def posture(xp, p: dict, obs: desc.Obs, legs: Legs, slope, tau_sw_hip):
    """3. Posture: the torso pitch policy (inertial, relative to minus gravity) is held by the
    stance hip, which supplies the torso torque minus what the swing hip already applies; the
    stance knee tracks its policy. Returns ``(tau_st_hip, tau_st_knee)`` (N m)."""
    tau_torso = _pd(p["torso_pd"], slope + p["torso"] - obs.pitch, obs.pitch_vel)
    tau_st_knee = _pd(p["knee_pd"], p["st_knee"] - legs.st[1], legs.st_rate[1])
    return tau_torso - tau_sw_hip, tau_st_knee


def cop_levers(mc: ModelConsts) -> tuple[float, float]:
    """The usable centre-of-pressure levers (m) ahead of and behind the ankle."""
    return mc.toe_lever - COP_TOE_MARGIN, mc.heel_lever - COP_HEEL_MARGIN


def velocity(xp, p: dict, obs: desc.Obs, legs: Legs, bal: Balance, v_des, slope, mass: float,
             levers: tuple[float, float]):
    """2c. Velocity control: a linear policy on the orbital-state error (energy, angular momentum
    about the stance foot, against the target gait's orbit) gives the stance-ankle torque, plus
    the push-off late in stance; clipped to what the foot's heel/toe levers hold. N m."""
    h_st, k_st, a_st = legs.st
    _, omega_star = nominal_omega(xp, p, v_des, bal.leg)
    e_now, l_now = desc.orbital(xp, bal.theta, bal.theta_dot, bal.leg)
    e_star, l_star = desc.orbital(xp, 0.0 * bal.theta, omega_star, bal.leg)
    tau_vel = p["vel_gain"][0] * (e_star - e_now) + p["vel_gain"][1] * (l_star - l_now)
    push_on = bal.theta > p["po_phase"] * bal.theta_sw
    tau_po = xp.where(push_on, -p["po_gain"] * bal.push, 0.0)
    # The ankle can only move the centre of pressure within the foot: clip the velocity-control
    # torque to what the heel/toe levers hold (else the foot rolls and the ankle loses authority),
    # and press a foot that rolled onto its heel back down (toes-up rotation is negative).
    toe, heel = levers
    tau_bal = xp.clip(tau_vel + p["vel_bias"], -toe * mass * G, heel * mass * G)
    foot_rot = obs.pitch - h_st + k_st - a_st
    tau_flat = p["foot_flat_kp"] * xp.minimum(foot_rot, 0.0)
    return tau_bal + tau_po + tau_flat - p["st_ankle_damp"] * legs.st_rate[2]


def step(xp, p: dict, cs: CtrlState, obs: desc.Obs, v_des, slope, dt: float,
         mc: ModelConsts):
    """One control step: supervisor, balance (foot placement, velocity), posture, joint PD.

    Args:
      xp: numpy or jax.numpy.
      p: the parameter values at this command, unbatched (:func:`mjx_walk.params.at_command`
        of the policy: the command is constant in an episode, so the runners resolve the
        tables once per episode, not every control step).
      cs: controller state; obs: descriptors of the current instant.
      v_des: commanded speed (m/s); slope (rad, uphill +); dt: control period (s);
      mc: the robot's constants (:func:`mjx_walk.model.model_consts`): total mass, segment
        lengths, foot levers, torque limits.

    Returns:
      ``(ctrl, cs_next, info)`` with ctrl the 6 joint torques (N m) in actuator order
      ``[hip_l, knee_l, ankle_l, hip_r, knee_r, ankle_r]``, clipped to the limits.
    """
    ph = supervise(xp, p, cs, obs, dt)
    v_ref = v_des + cs.v_trim  # what the IP layer aims at (v_des while the trim is off)
    mass = mc.total_mass
    bal = balance(xp, p, cs, obs, ph, v_ref, slope, mass)
    seen = predict(xp, p, cs, obs, dt)  # the joint loops' view (``obs`` itself at lead 0)
    legs = split_legs(xp, seen, ph.stance)
    tau_sw = swing_leg(xp, p, seen, legs, bal, ph.t_step, v_des, slope, mc)
    tau_st_hip, tau_st_knee = posture(xp, p, seen, legs, slope, tau_sw[0])
    tau_st_ankle = velocity(xp, p, seen, legs, bal, v_ref, slope, mass, cop_levers(mc))
    v_trim, x_td = speed_trim(xp, p, cs, obs, ph, v_des, dt)

    st_t = (tau_st_hip, tau_st_knee, tau_st_ankle)
    left = ph.stance == 0
    # actuator order [hip_l, knee_l, ankle_l, hip_r, knee_r, ankle_r]: stance leg's, swing leg's
    u = xp.stack([xp.where(left, a, b) for a, b in zip(st_t + tau_sw, tau_sw + st_t,
                                                       strict=True)])
    ctrl = xp.clip(u, xp.asarray(-mc.torque_limit), xp.asarray(mc.torque_limit))

    cs_next = CtrlState(
        stance=ph.stance,
        t_step=ph.t_step,
        steps=cs.steps + xp.where(ph.touchdown, 1, 0),
        mid_done=bal.mid_done,
        omega_k=bal.omega_k,
        theta_sw=bal.theta_sw,
        push=bal.push,
        foot_x=ph.foot_x,
        back=bal.back,
        qd_prev=obs.qd,
        pitch_vel_prev=obs.pitch_vel,
        v_trim=v_trim,
        x_td=x_td,
        u_hist=xp.concatenate([ctrl[None], cs.u_hist[:-1]]),
    )
    info = Info(touchdown=ph.touchdown, foothold=ph.foot_x, theta=bal.theta, flight=ph.flight,
                stance_knee=xp.where(ph.stance == 0, obs.q[0, 1], obs.q[1, 1]))  # as measured
    return ctrl, cs_next, info
