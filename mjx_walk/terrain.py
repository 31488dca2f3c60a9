"""Step terrain: the ground steps up or down by H (m) at distances X (m) along it.

``steps:H@X[,H@X...]`` (interface.md): from X on, the ground is H higher (negative = lower);
steps add up, so ``steps:0.05@2,-0.05@4`` is a 5 cm platform from 2 m to 4 m. X is measured
from the start (the robot starts with its hip over x = 0, its feet within 0.1 m of it).

In the model the ground becomes one box per level segment (top at that level, vertical step
faces), with the floor plane moved down to the lowest level. The controller stays blind to the
ground height (its IP and swing-leg laws see world heights, as on flat ground); only the
contact sensing and the fall check are measured against the ground under each point, as a
robot's foot switches and a fall detector would be (:func:`ground_z`).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

MAX_STEP_H = 0.1  # m, |H| per step (interface.md)
MAX_STEPS = 8
X_RANGE = (0.2, 1000.0)  # m: no step under the standing feet
BOX_DEPTH = 1.0  # m below each segment's top
FAR = 1000.0  # m: the ground extends this far each way


@dataclasses.dataclass(frozen=True)
class Terrain:
    """Steps as ``(height_m, at_m)`` pairs, sorted by position."""

    steps: tuple[tuple[float, float], ...] = ()

    @property
    def spec(self) -> str:
        """The ``steps:H@X,...`` text of this terrain ('' for flat)."""
        return "steps:" + ",".join(f"{h:g}@{x:g}" for h, x in self.steps) if self.steps else ""

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(X (K,), H (K,)) in m."""
        return (np.array([x for _, x in self.steps], dtype=float),
                np.array([h for h, _ in self.steps], dtype=float))

    def segments(self) -> list[tuple[float, float, float]]:
        """Level segments ``(x_from, x_to, z)`` in m covering [-FAR, FAR]."""
        xs, hs = self.arrays()
        edges = [-FAR, *xs.tolist(), FAR]
        levels = np.concatenate([[0.0], np.cumsum(hs)])
        return [(edges[i], edges[i + 1], float(levels[i])) for i in range(len(levels))]


def parse(text: str) -> Terrain:
    """Parse ``steps:H@X[,H@X...]``; ValueError with one line on anything malformed: a non-number,
    |H| > MAX_STEP_H, X outside X_RANGE, positions not strictly increasing, too many steps."""
    m = re.fullmatch(r"\s*steps:(.+)", text or "")
    if not m:
        raise ValueError(f"--terrain must be steps:H@X[,H@X...], got {text!r}")
    steps = []
    for part in m.group(1).split(","):
        try:
            h_s, x_s = part.split("@")
            h, x = float(h_s), float(x_s)
        except ValueError:
            raise ValueError(f"--terrain: {part!r} is not H@X (metres)") from None
        if not (np.isfinite(h) and np.isfinite(x)):
            raise ValueError(f"--terrain: non-finite value in {part!r}")
        if abs(h) > MAX_STEP_H or h == 0.0:
            raise ValueError(f"--terrain: step height must be non-zero with |H| <= "
                             f"{MAX_STEP_H} m, got {h}")
        if not X_RANGE[0] <= x <= X_RANGE[1]:
            raise ValueError(f"--terrain: step position must be in [{X_RANGE[0]}, {X_RANGE[1]}] m,"
                             f" got {x}")
        steps.append((h, x))
    if len(steps) > MAX_STEPS:
        raise ValueError(f"--terrain: at most {MAX_STEPS} steps, got {len(steps)}")
    xs = [x for _, x in steps]
    if any(b <= a for a, b in zip(xs, xs[1:], strict=False)):
        raise ValueError("--terrain: step positions must increase")
    return Terrain(tuple(steps))


def height(xp, xs, hs, x):
    """Ground height (m) at positions ``x`` for steps at ``xs`` with heights ``hs`` (K,)."""
    x = xp.asarray(x)
    return (xp.where(x[..., None] >= xs, hs, 0.0)).sum(axis=-1)


def add_to_mjcf(xml: str, terrain: Terrain) -> str:
    """The robot's MJCF with the terrain: the floor plane at the lowest level and one box per
    higher segment (collides with the feet like the floor: contype 1, conaffinity 0)."""
    if not terrain.steps:
        return xml
    segs = terrain.segments()
    low = min(z for _, _, z in segs)
    boxes = []
    for i, (x0, x1, z) in enumerate(segs):
        if z <= low:
            continue
        boxes.append(f'    <geom name="terrain_{i}" type="box" pos="{0.5 * (x0 + x1):.6g} 0 '
                     f'{z - 0.5 * BOX_DEPTH:.6g}" size="{0.5 * (x1 - x0):.6g} 1 '
                     f'{0.5 * BOX_DEPTH:.6g}" contype="1" conaffinity="0" '
                     f'rgba="0.7 0.75 0.7 1"/>')
    floor = '<geom name="floor" type="plane" size="0 0 0.05"'
    if floor not in xml:
        raise ValueError("the model has no floor plane to replace")
    xml = xml.replace(floor, f'<geom name="floor" type="plane" pos="0 0 {low:.6g}" '
                             f'size="0 0 0.05"', 1)
    anchor = xml.index("\n", xml.index('<geom name="floor"'))
    return xml[:anchor + 1] + "\n".join(boxes) + "\n" + xml[anchor + 1:]


def ground_z(xp, xs, hs):
    """The ground height function ``x -> z`` (m) of steps at ``xs`` with heights ``hs`` (K,), as
    :func:`mjx_walk.descriptors.observe` takes it."""
    return lambda x: height(xp, xs, hs, x)


def nonflat(terrain: Terrain | None) -> Terrain | None:
    """``terrain``, or None where it is flat (None or no steps)."""
    return terrain if terrain is not None and terrain.steps else None


def load_model(spec=None, terrain: Terrain | None = None):
    """``(mujoco.MjModel, ground)``: the robot (``spec``: a :class:`mjx_walk.model.RobotSpec`,
    None = default) on ``terrain``, and the ground arrays :func:`mjx_walk.episode.act` takes as
    ``ground=`` (:meth:`Terrain.arrays`). Flat (None or no steps): ``robot.load_model(spec)``
    and ground None. Both runners build their model here (:class:`mjx_walk.cpu.Runner`,
    :class:`mjx_walk.rollout.Sim`)."""
    import mujoco

    from mjx_walk import model as robot

    terrain = nonflat(terrain)
    if terrain is None:
        return robot.load_model(spec), None
    xml = add_to_mjcf(robot.build_mjcf(spec or robot.RobotSpec()), terrain)
    return mujoco.MjModel.from_xml_string(xml), terrain.arrays()


def record(terrain: Terrain | None) -> dict:
    """JSON fields of a run's terrain: the spec ('' = flat) and its steps."""
    t = terrain or Terrain()
    return {"terrain": t.spec or None,
            "terrain_steps": [{"height_m": h, "at_m": x} for h, x in t.steps]}
