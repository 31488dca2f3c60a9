"""Push-recovery basins: impulse x push phase within the step, measured on the robot and
predicted by the inverted-pendulum (IP) model of :mod:`mjx_walk.ip`.

A basin at one command is built in three parts:

1. :func:`reference_step`: a push-free walking-start run gives the first touchdown after
   ``after`` seconds and the time to the next one (the step time T). The pushed runs are the
   same deterministic episode up to the push, so a push at phase ``phi`` starts at exactly
   ``t_td + phi T`` in every one of them.
2. :func:`scenarios`: one scenario per (impulse, phase), force = impulse / push duration on the
   torso; run them as one batch (MJX) or one per core (plain MuJoCo).
3. :func:`ip_viable`: the IP model's prediction per cell (see its docstring).

Units: impulses in N s (negative = backward), phases as fractions of the step time, seconds.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from mjx_walk import controller, ip, params, scenario
from mjx_walk.model import RobotSpec

RECOVERY_STEPS_IP = 6  # IP steps allowed to come back within 10 % of omega*
N_THETA = 56  # IP step-angle grid for the recovery search
N_PUSH = 15  # IP push-off grid


@dataclasses.dataclass(frozen=True)
class BasinSpec:
    """What one basin measures (SI units)."""

    speed: float = 0.65
    slope_deg: float = 0.0
    impulses: tuple[float, ...] = tuple(np.round(np.arange(-60.0, 60.0001, 5.0), 6))
    phases: tuple[float, ...] = tuple(np.round(np.arange(0.0, 0.9001, 0.1), 6))
    push_duration: float = 0.1  # s
    after: float = 4.0  # s: the reference touchdown is the first one after this time
    duration: float = 12.0  # s per episode


class NoReferenceStep(ValueError):
    """The push-free reference run has no step to push in (it fell or stood still)."""


def reference_step(acc_td_time: np.ndarray, n_td: int, after: float) -> tuple[float, float]:
    """(touchdown time t_td, step time T) in s, from a push-free run's touchdown times: the first
    touchdown after ``after`` s and the interval to the next one. Raises NoReferenceStep if the
    reference run has no two touchdowns after ``after`` (it fell or stood still)."""
    td = np.asarray(acc_td_time)[: int(n_td)]
    later = np.flatnonzero(td > after)
    if later.size < 2:
        raise NoReferenceStep(f"the push-free reference run has {later.size} touchdowns after "
                         f"{after} s (needs 2): no step to push in")
    i = int(later[0])
    return float(td[i]), float(td[i + 1] - td[i])


def scenarios(spec: BasinSpec, t_td: float, step_t: float, **variation) -> list:
    """One walking-start scenario per (impulse, phase), impulse-major (cell index =
    i_impulse * n_phases + i_phase); a zero impulse is a push-free run."""
    out = []
    for j in spec.impulses:
        for ph in spec.phases:
            f = float(j) / spec.push_duration
            push = (f, spec.push_duration, t_td + float(ph) * step_t) if f else None
            out.append(scenario.make(spec.speed, spec.slope_deg, push, "walking", 0,
                                     **variation))
    return out


def _ip_angle_at(omega_star: float, theta_star: float, tau: float, g: float, leg: float,
                 dt: float = 1e-4) -> tuple[float, float]:
    """IP stance angle (rad) and rate (rad/s) ``tau`` s after a steady touchdown (theta =
    -theta*, mid-stance speed omega*); past the next touchdown the next steady step starts."""
    w_plus = np.sqrt(omega_star ** 2 + (2.0 * g / leg) * (1.0 - np.cos(theta_star)))
    th, w, t = -theta_star, w_plus, 0.0
    k = g / leg
    for _ in range(int(1e6)):  # bounded: one step is < 3 s at the speeds the basin runs
        if t >= tau:
            break
        if th >= theta_star:  # next steady step
            th, w = -theta_star, w_plus
        # semi-implicit Euler on theta'' = (g / l) sin(theta)
        w = w + dt * k * np.sin(th)
        th = th + dt * w
        t += dt
    return th, w


def ip_viable(pc: dict, spec: BasinSpec, step_t: float, *, mass: float | None = None,
              leg: float | None = None, g: float | None = None) -> np.ndarray:
    """The IP model's prediction (bool, (n_impulses, n_phases)) that a push is recoverable.

    The nominal gait is the controller's (:func:`mjx_walk.controller.nominal` at the command:
    theta*, omega*, p*) on the IP of the robot's leg length and mass. A push at phase ``phi``
    acts at its midpoint, ``(phi T + duration / 2) / T`` of the IP's own steady step, as an
    instantaneous horizontal impulse J: the stance rate changes by ``J cos(theta) / (m l)`` (the
    rigid leg takes the radial part). Then:

    * before mid-stance (theta < 0) the walker must still reach the vertical (else it falls
      back: not viable); that gives the mid-stance speed omega_k;
    * after mid-stance, a backward rate that still carries it back over the vertical falls
      back (not viable); otherwise omega_k is the orbit's equivalent mid-stance speed;
    * from omega_k the IP steps on (:func:`mjx_walk.ip.step_map`), each step choosing the
      step angle and push-off in the IP action bounds that bring omega closest to omega*:
      viable if every step is viable (no fall back, no flight) and omega is within 10 % of
      omega* within ``RECOVERY_STEPS_IP`` steps.

    Level-ground IP (the slope is not modelled). ``step_t``: the robot's measured step time, s
    (it scales the push duration into the IP's phase).
    """
    s = RobotSpec()
    mass = s.total_mass if mass is None else mass
    leg = s.ip_leg_length if leg is None else leg
    g = s.gravity if g is None else g
    v = np.float64(spec.speed)
    th_s, w_s, _ = controller.nominal(np, pc, v, np.deg2rad(spec.slope_deg), np.float64(leg),
                                      mass)
    th_s, w_s = float(th_s), float(w_s)
    t_ip = float(ip.step_time(w_s, th_s, g=g, leg=leg))
    b = ip.DEFAULT_BOUNDS
    thetas = np.linspace(b.theta_min, b.theta_max, N_THETA)
    pushes = np.linspace(0.0, b.push_max, N_PUSH)
    cand_t, cand_p = np.meshgrid(thetas, pushes, indexing="ij")
    out = np.zeros((len(spec.impulses), len(spec.phases)), dtype=bool)
    for jp, ph in enumerate(spec.phases):
        frac = (float(ph) * step_t + 0.5 * spec.push_duration) / max(step_t, 1e-6)
        th, w = _ip_angle_at(w_s, th_s, frac * t_ip, g, leg)
        for ji, imp in enumerate(spec.impulses):
            w2 = w + float(imp) * np.cos(th) / (mass * leg)
            e_top = w2 ** 2 - (2.0 * g / leg) * (1.0 - np.cos(th))  # omega at vertical, squared
            if th < 0.0:
                ok = (w2 > 0.0) and (e_top > 0.0)
            else:
                ok = not (w2 < 0.0 and e_top > 0.0)
            if not ok:
                continue
            omega = float(np.sqrt(max(e_top, 1e-8)))
            viable = True
            for _ in range(RECOVERY_STEPS_IP):
                w_next, okc = ip.step_map(omega, cand_t, cand_p, g=g, leg=leg, mass=mass)
                if not okc.any():
                    viable = False
                    break
                cost = np.where(okc, np.abs(w_next - w_s), np.inf)
                omega = float(w_next.reshape(-1)[int(np.argmin(cost))])
                if abs(omega - w_s) <= 0.1 * w_s:
                    break
            out[ji, jp] = viable and abs(omega - w_s) <= 0.1 * w_s
    return out


def policy_at(p: dict, spec: BasinSpec) -> dict:
    """The policy's values at the basin's command (numpy)."""
    p = {k: np.asarray(v, dtype=np.float64) for k, v in p.items()}
    return params.at_command(np, p, np.float64(spec.speed), np.float64(np.deg2rad(spec.slope_deg)))


def cells_json(spec: BasinSpec, results: list[dict], viable: np.ndarray) -> list[dict]:
    """The interface.md basin cells from per-run ``replay`` JSON objects (impulse-major)."""
    cells = []
    k = 0
    for ji, j in enumerate(spec.impulses):
        for jp, ph in enumerate(spec.phases):
            r = results[k]
            k += 1
            push = r.get("push") or {}
            cells.append({
                "impulse_ns": float(j), "phase": float(ph),
                "survived": not bool(r["fell"]),
                "recovery_steps": push.get("recovery_steps") if push else None,
                "min_step_speed": push.get("min_step_speed") if push else None,
                "max_step_time_s": push.get("max_step_time_s") if push else None,
                "peak_speed": push.get("peak_speed") if push else None,
                "push_start_s": push.get("start_s") if push else None,
                "fall_time_s": r.get("fall_time_s"),
                "mean_speed": r.get("mean_speed"),
                "ip_viable": bool(viable[ji, jp]),
            })
    return cells


def summary(cells: list[dict]) -> dict:
    """Headline numbers of a basin: the largest survived forward and backward impulse at the
    best phase, and the smallest over phases of the largest impulse survived with every smaller
    one of the same sign survived too (N s, magnitudes); IP agreement (fraction of cells)."""
    phases = sorted({c["phase"] for c in cells})
    by = {(c["impulse_ns"], c["phase"]): c for c in cells}
    imps = sorted({c["impulse_ns"] for c in cells})

    def reach(ph, sign):
        best = 0.0
        for j in sorted((i for i in imps if i * sign > 0), key=abs):
            if not by[(j, ph)]["survived"]:
                break
            best = abs(j)
        return best

    fw = {ph: reach(ph, 1.0) for ph in phases}
    bw = {ph: reach(ph, -1.0) for ph in phases}
    agree = np.mean([c["survived"] == c["ip_viable"] for c in cells])
    return {
        "forward_max_best_phase_ns": max(fw.values()),
        "best_phase_forward": max(fw, key=fw.get),
        "forward_min_over_phases_ns": min(fw.values()),
        "backward_max_best_phase_ns": max(bw.values()),
        "backward_min_over_phases_ns": min(bw.values()),
        "forward_reach_by_phase_ns": {f"{ph:g}": fw[ph] for ph in phases},
        "backward_reach_by_phase_ns": {f"{ph:g}": bw[ph] for ph in phases},
        "survived_fraction": float(np.mean([c["survived"] for c in cells])),
        "ip_viable_fraction": float(np.mean([c["ip_viable"] for c in cells])),
        "ip_agreement": float(agree),
    }


def _ref_job(job) -> tuple[np.ndarray, int]:
    """A push-free reference run in plain MuJoCo (a pool worker): its touchdown times, count."""
    from mjx_walk import cpu

    p, scn, duration, robot = job
    _, acc, _ = cpu.Runner(robot).run(p, scn, duration)
    return np.asarray(acc.td_time), int(np.asarray(acc.n_td))


def measure(p: dict, spec: BasinSpec, *, backend: str = "cpu", policy: str = "",
            variation: dict | None = None, workers: int = 0, robot: RobotSpec | None = None
            ) -> dict:
    """Measure one basin: the reference run, every (impulse, phase) cell (plain MuJoCo, one
    process per core, or ONE batched MJX call), the IP prediction. Returns the basin JSON
    object of interface.md (``speed_cmd``, ``slope_deg``, ``cells``) plus the reference step,
    the variation, a :func:`summary` and the wall time (s). ``variation``: keyword values of
    :func:`mjx_walk.scenario.make` (mass_scale, friction, delay_ms, obs_noise), for every cell.
    ``robot``: the robot's spec (None: the shipped robot). Raises :class:`NoReferenceStep`."""
    return measure_many(p, [spec], backend=backend, policy=policy, variation=variation,
                        workers=workers, robot=robot)[0]


def measure_many(p: dict, specs: list[BasinSpec], *, backend: str = "cpu", policy: str = "",
                 variation: dict | None = None, workers: int = 0,
                 robot: RobotSpec | None = None, strict: bool = True) -> list[dict]:
    """:func:`measure` at several commands at once: every command's push-free reference in one
    batch, then every cell of every command in ONE batched MJX call (or :mod:`mjx_walk.evaluate`'s
    one CPU pool). The specs must share ``duration``. ``strict`` False: a command without a
    reference step (it fell or stood) comes back with ``error`` and no cells instead of
    raising."""
    from mjx_walk import evaluate
    from mjx_walk import variation as V

    if len({s.duration for s in specs}) != 1:
        raise ValueError("measure_many: the specs must share one duration (one batch)")
    dur = specs[0].duration
    var = dict(variation or {})
    t0 = time.perf_counter()
    refs = [scenario.make(s.speed, s.slope_deg, None, "walking", 0, **var) for s in specs]
    vary = not V.is_nominal(refs[0])
    if backend == "cpu":
        tds = evaluate.cpu_map(_ref_job, [(p, r, dur, robot) for r in refs], workers or None)
    else:
        from mjx_walk import rollout

        td, n = rollout.touchdowns(p, refs, dur, vary=vary, spec=robot)
        tds = [(td[i], int(n[i])) for i in range(len(refs))]
    steps, cells, errors = [], [], {}
    for k, (spec, (td, n)) in enumerate(zip(specs, tds, strict=True)):
        try:
            steps.append(reference_step(td, n, spec.after))
        except NoReferenceStep as e:
            if strict:
                raise
            steps.append(None)
            errors[k] = str(e)
            continue
        cells.extend(scenarios(spec, *steps[-1], **var))
    if not cells:
        results = []
    elif backend == "cpu":
        jobs = [(p, c, dur, policy, None, None, robot, ()) for c in cells]
        results = evaluate.cpu_map(evaluate._cpu_job, jobs, workers or None)
    else:
        sim = None if robot is None else evaluate.sim_of(robot)
        results = evaluate.run_cells({k: np.asarray(v)[None] for k, v in p.items()}, cells,
                                     dur, policy=policy, sim=sim)[0]
    rs = robot or RobotSpec()
    wall = time.perf_counter() - t0
    out, at = [], 0
    for k, spec in enumerate(specs):
        rec = {"speed_cmd": float(spec.speed), "slope_deg": float(spec.slope_deg),
               "backend": backend, "policy": policy, "push_duration_s": spec.push_duration,
               "after_s": spec.after, "duration_s": spec.duration,
               "variation": V.record(refs[k]), "wall_s": wall}
        if steps[k] is None:
            out.append(dict(rec, reference=None, cells=[], error=errors[k]))
            continue
        t_td, step_t = steps[k]
        n_cells = len(spec.impulses) * len(spec.phases)
        viable = ip_viable(policy_at(p, spec), spec, step_t, mass=rs.total_mass,
                           leg=rs.ip_leg_length)
        out_cells = cells_json(spec, results[at:at + n_cells], viable)
        at += n_cells
        out.append(dict(rec, reference={"touchdown_s": t_td, "step_time_s": step_t},
                        cells=out_cells, summary=summary(out_cells)))
    return out


RECOVER_STEPS = 4  # a push is recovered like a walker: back within 10 % within this many steps


SLOW_STEP = 0.5  # a walker's recovery: no step slower than this fraction of the command ...
LONG_STEP = 1.5  # ... and none longer than this many nominal step times


def walker_recovered(cell: dict, speed_cmd: float, step_time_s: float | None) -> bool:
    """A pushed run recovered like a walker: no fall, back within 10 % of the command within
    :data:`RECOVER_STEPS` steps, and of the steps that end after the push none slower than
    :data:`SLOW_STEP` x the command and none longer than :data:`LONG_STEP` x the unpushed
    reference's step time (issue 44's definition)."""
    rs = cell["recovery_steps"]
    vmin, tmax = cell.get("min_step_speed"), cell.get("max_step_time_s")
    if (not cell["survived"] or rs is None or rs > RECOVER_STEPS or vmin is None
            or not step_time_s):
        return False
    return vmin >= SLOW_STEP * speed_cmd and tmax <= LONG_STEP * step_time_s


def grid_summary(basins: list[dict], impulse: float = 20.0) -> dict:
    """Over a push sweep of several commands: of the cells (command x phase) with the push of
    +-``impulse`` N s (the paper's 100 N x 0.2 s), how many survived, how many recovered
    within :data:`RECOVER_STEPS` steps, and how many recovered like a walker
    (:func:`walker_recovered`), forward and backward; and the commands without a reference
    step."""
    out = {"impulse_ns": impulse, "recover_steps": RECOVER_STEPS, "slow_step": SLOW_STEP,
           "long_step": LONG_STEP, "commands": len(basins),
           "no_reference": sum(1 for b in basins if b.get("error"))}
    for name, sign in (("forward", 1.0), ("backward", -1.0)):
        cs = [(b, c) for b in basins for c in b["cells"]
              if abs(c["impulse_ns"] - sign * impulse) < 1e-9]
        rec = [c for _, c in cs if c["survived"] and c["recovery_steps"] is not None
               and c["recovery_steps"] <= RECOVER_STEPS]
        walker = [c for b, c in cs if walker_recovered(
            c, b["speed_cmd"], (b.get("reference") or {}).get("step_time_s"))]
        out[name] = {"cells": len(cs), "survived": sum(c["survived"] for _, c in cs),
                     "recovered": len(rec), "walker_recovered": len(walker)}
    return out

