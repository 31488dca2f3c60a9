"""The inverted-pendulum (IP) descriptive model: step-to-step map of the paper (section IV).

Sign convention (one for the whole project): angles and angular speeds are MAGNITUDES with forward
walking positive. ``omega`` is the stance-leg angular speed at mid-stance (leg vertical), rad/s.
``theta_sw`` is the step half-angle at touchdown (rad, > 0): the step length is 2 l sin(theta_sw).
``push`` is the push-off impulse (N s, >= 0) along the trailing leg just before heel strike.

Per step (point mass m at the hip, massless legs of length l):
  swing down   (omega^-)^2 = omega^2 + (2 g / l) (1 - cos theta)
  collisions   omega^+     = omega^- cos 2theta + (p / (m l)) sin 2theta
  swing up     omega'^2    = (omega^+)^2 - (2 g / l) (1 - cos theta)
The paper writes the collision with a minus sign: it belongs to a convention where forward rotation
is negative; in magnitudes (this module) the push adds speed.

A step runs from one mid-stance to the next: the hip travels l sin(theta) on each side of the leg
switch, so the step's average speed is v = 2 l sin(theta) / T with T = t(omega_k) + t(omega_{k+1}),
t(w) the pendulum time from vertical to theta at mid-stance speed w (``swing_time``).

Everything here is written against an array namespace (numpy, or jax.numpy inside jit): no JAX
import at module import time, no Python branching on array values.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from mjx_walk.arrays import namespace
from mjx_walk.model import RobotSpec

G = RobotSpec().gravity  # m/s^2, the robot model's (the interface's default g = 9.81)

# Gauss-Legendre rule on [-1, 1] for the swing-time quadrature (see ``swing_time``).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)


class ActionBounds(NamedTuple):
    """Bounds of the two IP actions (the RL action box [-1, 1]^2 maps affinely onto them).

    theta_min, theta_max: step half-angle (rad). 0.05 rad is a 9 cm step for l = 0.88 m;
      0.6 rad (a 1.07 m step) is past the longest human step at a run-walk transition.
    push_max: push-off impulse bound (N s). 70 N s is 2.7 m l (rad/s) for the 30 kg robot with
      l = 0.88 m: more than the steady push at 2 m/s (about 40 N s) with room for recovery.
    """

    theta_min: float = 0.05
    theta_max: float = 0.6
    push_max: float = 70.0


class TargetBox(NamedTuple):
    """The actions of a gait-tracking policy: a box around its target gait (theta*, p*).

    theta_sw in theta* +- theta_half_width (rad), push in p* +- push_half_width (N s), both also
    within ``ActionBounds``. On the robot the IP's push-off is an ankle torque late in stance
    (``po_gain`` x p, zero at some speeds), not the impulse of the model, so a policy that
    corrects by push-off does not carry over; ``push_half_width`` 0 keeps p* (as the controller's
    analytic search does) and the policy corrects by the step angle alone.
    """

    theta_half_width: float
    push_half_width: float


class RewardParams(NamedTuple):
    """Constants of the paper's reward r = c1 e_v + c2 e_sw + c3 e_p (dimensionless, max c1+c2+c3).

    e_v  = exp(-(|v - v_des| / v_scale)^a1)     speed tracking; v_scale 0.1 m/s and a1 = 1: the cusp
         at v = v_des makes exact tracking optimal whenever the other terms' slopes are smaller
         (a Gaussian, a1 = 2, would let the optimum drift below v_des); c1 = 0.5 dominates.
    e_sw = exp(-(d / T^2 / (sw_scale g))^a2)   swing effort, d = 2 l sin(theta) (m), T step time.
    e_p  = exp(-(p v / (e_scale m g l))^a3)    push-off work p v (J) over the robot's m g l.

    Why d/T^2 and not the paper's d/T: with d = 2 l sin(theta) the paper's d/T IS the step's average
    speed v, so a d/T term cannot tell two gaits of the same speed apart, and the push-off term
    alone drives the optimum to vanishing steps (the collision loss grows like theta^2). The swing
    leg must travel d in time T; its mean acceleration ~ d/T^2 grows with step frequency (Kuo 2001,
    "a simple model of bipedal walking predicts the preferred speed-step length relationship"),
    which restores the trade-off: push-off favours short steps, swing effort long ones. The
    defaults (a2 = a3 = 1, sw_scale = 1, e_scale = 0.4) came from a grid search for the closest
    match to the human law step ~ 0.7 m (v / 1.25 m/s)^0.42 with costs that matter (each term
    0.5-0.9 at 1-2 m/s). For l = 0.95 m (the first leg estimate; the robot's is 0.88 m),
    m = 30 kg the reward-optimal steady step is 0.35 m at
    0.2 m/s, 0.47 m at 0.5, 0.60 m at 1.25 and 0.61 m at 2 m/s (the human law: 0.32, 0.48, 0.70,
    0.85: within 35 %, shorter at speed). The scales are relative (g, m g l), so they carry over.
    """

    c1: float = 0.5
    c2: float = 0.25
    c3: float = 0.25
    a1: float = 1.0
    a2: float = 1.0
    a3: float = 1.0
    v_scale: float = 0.1
    sw_scale: float = 1.0
    e_scale: float = 0.4


class TrackingReward(NamedTuple):
    """Constants of the gait-tracking reward r = c1 e_v + c2 e_th + c3 e_p around a TARGET gait.

    The target (theta*, omega*, p*, v*) is a steady gait given from outside the IP model: the
    robot policy's own nominal step (``mjx_walk.optim.ip_dp.robot_target``), which its ES tuned
    per speed and slope on the full body. A table learned on the paper's reward targets the IP's
    own reward-optimal gait instead (``nominal_gait``: longer steps than the robot's at the same
    speed), and walks too slowly on the robot, whose ankle velocity control keeps steering to
    the orbit of its own theta*.
      e_v  = exp(-|v - v*| / v_scale)              the step's average speed vs the target's
      e_th = exp(-|theta - theta*| / theta_scale)  the step angle vs the target's
      e_p  = exp(-|p - p*| / push_scale)           the push-off vs the target's
    Every term is at its maximum on the target gait, so it is the optimal steady gait whatever
    the constants: the learned policy agrees with the robot's nominal step and differs only in
    how it corrects a disturbed omega. Scales: near the robot's gait (30 kg, l = 0.88 m) 0.1 rad
    of step angle moves omega_next as much as 2-8 N s of push-off (more at speed), so with
    theta_scale 0.1 rad and push_scale 10 N s a correction by push-off, where ``TargetBox``
    lets the push vary, costs 0.2-0.8 of the same correction by step angle. With the push kept
    at p* only theta_scale matters; the robot replays came out the same within 0.01 m/s for
    0.05, 0.1 and 0.2 rad (0.65-1.8 m/s, flat and +-10 deg, DP tables).
    """

    c1: float = 0.5
    c2: float = 0.25
    c3: float = 0.25
    v_scale: float = 0.1
    theta_scale: float = 0.1
    push_scale: float = 10.0


DEFAULT_REWARD = RewardParams()
DEFAULT_TRACKING = TrackingReward()
DEFAULT_BOUNDS = ActionBounds()


class Gait(NamedTuple):
    """A steady (period-one) IP gait; fields broadcast like the commanded speed.

    omega: mid-stance angular speed omega* (rad/s); theta_sw: step half-angle (rad);
    push: steady push-off p* = m l omega^- tan(theta) (N s); step_time: T (s);
    speed: 2 l sin(theta) / T (m/s);
    viable: bool, false where no steady gait of that speed exists within the bounds.
    """

    omega: Any
    theta_sw: Any
    push: Any
    step_time: Any
    speed: Any
    viable: Any


def _asfloat(xp: Any, x: Any) -> Any:
    return xp.asarray(x, dtype=float) if xp.__name__ == "numpy" else xp.asarray(x)


def step_map(
    omega: Any,
    theta_sw: Any,
    push: Any,
    *,
    g: float = G,
    leg: float = 1.0,
    mass: float = 1.0,
) -> tuple[Any, Any]:
    """One step of the IP walker, mid-stance to mid-stance.

    Args:
      omega: mid-stance angular speed (rad/s, forward positive), scalar or array.
      theta_sw: step angle at touchdown (rad), broadcastable with ``omega``.
      push: push-off impulse along the trailing leg (N s), broadcastable.
      g, leg, mass: gravity (m/s^2), leg length (m), point mass (kg).

    Returns:
      ``(omega_next, viable)``: the next mid-stance angular speed (0 where not viable) and a bool
      array, false where the walker falls back before mid-stance, where it would leave the ground
      (``l omega^2 > g cos theta`` just before or after the leg switch), or for a negative push.
    """
    xp = namespace(omega, theta_sw, push)
    omega = _asfloat(xp, omega)
    c = xp.cos(theta_sw)
    drop = (2.0 * g / leg) * (1.0 - c)
    w_minus = xp.sqrt(omega**2 + drop)
    w_plus = w_minus * xp.cos(2.0 * theta_sw) + push / (mass * leg) * xp.sin(2.0 * theta_sw)
    rest = w_plus**2 - drop
    no_flight = (leg * w_minus**2 <= g * c) & (leg * w_plus**2 <= g * c)
    viable = (rest >= 0.0) & (w_plus > 0.0) & no_flight & (push >= 0.0) & (omega >= 0.0)
    omega_next = xp.where(viable, xp.sqrt(xp.maximum(rest, 0.0)), 0.0)
    return omega_next, viable


def swing_time(omega: Any, theta_sw: Any, *, g: float = G, leg: float = 1.0) -> Any:
    """Pendulum time (s) from mid-stance (leg vertical, speed ``omega``) to angle ``theta_sw``.

    t = int_0^theta dphi / sqrt(omega^2 + (4 g / l) sin^2(phi / 2)). The substitution
    phi / 2 = (omega / k) sinh(u), k = sqrt(4 g / l), makes the integrand smooth even as omega -> 0
    (where t diverges like log(1 / omega)); a 12-point Gauss-Legendre rule then gives < 1e-9
    relative error. ``omega`` is floored at 1e-9 rad/s, so t stays finite (about 6 s for l = 1 m).
    By time reversal the same t is the swing-up time from -theta to mid-stance arriving at omega.

    Args:
      omega: mid-stance angular speed (rad/s), broadcastable with ``theta_sw``.
      theta_sw: stance angle (rad), in [0, pi).
      g, leg: gravity (m/s^2), leg length (m).
    Returns:
      t (s), the broadcast shape of the inputs.
    """
    xp = namespace(omega, theta_sw)
    w = xp.maximum(_asfloat(xp, omega), 1e-9)[..., None]
    th = _asfloat(xp, theta_sw)[..., None]
    kk = 4.0 * g / leg
    k = float(np.sqrt(kk))
    upper = xp.arcsinh(k * th / (2.0 * w))
    u = 0.5 * upper * (xp.asarray(_GL_X) + 1.0)
    x = (w / k) * xp.sinh(u)
    integrand = 2.0 * (w / k) * xp.cosh(u) / xp.sqrt(w**2 + kk * xp.sin(x) ** 2)
    return 0.5 * upper[..., 0] * xp.sum(xp.asarray(_GL_W) * integrand, axis=-1)


def step_time(
    omega: Any,
    theta_sw: Any,
    omega_next: Any = None,
    *,
    g: float = G,
    leg: float = 1.0,
) -> Any:
    """Step time T (s), mid-stance to mid-stance: down at ``omega``, up to ``omega_next``.

    Args:
      omega: mid-stance angular speed of this step (rad/s).
      theta_sw: step half-angle (rad).
      omega_next: next mid-stance speed (rad/s); ``None`` means a steady step (``omega`` again),
        i.e. the pendulum integrated from 0 to theta_sw and back.
      g, leg: gravity (m/s^2), leg length (m).
    Returns:
      T (s), broadcast shape of the inputs.
    """
    down = swing_time(omega, theta_sw, g=g, leg=leg)
    up = down if omega_next is None else swing_time(omega_next, theta_sw, g=g, leg=leg)
    return down + up


def steady_push(omega: Any, theta_sw: Any, *, g: float = G, leg: float = 1.0, mass: float = 1.0):
    """Push-off (N s) that makes the step steady: p = m l omega^- tan(theta_sw) keeps omega.

    Args/shapes as ``step_map``. Returns p, broadcast shape of the inputs.
    """
    xp = namespace(omega, theta_sw)
    w_minus = xp.sqrt(_asfloat(xp, omega) ** 2 + (2.0 * g / leg) * (1.0 - xp.cos(theta_sw)))
    return mass * leg * w_minus * xp.tan(theta_sw)


class StepOutcome(NamedTuple):
    """Everything one IP step produces (fields broadcast like the inputs).

    omega_next (rad/s, 0 where not viable), viable (bool), step_time T (s), speed v = d / T (m/s),
    swing_distance d = 2 l sin(theta) (m), reward (dimensionless, 0 where not viable).
    """

    omega_next: Any
    viable: Any
    step_time: Any
    speed: Any
    swing_distance: Any
    reward: Any


def reward(
    speed: Any,
    v_des: Any,
    swing_distance: Any,
    step_time_s: Any,
    push: Any,
    *,
    params: RewardParams = DEFAULT_REWARD,
    g: float = G,
    leg: float = 1.0,
    mass: float = 1.0,
) -> Any:
    """The paper's step reward r = c1 e_v + c2 e_sw + c3 e_p (see ``RewardParams`` for the terms).

    Args:
      speed: the step's average speed v (m/s); v_des: commanded speed (m/s).
      swing_distance: d = 2 l sin(theta_sw) (m); step_time_s: T (s); push: p (N s).
      params: reward constants; g, leg, mass: the IP (m/s^2, m, kg) for the work scale m g l.
    Returns:
      r, dimensionless in [0, c1 + c2 + c3], broadcast shape of the inputs. Viability is not
      checked here (``step`` zeroes the reward of a non-viable step).
    """
    xp = namespace(speed, v_des, swing_distance, step_time_s, push)
    e_v = xp.exp(-((xp.abs(speed - v_des) / params.v_scale) ** params.a1))
    sw = swing_distance / step_time_s**2 / (params.sw_scale * g)
    e_sw = xp.exp(-(sw**params.a2))
    work = xp.abs(push * speed) / (params.e_scale * mass * g * leg)
    e_p = xp.exp(-(work**params.a3))
    return params.c1 * e_v + params.c2 * e_sw + params.c3 * e_p


def tracking_reward(
    speed: Any,
    theta_sw: Any,
    push: Any,
    target: Gait,
    *,
    params: TrackingReward = DEFAULT_TRACKING,
) -> Any:
    """The gait-tracking step reward r = c1 e_v + c2 e_th + c3 e_p (see ``TrackingReward``).

    Args:
      speed: the step's average speed v (m/s); theta_sw (rad), push (N s): the step's actions.
      target: the target gait (``steady_gait``); its fields broadcast with the inputs.
      params: reward constants.
    Returns:
      r, dimensionless in [0, c1 + c2 + c3], broadcast shape of the inputs (viability is not
      checked here, as in ``reward``).
    """
    xp = namespace(speed, theta_sw, push, target.speed)
    e_v = xp.exp(-xp.abs(speed - target.speed) / params.v_scale)
    e_th = xp.exp(-xp.abs(theta_sw - target.theta_sw) / params.theta_scale)
    e_p = xp.exp(-xp.abs(push - target.push) / params.push_scale)
    return params.c1 * e_v + params.c2 * e_th + params.c3 * e_p


def step(
    omega: Any,
    theta_sw: Any,
    push: Any,
    v_des: Any,
    *,
    params: RewardParams | TrackingReward = DEFAULT_REWARD,
    target: Gait | None = None,
    g: float = G,
    leg: float = 1.0,
    mass: float = 1.0,
) -> StepOutcome:
    """One MDP transition: ``step_map`` plus step time, speed and reward.

    Args:
      omega (rad/s), theta_sw (rad), push (N s), v_des (m/s): broadcastable arrays or scalars.
      params: the paper's ``RewardParams`` (``reward`` against v_des) or, with ``target``, the
        ``TrackingReward`` constants (``tracking_reward`` against the target gait).
      target: None, or the target gait (fields broadcastable with the inputs).
      g, leg, mass: as ``reward`` and ``step_map``.
    Returns:
      a ``StepOutcome``. A non-viable step (``viable`` false, the walker falls or flies) has
      reward 0 and ends the episode; all rewards are positive, so falling forfeits the future.
    """
    xp = namespace(omega, theta_sw, push, v_des)
    omega_next, viable = step_map(omega, theta_sw, push, g=g, leg=leg, mass=mass)
    t = step_time(omega, theta_sw, omega_next, g=g, leg=leg)
    d = 2.0 * leg * xp.sin(theta_sw)
    v = d / t
    if target is None:
        if not isinstance(params, RewardParams):
            raise TypeError("ip.step: TrackingReward constants need a target gait")
        r = reward(v, v_des, d, t, push, params=params, g=g, leg=leg, mass=mass)
    else:
        if not isinstance(params, TrackingReward):
            raise TypeError("ip.step: a target gait needs TrackingReward constants")
        r = tracking_reward(v, theta_sw, push, target, params=params)
    return StepOutcome(omega_next, viable, t, v, d, xp.where(viable, r, 0.0))


def steady_gait(
    omega: Any, theta_sw: Any, *, g: float = G, leg: float = 1.0, mass: float = 1.0
) -> Gait:
    """The steady (period-one) gait through mid-stance speed ``omega`` with step angle
    ``theta_sw``, both given (e.g. the robot policy's nominal): p = ``steady_push``, T, speed.

    Args:
      omega: mid-stance angular speed (rad/s); theta_sw: step half-angle (rad); broadcastable.
      g, leg, mass: the IP (m/s^2, m, kg).
    Returns:
      a ``Gait`` (broadcast shape); ``viable`` false where the step leaves the ground.
    """
    xp = namespace(omega, theta_sw)
    w = _asfloat(xp, omega)
    th = _asfloat(xp, theta_sw) + 0.0 * w
    p = steady_push(w, th, g=g, leg=leg, mass=mass)
    t = step_time(w, th, g=g, leg=leg)
    _, ok = step_map(w, th, p, g=g, leg=leg, mass=mass)
    return Gait(w + 0.0 * th, th, p, t, 2.0 * leg * xp.sin(th) / t, ok)


def steady_omega(
    v_des: Any, theta_sw: Any, *, g: float = G, leg: float = 1.0, iters: int = 60
) -> Any:
    """Mid-stance speed omega (rad/s) of the steady gait with step angle theta and speed v_des.

    Solves swing_time(omega, theta) = l sin(theta) / v_des by bisection on [0, 2 sqrt(g / l)]
    (t is decreasing in omega); ``iters`` fixed halvings, jit-safe. Returns the broadcast shape.
    """
    xp = namespace(v_des, theta_sw)
    target = leg * xp.sin(theta_sw) / xp.maximum(_asfloat(xp, v_des), 1e-9)
    lo = xp.zeros_like(target)
    hi = xp.full_like(target, 2.0 * float(np.sqrt(g / leg)))
    for _ in range(iters):  # fixed unrolled bisection (static count), not a time loop
        mid = 0.5 * (lo + hi)
        slow = swing_time(mid, theta_sw, g=g, leg=leg) > target
        lo = xp.where(slow, mid, lo)
        hi = xp.where(slow, hi, mid)
    return 0.5 * (lo + hi)


def nominal_gait(
    v_des: Any,
    *,
    g: float = G,
    leg: float = 1.0,
    mass: float = 1.0,
    params: RewardParams = DEFAULT_REWARD,
    bounds: ActionBounds = DEFAULT_BOUNDS,
    n_theta: int = 221,
) -> Gait:
    """The target steady gait for a commanded speed: the reward-optimal period-one gait.

    Among the steady gaits of average speed exactly v_des (one per step angle theta: omega* from
    ``steady_omega``, p* = m l omega^- tan(theta)), pick the theta in ``bounds`` that maximises the
    step reward (speed term at its maximum, so: best swing-effort / push-off-work trade-off), on a
    grid of ``n_theta`` angles. A gait is not viable if it would leave the ground or needs a push
    above ``bounds.push_max``; such thetas are excluded.

    Args:
      v_des: commanded speed (m/s), scalar or array (numpy or jax).
      g, leg, mass: the IP (m/s^2, m, kg); params: reward constants; bounds: action bounds.
      n_theta: size of the step-angle search grid.
    Returns:
      a ``Gait`` with fields of v_des's shape.
    """
    xp = namespace(v_des)
    v = _asfloat(xp, v_des)[..., None]
    th = xp.asarray(np.linspace(bounds.theta_min, bounds.theta_max, n_theta))
    w = steady_omega(v, th, g=g, leg=leg)
    p = steady_push(w, th, g=g, leg=leg, mass=mass)
    t = step_time(w, th, g=g, leg=leg)
    d = 2.0 * leg * xp.sin(th)
    r = reward(d / t, v, d, t, p, params=params, g=g, leg=leg, mass=mass)
    _, ok = step_map(w, th, p, g=g, leg=leg, mass=mass)
    ok = ok & (p <= bounds.push_max)
    best = xp.argmax(xp.where(ok, r, -1.0), axis=-1)[..., None]

    def pick(a: Any) -> Any:
        return xp.take_along_axis(xp.broadcast_to(a, r.shape), best, axis=-1)[..., 0]

    return Gait(pick(w), pick(th), pick(p), pick(t), pick(d / t), xp.any(ok, axis=-1))
