"""Uneven ground as data: a height profile along the walking direction, one per run.

Kinds (``--terrain SPEC``, interface.md):

* ``steps:H@X[,H@X...]``: from X on (m from the start), the ground is H higher (negative =
  lower); steps add up, so ``steps:0.05@2,-0.05@4`` is a 5 cm platform from 2 m to 4 m.
* ``stairs:RISE,RUN,N[@X]``: N steps of RISE m (negative: down), one every RUN m, the first at X
  (default 1 m): the same as the ``steps`` it spells out.
* ``kerbs:H[,SEED]``: random kerbs and platforms: a step of uniform(-H, H) every
  0.8-1.6 m from 1 m on, the level kept within +-2H; each run its own sequence, drawn from
  (SEED, the run's start seed).
* ``rough:A[,SEED]``: smooth random bumps, heights 0..A (Playground's rough ground is 0.05 m),
  flat under the start and blended in over the first metre; each run its own ground, drawn
  from (SEED, the run's start seed).

Every kind is sampled on one grid (:data:`GRID_X`, :data:`DX` apart) into a profile of
:data:`NCOL` heights, and the ground is a MuJoCo height field through those heights, constant
across the model's width: the surface between two grid points is the straight line between
their heights, so a step's face is a one-cell ramp (2 cm) ending at X. The same profile is the
ground of both runners: the CPU runner writes it into ``MjModel.hfield_data`` before a run, the
MJX rollout into its ``mjx.Model`` per environment (one compiled program for a batch of
different grounds). The controller stays blind to the ground height (its IP and swing-leg
laws see world heights, as on flat ground); only the contact sensing and the fall check are
measured against the ground under each point (:func:`ground_z`), as a robot's foot switches
and a fall detector would be. The flat floor (no terrain) is the model's plane, unchanged.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np

MAX_STEP_H = 0.1  # m, |H| per step (interface.md)
MAX_STEPS = 24
MAX_ROUGH = 0.1  # m, rough amplitude
X_RANGE = (0.2, 1000.0)  # m: no step under the standing feet
DX = 0.02  # m between profile samples
X_MIN = -2.0  # m: the profile's first sample
NCOL = 2501  # samples: the ground spans X_MIN .. X_MAX
X_MAX = X_MIN + DX * (NCOL - 1)  # 48 m
GRID_X = X_MIN + DX * np.arange(NCOL)
Z0 = -1.0  # m: the height field's zero elevation
ELEV = 2.0  # m: its elevation range (heights Z0 .. Z0 + ELEV)
BASE = 0.5  # m: its depth below Z0
HALF_WIDTH = 0.5  # m across (the model is planar: the feet stay at y = 0)
MAX_LEVEL = 0.9  # m: |height| anywhere (inside the elevation range)
KINDS = ("steps", "stairs", "kerbs", "rough")


@dataclasses.dataclass(frozen=True)
class Terrain:
    """A ground kind and its values: ``steps`` (as ``(height_m, at_m)`` pairs, sorted by
    position; ``stairs`` is spelled out into them), or the ``values`` of ``kerbs``/``rough``
    (``(size_m, seed)``)."""

    steps: tuple[tuple[float, float], ...] = ()
    kind: str = "steps"
    values: tuple[float, ...] = ()
    text: str = ""  # the spec as given for stairs (its steps are spelled out)

    @property
    def spec(self) -> str:
        """The ``KIND:...`` text of this terrain ('' for flat)."""
        if self.kind == "stairs":
            return self.text
        if self.kind in ("kerbs", "rough"):
            return f"{self.kind}:{self.values[0]:g},{int(self.values[1])}"
        return "steps:" + ",".join(f"{h:g}@{x:g}" for h, x in self.steps) if self.steps else ""

    @property
    def flat(self) -> bool:
        return self.kind in ("steps", "stairs") and not self.steps

    @property
    def random(self) -> bool:
        """Whether each run draws its own ground (from its start seed)."""
        return self.kind in ("kerbs", "rough")

    def steps_of(self, seed: int = 0) -> tuple[tuple[float, float], ...]:
        """The ``(height_m, at_m)`` steps of this ground for a run of start seed ``seed``
        (kerbs: its draw; rough: none)."""
        if self.kind != "kerbs":
            return self.steps
        h, tseed = self.values
        rng = np.random.default_rng([int(tseed), int(seed) & 0x7FFFFFFF, 1])
        out, x, level = [], 1.0, 0.0
        while x < X_MAX:
            d = round(float(rng.uniform(-h, h)), 4)  # 0.1 mm, 1 mm: the JSON's steps exactly
            if abs(level + d) > 2.0 * h:
                d = -d
            level += d
            out.append((d, x))
            x = round(x + float(rng.uniform(0.8, 1.6)), 3)
        return tuple(out)

    def profile(self, seed: int = 0) -> np.ndarray:
        """The ground's heights (m) at :data:`GRID_X` for a run of start seed ``seed``."""
        if self.kind == "rough":
            return _rough(*self.values, seed)
        steps = self.steps_of(seed)
        if not steps:
            return np.zeros(NCOL)
        xs = np.array([x for _, x in steps])
        hs = np.array([h for h, _ in steps])
        return (np.where(GRID_X[:, None] >= xs - 1e-9, hs, 0.0)).sum(axis=-1)


def _rough(amp: float, tseed: float, seed: int) -> np.ndarray:
    """Smooth bumps 0..``amp`` m: white noise on a 0.1 m lattice, cubic-interpolated to the
    grid and smoothed (Gaussian, sigma 0.1 m), scaled to span 0..amp, flat up to 0.2 m and
    blended in up to 1 m."""
    rng = np.random.default_rng([int(tseed), int(seed) & 0x7FFFFFFF, 2])
    lat = np.arange(X_MIN, X_MAX + 0.1001, 0.1)
    z = np.interp(GRID_X, lat, rng.standard_normal(lat.size))
    k = np.arange(-15, 16) * DX
    kern = np.exp(-0.5 * (k / 0.1) ** 2)
    z = np.convolve(z, kern / kern.sum(), mode="same")
    z = (z - z.min()) / max(z.max() - z.min(), 1e-12) * amp
    ramp = np.clip((GRID_X - 0.2) / 0.8, 0.0, 1.0)
    return z * ramp


def _num(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"--terrain: {text!r} is not a number ({what})") from None
    if not np.isfinite(v):
        raise ValueError(f"--terrain: non-finite value in {what}")
    return v


def _check_steps(steps: list[tuple[float, float]]) -> None:
    for h, x in steps:
        if abs(h) > MAX_STEP_H or h == 0.0:
            raise ValueError(f"--terrain: step height must be non-zero with |H| <= "
                             f"{MAX_STEP_H} m, got {h:g}")
        if not X_RANGE[0] <= x <= X_RANGE[1]:
            raise ValueError(f"--terrain: step position must be in [{X_RANGE[0]}, {X_RANGE[1]}] m,"
                             f" got {x:g}")
    if len(steps) > MAX_STEPS:
        raise ValueError(f"--terrain: at most {MAX_STEPS} steps, got {len(steps)}")
    xs = [x for _, x in steps]
    if any(b <= a + DX for a, b in zip(xs, xs[1:], strict=False)):
        raise ValueError(f"--terrain: step positions must increase (by more than {DX} m)")
    if np.max(np.abs(np.cumsum([h for h, _ in steps]))) > MAX_LEVEL:
        raise ValueError(f"--terrain: the ground must stay within +-{MAX_LEVEL} m")


def parse(text: str) -> Terrain:
    """Parse a ``--terrain`` spec (module docstring); ValueError with one line on anything
    malformed: an unknown kind, a non-number, |H| > MAX_STEP_H, X outside X_RANGE, positions
    not increasing, too many steps, a level or amplitude out of range."""
    m = re.fullmatch(r"\s*(\w+):(.+)", text or "")
    if not m or m.group(1) not in KINDS:
        raise ValueError(f"--terrain must be steps:H@X[,H@X...], stairs:RISE,RUN,N[@X], "
                         f"kerbs:H[,SEED] or rough:A[,SEED], got {text!r}")
    kind, body = m.group(1), m.group(2)
    if kind == "steps":
        steps = []
        for part in body.split(","):
            if part.count("@") != 1:
                raise ValueError(f"--terrain: {part!r} is not H@X (metres)")
            h_s, x_s = part.split("@")
            steps.append((_num(h_s, part), _num(x_s, part)))
        _check_steps(steps)
        return Terrain(tuple(steps))
    if kind == "stairs":
        head, _, at = body.partition("@")
        parts = head.split(",")
        if len(parts) != 3:
            raise ValueError(f"--terrain: stairs needs RISE,RUN,N[@X], got {body!r}")
        rise, run, n = (_num(p, "stairs") for p in parts)
        x0 = _num(at, "stairs @X") if at else 1.0
        if n != int(n) or not 1 <= n <= MAX_STEPS:
            raise ValueError(f"--terrain: stairs N must be a whole number 1..{MAX_STEPS}, "
                             f"got {n:g}")
        if run < 0.2:
            raise ValueError(f"--terrain: stairs RUN must be >= 0.2 m, got {run:g}")
        steps = [(rise, x0 + k * run) for k in range(int(n))]
        _check_steps(steps)
        return Terrain(tuple(steps), kind="stairs", text=f"stairs:{text.split(':', 1)[1].strip()}")
    parts = body.split(",")
    if len(parts) > 2:
        raise ValueError(f"--terrain: {kind} takes SIZE[,SEED], got {body!r}")
    size = _num(parts[0], kind)
    seed = _num(parts[1], f"{kind} seed") if len(parts) == 2 else 0.0
    if seed != int(seed) or seed < 0:
        raise ValueError(f"--terrain: {kind} seed must be a whole number >= 0, got {seed:g}")
    top = MAX_STEP_H if kind == "kerbs" else MAX_ROUGH
    if not 0.0 < size <= top:
        raise ValueError(f"--terrain: {kind} size must be in (0, {top:g}] m, got {size:g}")
    return Terrain(kind=kind, values=(size, int(seed)))


REACH = 1.15  # a run may walk this many times its command's distance (a fast start, a push)


def check_reach(speeds, duration: float) -> None:
    """ValueError (one line) if a run at any of ``speeds`` (m/s) for ``duration`` s could walk
    off the end of the ground (:data:`X_MAX`; a run starts with its hip over x = 0)."""
    v = float(np.max(np.abs(np.atleast_1d(speeds))))
    far = REACH * v * float(duration) + 1.0
    if far > X_MAX:
        raise ValueError(f"--terrain: a {duration:g} s run at {v:g} m/s may walk {far:.0f} m; "
                         f"the ground ends at {X_MAX:g} m (shorten --duration)")


def height(xp, prof, x):
    """Ground height (m) at positions ``x`` on the profile ``prof`` (:data:`NCOL` heights at
    :data:`GRID_X`, or a batch of them): the straight line between samples, as the height
    field's surface; constant beyond the ends."""
    u = xp.clip((xp.asarray(x) - X_MIN) / DX, 0.0, NCOL - 1.000001)
    i = xp.floor(u)
    w = u - i
    i = i.astype(np.int32) if hasattr(i, "astype") else int(i)
    return prof[..., i] * (1.0 - w) + prof[..., i + 1] * w


def ground_z(xp, prof):
    """The ground height function ``x -> z`` (m) of a profile, as
    :func:`mjx_walk.descriptors.observe` takes it."""
    return lambda x: height(xp, prof, x)


def hfield_data(prof):
    """``hfield_data`` of the model's height field for a profile (numpy or jax; the last axis
    is the profile): elevations in 0..1, the same for both rows."""
    e = (prof - Z0) / ELEV
    xp = np if isinstance(prof, np.ndarray) else _jnp()
    return xp.concatenate([e, e], axis=-1)


def _jnp():
    import jax.numpy as jnp

    return jnp


def nonflat(terrain: Terrain | None) -> Terrain | None:
    """``terrain``, or None where it is flat (None or no steps)."""
    return terrain if terrain is not None and not terrain.flat else None


def uneven_mjcf(xml: str) -> str:
    """The robot's MJCF with the floor plane replaced by the height field (its collision
    classes: contype 1, conaffinity 0, as the plane's), heights set later (zero: flat)."""
    floor = '<geom name="floor" type="plane" size="0 0 0.05"'
    if floor not in xml:
        raise ValueError("the model has no floor plane to replace")
    cx = 0.5 * (X_MIN + X_MAX)
    half = 0.5 * (X_MAX - X_MIN)
    xml = xml.replace(floor, f'<geom name="floor" type="hfield" hfield="ground" '
                             f'pos="{cx:.6g} 0 {Z0:.6g}"', 1)
    asset = (f'<asset>\n    <hfield name="ground" nrow="2" ncol="{NCOL}" '
             f'size="{half:.6g} {HALF_WIDTH:.6g} {ELEV:.6g} {BASE:.6g}"/>\n  </asset>\n  ')
    i = xml.index("<worldbody>")
    return xml[:i] + asset + xml[i:]


def load_model(spec=None, uneven: bool = False):
    """``mujoco.MjModel`` of the robot (``spec``: a :class:`mjx_walk.model.RobotSpec`, None =
    default); ``uneven``: its floor is the height field, flat until a profile is written
    (:func:`set_ground`); else ``robot.load_model(spec)`` (the plane). Both runners build their
    model here (:class:`mjx_walk.cpu.Runner`, :class:`mjx_walk.rollout.Sim`)."""
    import mujoco

    from mjx_walk import model as robot

    if not uneven:
        return robot.load_model(spec)
    m = mujoco.MjModel.from_xml_string(uneven_mjcf(robot.build_mjcf(spec or robot.RobotSpec())))
    set_ground(m, np.zeros(NCOL))
    return m


def set_ground(m, prof: np.ndarray) -> None:
    """Write a profile into a height-field model (:func:`load_model`) in place."""
    m.hfield_data[:] = hfield_data(np.asarray(prof, dtype=np.float64))


def profiles(terrain: Terrain | None, seeds) -> np.ndarray:
    """(S, NCOL) profiles of ``terrain`` for runs of start seeds ``seeds`` (all the same
    unless the kind is random)."""
    seeds = [int(s) for s in np.asarray(seeds).reshape(-1)]
    if terrain is None or terrain.flat:
        return np.zeros((len(seeds), NCOL))
    if not terrain.random:
        return np.broadcast_to(terrain.profile(0), (len(seeds), NCOL)).copy()
    return np.stack([terrain.profile(s) for s in seeds])


def record(terrain: Terrain | None, seed: int = 0) -> dict:
    """JSON fields of a run's terrain: the spec ('' = flat) and its steps (a kerbs run: its
    own draw's; rough: none)."""
    t = terrain or Terrain()
    return {"terrain": t.spec or None,
            "terrain_steps": [{"height_m": h, "at_m": x} for h, x in t.steps_of(seed)]}
