"""Episode metrics, accumulated step by step and reduced at the end, for both runners.

:func:`init`, :func:`update` and :func:`summarize` take the array namespace ``xp`` so that the MJX
rollout reduces on device and the CPU runner computes exactly the same numbers. Step ``i`` runs
from touchdown ``i-1`` (the episode start for ``i = 0``) to touchdown ``i``; its speed is the mean
forward CoM speed (CoM displacement along the floor over its duration).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from mjx_walk.arrays import shortcut
from mjx_walk.model import RobotSpec

MAX_STEPS = 160  # touchdowns recorded per episode (60 s at 0.4 s a step needs 150)
SPEED_TOL = 0.10  # within 10 % of the command
MEAN_WINDOW_S = 5.0
PEAK_WINDOW_S = 3.0  # push: peak speed looked for in this window after the push starts
G = RobotSpec().gravity
NO_PEAK = 1e3  # m/s: the peak accumulator's start value (no sample in the push window yet)
TAU_MAX = np.array(RobotSpec().torque_limits)  # the shipped robot's actuator limits, N m


KNEE_MAX_DEG = 10.0  # acceptance: mean stance-knee flexion at most this (near straight)
CADENCE_MAX = 2.5  # acceptance: touchdowns per second at most this (human walking ~1.8-2.2)


def speed_error(xp, mean_speed, speed_cmd):
    """Relative speed error |mean_speed - speed_cmd| / speed_cmd (dimensionless, elementwise):
    the one definition behind acceptance, fitness, the grid table, heat maps and reports.
    ``mean_speed`` is the CoM speed along the ground over the last 5 s (``summarize``)."""
    return xp.abs(mean_speed - speed_cmd) / xp.maximum(speed_cmd, 1e-6)


def accepted(xp, fell, mean_speed, speed_cmd, stance_knee_deg, cadence):
    """Elementwise: the run walks like the paper's grid asks: no fall, mean speed over the last
    5 s within 10 % of the command, mean stance-knee flexion <= 10 deg, cadence <= 2.5 steps/s."""
    err = speed_error(xp, mean_speed, speed_cmd)
    return (~fell) & (err <= SPEED_TOL) & (stance_knee_deg <= KNEE_MAX_DEG) & (
        cadence <= CADENCE_MAX)


def acceptance(r: dict) -> bool:
    """:func:`accepted` for one run (a ``replay``/``grid`` JSON object)."""
    return bool(accepted(np, np.bool_(r["fell"]), r["mean_speed"], r["speed_cmd"],
                         r["mean_stance_knee_deg"], r["cadence_steps_per_s"]))


class Acc(NamedTuple):
    """Running accumulators of one episode."""

    t: Any
    fell: Any
    fall_time: Any
    n_td: Any  # int
    td_time: Any  # (MAX_STEPS,)
    td_foot: Any  # (MAX_STEPS,)
    td_com: Any  # (MAX_STEPS,)
    com_x0: Any
    com_x: Any
    com_mark: Any  # CoM x when the last-5-s window opened
    t_mark: Any
    window: Any  # s: length of the mean-speed window
    work: Any  # J of positive joint work
    knee_sum: Any
    torque_sum: Any  # sum over control steps of mean((tau / tau_max)^2)
    knee_n: Any
    peak_speed: Any  # extreme CoM speed in the push's direction, times its sign (>= 0)
    flight_time: Any
    prev_ctrl: Any  # (6,) torque of the previous control period, N m
    chatter_sum: Any  # sum over control periods (after the first) of mean((dtau / tau_max)^2)


def init(xp, com_x0, duration: float) -> Acc:
    z = 0.0 * com_x0
    return Acc(
        t=z, fell=xp.asarray(False), fall_time=z - 1.0, n_td=xp.asarray(0),
        td_time=xp.zeros(MAX_STEPS) + z, td_foot=xp.zeros(MAX_STEPS) + z,
        td_com=xp.zeros(MAX_STEPS) + z, com_x0=com_x0 + z, com_x=com_x0 + z,
        com_mark=com_x0 + z, t_mark=z + max(duration - MEAN_WINDOW_S, 0.0),
        window=z + min(duration, MEAN_WINDOW_S), work=z,
        knee_sum=z, torque_sum=z, knee_n=z, peak_speed=z - NO_PEAK, flight_time=z,
        prev_ctrl=xp.zeros(TAU_MAX.shape) + z, chatter_sum=z,
    )


def update(xp, acc: Acc, *, t, dt, com_x, v_fw, fell_now, touchdown, foothold, ctrl, qd_act,
           stance_knee, flight, push_start, push_sign=1.0, tau_max=TAU_MAX) -> Acc:
    """Accumulate one control period ``dt`` ending at time ``t`` (frozen once fallen).
    ``tau_max``: the robot's actuator limits (N m, actuator order), the torque and chatter
    terms' scale.

    ``push_sign``: +1 for a forward push (the peak is the largest forward speed), -1 for a
    backward one (the most negative)."""
    alive = xp.logical_not(acc.fell)  # not ~: fast on the CPU runner's scalars (arrays.fnp)
    fell = acc.fell | fell_now
    fall_time = xp.where(alive & fell_now, t, acc.fall_time)
    live = alive & xp.logical_not(fell_now)
    td = live & touchdown & (acc.n_td < MAX_STEPS)
    idx = xp.minimum(acc.n_td, MAX_STEPS - 1)

    def write():
        hit = (xp.arange(MAX_STEPS) == idx) & td
        return (xp.where(hit, t, acc.td_time), xp.where(hit, foothold, acc.td_foot),
                xp.where(hit, com_x, acc.td_com))

    # the (MAX_STEPS,) records change only at a touchdown: numpy writes them only then
    td_time, td_foot, td_com = shortcut(xp, td, write, (acc.td_time, acc.td_foot, acc.td_com))
    power = xp.sum(xp.maximum(ctrl * qd_act, 0.0))
    in_mark = (t >= acc.t_mark) & (t - dt < acc.t_mark)
    in_peak = (t >= push_start) & (t <= push_start + PEAK_WINDOW_S)
    return Acc(
        t=xp.where(live, t, acc.t), fell=fell, fall_time=fall_time,
        n_td=acc.n_td + xp.where(td, 1, 0),
        td_time=td_time, td_foot=td_foot, td_com=td_com, com_x0=acc.com_x0,
        com_x=xp.where(live, com_x, acc.com_x),
        com_mark=xp.where(in_mark, xp.where(live, com_x, acc.com_x), acc.com_mark),
        t_mark=acc.t_mark,
        window=acc.window,
        work=acc.work + xp.where(live, power * dt, 0.0),
        knee_sum=acc.knee_sum + xp.where(live, stance_knee, 0.0),
        torque_sum=acc.torque_sum + xp.where(live, xp.mean((ctrl / tau_max) ** 2), 0.0),
        knee_n=acc.knee_n + xp.where(live, 1.0, 0.0),
        peak_speed=xp.where(live & in_peak, xp.maximum(acc.peak_speed, push_sign * v_fw),
                            acc.peak_speed),
        flight_time=acc.flight_time + xp.where(live & flight, dt, 0.0),
        prev_ctrl=xp.where(live, ctrl, acc.prev_ctrl),
        chatter_sum=acc.chatter_sum + xp.where(
            live & (acc.knee_n > 0), xp.mean(((ctrl - acc.prev_ctrl) / tau_max) ** 2), 0.0),
    )


def _first_run_of_three(xp, ok, start):
    """First index i >= start with ok[i], ok[i+1], ok[i+2]; -1 if none."""
    n = ok.shape[-1]
    ok3 = ok[..., : n - 2] & ok[..., 1 : n - 1] & ok[..., 2:]
    idx = xp.arange(n - 2)
    cand = ok3 & (idx >= start)
    return xp.where(cand.any(-1), xp.argmax(cand, axis=-1), -1)


def step_starts(xp, acc: Acc):
    """(MAX_STEPS,) start time of each step (the previous touchdown; the first step from 0)."""
    return xp.concatenate([xp.zeros(1) + 0.0 * acc.t, acc.td_time[:-1]])


def step_speeds(xp, acc: Acc):
    """(MAX_STEPS,) speeds of each step and their validity mask."""
    valid = xp.arange(MAX_STEPS) < acc.n_td
    prev_t = step_starts(xp, acc)
    prev_x = xp.concatenate([acc.com_x0[None] + xp.zeros(1), acc.td_com[:-1]])
    dt = xp.maximum(acc.td_time - prev_t, 1e-6)
    return xp.where(valid, (acc.td_com - prev_x) / dt, 0.0), valid


def summarize(xp, acc: Acc, *, speed_cmd, push_start, push_force, total_mass: float) -> dict:
    """Reduce accumulators to the scalar metrics of interface.md (``replay`` JSON keys)."""
    v, valid = step_speeds(xp, acc)
    ok = valid & (xp.abs(v - speed_cmd) <= SPEED_TOL * xp.maximum(speed_cmd, 1e-6))
    steps_to_speed = _first_run_of_three(xp, ok, 0)
    push_step = xp.argmax((acc.td_time > push_start) | ~valid)
    rec = _first_run_of_three(xp, ok, push_step)
    recovery_steps = xp.where(rec >= 0, rec - push_step, -1)
    # The steps that end after the push starts: the slowest one's speed and the longest one's
    # duration (a walker's recovery: none slower than half the command, none much longer than
    # a nominal step; basin.grid_summary)
    after = valid & (acc.td_time > push_start)
    prev_t = step_starts(xp, acc)
    push_min_step_speed = xp.min(xp.where(after, v, 1e9))
    push_max_step_time = xp.max(xp.where(after, acc.td_time - prev_t, 0.0))
    # The window is the last MEAN_WINDOW_S of the scenario; a robot that fell before it opened
    # stands still in it (its CoM is frozen at the fall).
    mark = xp.where(acc.fell & (acc.fall_time < acc.t_mark), acc.com_x, acc.com_mark)
    mean_speed = (acc.com_x - mark) / acc.window
    dist = xp.maximum(acc.com_x - acc.com_x0, 1e-3)
    # Gait over the mean-speed window: touchdowns in it per second, and the mean distance
    # between successive footholds in it.
    in_w = valid & (acc.td_time > acc.t_mark + 1e-6) & ~(acc.fell & (acc.fall_time < acc.t_mark))
    n_w = in_w.sum()
    first = xp.argmax(in_w)
    last = xp.maximum(acc.n_td - 1, 0)
    step_len = xp.where(n_w >= 2, (acc.td_foot[last] - acc.td_foot[first])
                        / xp.maximum(n_w - 1, 1), 0.0)
    return {
        "fell": acc.fell,
        "fall_time_s": acc.fall_time,
        "steps": acc.n_td,
        "mean_speed": mean_speed,
        "steps_to_speed": steps_to_speed,
        "recovery_steps": xp.where(push_force != 0.0, recovery_steps, -1),
        "push_min_step_speed": xp.where((push_force != 0.0) & after.any(),
                                        push_min_step_speed, 0.0),
        "push_max_step_time_s": xp.where(push_force != 0.0, push_max_step_time, 0.0),
        "peak_speed": xp.where(acc.peak_speed <= -NO_PEAK, 0.0,
                               xp.where(push_force < 0.0, -acc.peak_speed, acc.peak_speed)),
        "cost_of_transport": acc.work / (total_mass * G * dist),
        "mean_stance_knee_deg": xp.rad2deg(acc.knee_sum / xp.maximum(acc.knee_n, 1.0)),
        "distance": acc.com_x - acc.com_x0,
        "torque_use": acc.torque_sum / xp.maximum(acc.knee_n, 1.0),
        "torque_chatter": xp.sqrt(acc.chatter_sum / xp.maximum(acc.knee_n - 1.0, 1.0)),
        "flight_time_s": acc.flight_time,
        "cadence_steps_per_s": n_w / acc.window,
        "mean_step_length_m": step_len,
        "sim_s": acc.t,
    }


def to_json(summary: dict, acc: Acc | None, scenario, *, duration: float, backend: str,
            controller: str, policy: str, wall_s: float, lists: bool = True) -> dict:
    """The ``replay`` JSON object from a (numpy) summary of one episode."""
    s = {k: np.asarray(v).item() for k, v in summary.items()}
    f = float(np.asarray(scenario.push_force))
    push = None
    if f != 0.0:
        push = {
            "force_n": f,
            "duration_s": float(np.asarray(scenario.push_duration)),
            "start_s": float(np.asarray(scenario.push_start)),
            "peak_speed": s["peak_speed"],
            "recovery_steps": None if s["recovery_steps"] < 0 else int(s["recovery_steps"]),
            # of the steps that end after the push starts (None: no step did)
            "min_step_speed": (float(s["push_min_step_speed"])
                               if s["push_max_step_time_s"] > 0 else None),
            "max_step_time_s": (float(s["push_max_step_time_s"])
                                if s["push_max_step_time_s"] > 0 else None),
        }
    out = {
        "speed_cmd": float(np.asarray(scenario.speed)),
        "slope_deg": float(np.rad2deg(np.asarray(scenario.slope))),
        "duration_s": float(duration),
        "backend": backend,
        "controller": controller,
        "policy": policy,
        "start": "walking" if bool(np.asarray(scenario.walking)) else "rest",
        "seed": int(np.asarray(scenario.seed)),
        "fell": bool(s["fell"]),
        "fall_time_s": float(s["fall_time_s"]) if s["fell"] else None,
        "steps": int(s["steps"]),
        "mean_speed": float(s["mean_speed"]),
        "speed_error": float(speed_error(np, s["mean_speed"], np.asarray(scenario.speed))),
        "steps_to_speed": None if s["steps_to_speed"] < 0 else int(s["steps_to_speed"]),
        "push": push,
        "cost_of_transport": float(s["cost_of_transport"]),
        "mean_stance_knee_deg": float(s["mean_stance_knee_deg"]),
        "distance_m": float(s["distance"]),
        "flight_time_s": float(s["flight_time_s"]),
        "torque_use": float(s["torque_use"]),
        "torque_chatter": float(s["torque_chatter"]),
        "cadence_steps_per_s": float(s["cadence_steps_per_s"]),
        "mean_step_length_m": float(s["mean_step_length_m"]),
        "sim_s": float(s["sim_s"]),
        "wall_s": float(wall_s),
    }
    from mjx_walk import variation  # the run's model and sensing variations

    out.update(variation.record(scenario))
    if lists and acc is not None:
        n = int(np.asarray(acc.n_td))
        v, _ = step_speeds(np, Acc(*[np.asarray(a) for a in acc]))
        out["touchdown_times_s"] = [float(x) for x in np.asarray(acc.td_time)[:n]]
        out["footholds_x"] = [float(x) for x in np.asarray(acc.td_foot)[:n]]
        out["step_speeds"] = [float(x) for x in v[:n]]
    return out
