"""Scenarios as data: commanded speed, slope, push, initial state, duration, seed.

A batch of scenarios is a :class:`Scenario` whose fields are arrays with a leading batch axis;
every environment of one batch can have its own speed, slope and push without recompiling (the
slope rotates gravity: implemented as an extra per-body force ``m_i * (g_slope - g_model)``
through ``xfrc_applied``, exactly equivalent to rotating ``opt.gravity``).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from mjx_walk import variation
from mjx_walk.model import RobotSpec

G = RobotSpec().gravity
SPEED_RANGE = (0.0, 2.5)  # m/s accepted by the runners (the paper's grid is 0.2..2.0)
SLOPE_RANGE_DEG = (-15.0, 15.0)  # deg accepted (the paper's grid is -10..10)
MAX_PUSH_N = 1000.0


class Scenario(NamedTuple):
    """One scenario (scalars) or a batch (arrays with a leading batch axis). SI units."""

    speed: np.ndarray  # commanded forward speed along the ground, m/s
    slope: np.ndarray  # ground slope, rad, positive uphill
    push_force: np.ndarray  # horizontal force on the torso, N, positive forward
    push_start: np.ndarray  # s
    push_duration: np.ndarray  # s
    walking: np.ndarray  # bool: start walking at the commanded speed (else from rest)
    seed: np.ndarray  # int: initial-state noise
    # Model and sensing variations (:mod:`mjx_walk.variation`); the defaults change nothing.
    mass_scale: np.ndarray = 1.0  # every body's mass and inertia times this
    friction: np.ndarray = RobotSpec().friction  # foot-floor sliding friction coefficient
    delay_steps: np.ndarray = 0  # int: actuation delay in control periods (4 ms each)
    obs_noise: np.ndarray = 0.0  # std of the joint-angle noise, rad (rates: 10x, rad/s)


def make(
    speed: float = 0.65,
    slope_deg: float = 0.0,
    push: tuple[float, float, float] | None = None,
    start: str = "rest",
    seed: int = 0,
    *,
    mass_scale: float = 1.0,
    friction: float | None = None,
    delay_ms: float = 0.0,
    obs_noise: float = 0.0,
) -> Scenario:
    """A single scenario from user units (push = (force N, duration s, start s); variations as
    in :mod:`mjx_walk.variation`: ``friction`` None = the model's, ``delay_ms`` rounded to whole
    4 ms control periods, ``obs_noise`` in rad)."""
    f, dur, t0 = push if push is not None else (0.0, 0.0, 0.0)
    return Scenario(
        speed=np.float64(speed),
        slope=np.float64(np.deg2rad(slope_deg)),
        push_force=np.float64(f),
        push_start=np.float64(t0),
        push_duration=np.float64(dur),
        walking=np.bool_(start == "walking"),
        seed=np.int64(seed),
        mass_scale=np.float64(mass_scale),
        friction=np.float64(RobotSpec().friction if friction is None else friction),
        delay_steps=np.int64(variation.delay_steps(delay_ms)),
        obs_noise=np.float64(obs_noise),
    )


def stack(scenarios: list[Scenario]) -> Scenario:
    """Stack single scenarios into a batch (numpy)."""
    return Scenario(*[np.stack([np.asarray(getattr(s, f)) for s in scenarios])
                      for f in Scenario._fields])


def index(batch: Scenario, i: int) -> Scenario:
    """The ``i``-th scenario of a batch."""
    return Scenario(*[np.asarray(x)[i] for x in batch])


def parse_range(text: str) -> np.ndarray:
    """Parse ``START:STOP:STEP`` (inclusive of STOP within half a step) into an array."""
    parts = text.split(":")
    if len(parts) == 1:
        v = float(parts[0])
        if not np.isfinite(v):
            raise ValueError(f"non-finite value in range {text!r}")
        return np.array([v])
    if len(parts) != 3:
        raise ValueError(f"range {text!r} is not START:STOP:STEP")
    a, b, s = (float(p) for p in parts)
    if not all(np.isfinite([a, b, s])) or s <= 0 or b < a:
        raise ValueError(f"range {text!r} needs finite START <= STOP and STEP > 0")
    n = int(np.floor((b - a) / s + 0.5)) + 1
    return np.round(a + s * np.arange(n), 10)


@dataclasses.dataclass(frozen=True)
class Grid:
    """A speed x slope grid with seeds per cell, flattened to a scenario batch."""

    speeds: tuple[float, ...] = tuple(np.round(np.arange(0.2, 2.0001, 0.2), 6))
    slopes_deg: tuple[float, ...] = (-10.0, -5.0, 0.0, 5.0, 10.0)
    seeds: int = 1
    push_force: tuple[float, ...] = (0.0,)  # one push per seed, cycled
    push_start: float = 3.0
    push_duration: float = 0.2
    start: tuple[str, ...] = ("walking",)  # one initial state per seed, cycled

    def run(self, speed: float, slope_deg: float, k: int, seed: int | None = None) -> Scenario:
        """Run ``k`` of a cell: the k-th push and start (cycled), start seed ``seed`` (k)."""
        f = self.push_force[k % len(self.push_force)]
        push = (f, self.push_duration, self.push_start + 0.37 * k) if f else None
        return make(speed, slope_deg, push, self.start[k % len(self.start)],
                    seed=k if seed is None else seed)

    def scenarios(self) -> Scenario:
        """All cells x seeds as one batch, cell-major (cell index = i // seeds)."""
        return stack([self.run(v, s, k) for v in self.speeds for s in self.slopes_deg
                      for k in range(self.seeds)])

    @property
    def n_cells(self) -> int:
        return len(self.speeds) * len(self.slopes_deg)


def extra_gravity_force(xp, body_mass, slope):
    """Per-body force (nbody, 3) that turns the model's -z gravity into gravity rotated by slope.

    Gravity on a slope ``sigma`` (uphill positive, walking +x): ``g (-sin sigma, 0, -cos sigma)``.
    """
    gx = -G * xp.sin(slope)
    gz = -G * xp.cos(slope) + G
    return body_mass[:, None] * xp.stack([gx, 0.0 * gx, gz])[None, :]
