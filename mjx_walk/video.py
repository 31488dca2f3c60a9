"""See it walk: animations of one CPU run.

- :func:`choose_gl_backend` / :func:`ensure_gl_backend`: pick an OpenGL backend that works on a
  headless machine (EGL, then OSMesa) and put it in ``MUJOCO_GL`` before MuJoCo loads GL (MuJoCo
  reads ``MUJOCO_GL`` once, when ``import mujoco`` runs, so this module never imports MuJoCo at
  import time).
- :class:`Mp4Renderer`: MuJoCo offscreen frames of :class:`mjx_walk.cpu.Runner` written as an
  H.264 MP4 (imageio + imageio-ffmpeg, which ships its own ffmpeg): a side camera that tracks the
  torso, the command, the measured speed and the slope written on every frame, and the push drawn
  as an arrow on the torso while it acts. A sloped run is shown with gravity pointing down (the
  frame is rotated by the slope), so uphill looks uphill.
- :func:`stick_figure_gif`: the same run as a stick figure drawn with matplotlib from the runner's
  :class:`~mjx_walk.cpu.Trace`, for machines with no GL at all.

Both play at real-time speed: frame k shows the first control step that ends after k / fps
(:func:`frame_indices`), so a run of T seconds has ceil(T * fps) frames.
"""

from __future__ import annotations

import io
import math
import os
import subprocess
import sys
import tempfile
import time
from collections import deque
from collections.abc import Callable, Mapping, MutableMapping
from pathlib import Path

import numpy as np

VIDEO_FPS = 30  # MP4 frames per second of simulated time (real-time playback)
GIF_FPS = 20  # GIF frame delays are whole centiseconds: 20 fps is exactly 5 cs
VIDEO_SIZE = (640, 360)  # MP4 frame (width, height), pixels
HEADLESS_BACKENDS = ("egl", "osmesa")  # tried in this order when MUJOCO_GL is unset
_DISABLED = ("disable", "disabled", "off", "false", "0")
PUSH_RGB = (230, 20, 20)  # the push arrow and label (the model's colours: blue, green, ochre)
_EPS = 1e-9  # s: control-step times are sums of floats; k / fps on a step boundary is "before"


class GLUnavailable(RuntimeError):
    """No OpenGL backend can render here; the message says what was tried (one line)."""


# ---- GL backend choice ---------------------------------------------------------------------------
def choose_gl_backend(env: Mapping[str, str], probe: Callable[[str], bool]) -> str | None:
    """The ``MUJOCO_GL`` value to render with, or None if no OpenGL backend works.

    A ``MUJOCO_GL`` the user set is kept as it is (None if it turns GL off). Otherwise each
    candidate is tried with ``probe(backend) -> bool``: ``glfw`` first where a display exists
    (``DISPLAY`` or ``WAYLAND_DISPLAY``), then EGL, then OSMesa. Pure: ``env`` is only read.
    """
    current = env.get("MUJOCO_GL", "").strip().lower()
    if current:
        return None if current in _DISABLED else current
    display = bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))
    for backend in (("glfw",) if display else ()) + HEADLESS_BACKENDS:
        if probe(backend):
            return backend
    return None


_PROBE = """
import mujoco
ctx = mujoco.GLContext(64, 64)
ctx.make_current()
con = mujoco.MjrContext(mujoco.MjModel.from_xml_string("<mujoco/>"), 100)
con.free()
ctx.free()
"""


def probe_gl(backend: str, timeout_s: float = 60.0) -> bool:
    """True if MuJoCo can create an OpenGL context with ``MUJOCO_GL=backend`` and make it current
    (and build its render context on it). Runs in a fresh Python process, so a failing backend
    cannot break this one, and this process's ``import mujoco`` is left to come later."""
    env = dict(os.environ, MUJOCO_GL=backend)
    try:
        p = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                           timeout=timeout_s)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return p.returncode == 0


def ensure_gl_backend(env: MutableMapping[str, str] | None = None,
                      probe: Callable[[str], bool] = probe_gl) -> str | None:
    """Choose a backend (:func:`choose_gl_backend`) and set ``env["MUJOCO_GL"]`` to it
    (``os.environ`` by default). Call before the first ``import mujoco`` of the process; where
    MuJoCo is already imported the choice still names what works, but MuJoCo keeps the backend it
    loaded. Returns the backend, or None where none works."""
    env = os.environ if env is None else env
    backend = choose_gl_backend(env, probe)
    if backend is not None and not env.get("MUJOCO_GL", "").strip():
        env["MUJOCO_GL"] = backend
    return backend


def no_gl_message(env: Mapping[str, str] | None = None) -> str:
    """One line for a user whose machine has no working OpenGL backend."""
    env = os.environ if env is None else env
    current = env.get("MUJOCO_GL", "").strip()
    if current.lower() in _DISABLED:
        return (f"--video needs OpenGL and MUJOCO_GL={current} turns it off; unset MUJOCO_GL, "
                f"or use --gif OUT.gif for a stick-figure animation that needs no GL")
    if current:
        why = f"MUJOCO_GL={current} renders nothing here"
    else:
        tried = (("glfw",) if env.get("DISPLAY") or env.get("WAYLAND_DISPLAY") else ()) \
            + HEADLESS_BACKENDS
        why = f"no OpenGL backend works here (tried {', '.join(tried)})"
    return (f"--video needs OpenGL and {why}; install Mesa's EGL or OSMesa, or use "
            f"--gif OUT.gif for a stick-figure animation that needs no GL")


# ---- frame sampling ------------------------------------------------------------------------------
def frame_count(t_end: float, fps: float) -> int:
    """Frames of a real-time animation of a run whose last control step ends at ``t_end`` s."""
    return max(0, math.ceil(t_end * fps - _EPS * fps))


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Indices into ``t`` ((T,) end times of the control steps, s, increasing) of the animation
    frames: frame k is the first step that ends after k / fps (a step may repeat where the
    control period is longer than a frame)."""
    t = np.asarray(t, dtype=np.float64)
    if t.size == 0:
        return np.zeros(0, dtype=int)
    k = np.arange(frame_count(float(t[-1]), fps))
    return np.searchsorted(t, k / fps + _EPS, side="right")


def _push_on(scn, t0: float) -> bool:
    """Whether the push acts during the control step that starts at ``t0`` (as
    :func:`mjx_walk.episode.external_forces`)."""
    f, s, d = float(scn.push_force), float(scn.push_start), float(scn.push_duration)
    return f != 0.0 and s <= t0 < s + d


def _font(size: int):
    from PIL import ImageFont

    try:
        from matplotlib import font_manager

        return ImageFont.truetype(font_manager.findfont("DejaVu Sans"), size)
    except (OSError, ValueError, ImportError):
        return ImageFont.load_default()


def _rotated_size(w: int, h: int, deg: float) -> tuple[int, int]:
    """Even (width, height) of a render that still fills ``w x h`` after rotating by ``deg``."""
    c, s = abs(math.cos(math.radians(deg))), abs(math.sin(math.radians(deg)))
    return 2 * math.ceil((w * c + h * s) / 2 + 1), 2 * math.ceil((w * s + h * c) / 2 + 1)


# ---- MP4 ---------------------------------------------------------------------------------------
class Mp4Renderer:
    """Renders control steps of one :class:`mjx_walk.cpu.Runner` run into an MP4.

    Pass :meth:`frame` as the runner's ``render_fn``, then :meth:`close` (writes the file
    atomically: a temp file in the same folder, then ``os.replace``) or :meth:`abort`.
    Raises :class:`GLUnavailable` where MuJoCo cannot create its OpenGL context. Sets the
    model's offscreen buffer size (``vis.global_.offwidth/offheight``) to what a sloped
    frame needs; nothing else of the model changes.
    """

    def __init__(self, runner, scn, path: str | Path, *, fps: int = VIDEO_FPS,
                 size: tuple[int, int] = VIDEO_SIZE, label: str = ""):
        import warnings

        import mujoco

        from mjx_walk.episode import CTRL_SUBSTEPS

        self.m, self.mc, self.scn = runner.m, runner.mc, scn
        self.slope_deg = float(np.rad2deg(float(scn.slope)))
        self.size, self.fps, self.label = size, fps, label
        self.rw, self.rh = _rotated_size(*size, self.slope_deg) if self.slope_deg else size
        vis = self.m.vis.global_
        vis.offwidth, vis.offheight = max(vis.offwidth, self.rw), max(vis.offheight, self.rh)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.r = mujoco.Renderer(self.m, self.rh, self.rw)
        except Exception as e:  # noqa: BLE001 - any failure here means: no usable GL context
            first = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise GLUnavailable(f"{no_gl_message()} ({first})") from None
        self.dt = float(self.m.opt.timestep) * CTRL_SUBSTEPS
        self.cam = mujoco.MjvCamera()
        self.cam.distance, self.cam.azimuth, self.cam.elevation = 3.2, 90.0, -8.0
        self.font, self.big = _font(16), _font(22)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.",
                                   suffix=".tmp.mp4")  # ffmpeg picks the container by suffix
        os.close(fd)
        self.tmp = Path(tmp)
        try:
            import imageio.v2 as imageio

            self.w = imageio.get_writer(
                self.tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=None,
                pixelformat="yuv420p", macro_block_size=8, ffmpeg_log_level="error",
                output_params=["-preset", "veryfast", "-movflags", "+faststart"])
        except BaseException:
            self.r.close()
            self.tmp.unlink()
            raise
        self.k = 0  # frames written
        self.render_s = 0.0  # wall seconds spent drawing and encoding frames
        self.hist: deque[tuple[float, float]] = deque()  # (t, CoM forward) of the last 1 s

    def frame(self, m, d, i: int) -> None:
        """``render_fn(m, d, i)`` of the runner: called after control step ``i`` (ending at
        ``(i + 1) * dt``); writes the frames that fall due."""
        t = (i + 1) * self.dt
        if not t > self.k / self.fps + _EPS:
            return
        t0 = time.perf_counter()
        img = self._draw(d, i, t)
        while t > self.k / self.fps + _EPS:
            self.w.append_data(img)
            self.k += 1
        self.render_s += time.perf_counter() - t0

    def _draw(self, d, i: int, t: float) -> np.ndarray:
        import mujoco
        from PIL import Image, ImageDraw

        from mjx_walk import descriptors

        tid = self.mc.torso_body_id
        self.cam.lookat[:] = [float(d.xpos[tid, 0]), 0.0, 0.85]
        self.r.update_scene(d, self.cam)
        scene = self.r.scene
        # Shadows and reflections cost 4x on software GL and show little in a side view.
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        for j in range(scene.nlight):  # the model's lamp follows the walker, or it walks off
            if not scene.lights[j].headlight:  # into the dark
                scene.lights[j].pos[0] += float(d.xpos[tid, 0])
        self._backdrop(scene, float(d.xpos[tid, 0]))
        self._floor_marks(scene, float(d.xpos[tid, 0]))
        push = _push_on(self.scn, i * self.dt)
        if push:
            self._push_arrow(scene, d.xipos[tid])
        rgb = self.r.render()
        img = Image.fromarray(rgb)
        if self.slope_deg:  # gravity down on screen: the sim's floor is z = 0 with tilted gravity
            img = img.rotate(self.slope_deg, resample=Image.BILINEAR)
            w, h = self.size
            x0, y0 = (self.rw - w) // 2, (self.rh - h) // 2
            img = img.crop((x0, y0, x0 + w, y0 + h))
        obs = descriptors.observe(np, self.mc, d)
        v = float(descriptors.forward_speed(np, obs, float(self.scn.slope)))
        s, _ = descriptors.gravity_frame(np, float(obs.com[0]), float(obs.com[1]),
                                         float(self.scn.slope))
        self.hist.append((t, float(s)))
        while self.hist[0][0] < t - 1.0 - _EPS:
            self.hist.popleft()
        t_old, s_old = self.hist[0]
        mean = (s - s_old) / (t - t_old) if t >= 1.0 and t > t_old else float("nan")
        fell = bool(descriptors.fallen(np, obs, float(self.scn.slope), self.mc))
        self._overlay(ImageDraw.Draw(img, "RGBA"), t, v, mean, float(obs.com[0]), push, fell)
        return np.asarray(img.convert("RGB"))

    def _backdrop(self, scene, x: float) -> None:
        """A pale wall far behind the robot instead of the black void (the model has no
        skybox); scene only, the model is unchanged."""
        import mujoco

        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_BOX, np.array([40.0, 0.01, 20.0]),
                            np.array([x, 12.0, 0.0]), np.eye(3).ravel(),
                            np.array([0.72, 0.8, 0.9, 1.0], np.float32))
        g.emission = 0.8
        scene.ngeom += 1

    def _floor_marks(self, scene, x: float) -> None:
        """Lines across the floor every 0.25 m (every metre wider), so the tracking camera shows
        the motion on the plain floor; drawn into the scene only, the model is unchanged."""
        import mujoco

        for xm in np.arange(math.floor((x - 4.0) * 4) / 4, x + 4.0, 0.25):
            if scene.ngeom >= scene.maxgeom:
                return
            major = abs(xm - round(xm)) < 1e-6
            mujoco.mjv_initGeom(
                scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_BOX,
                np.array([0.012 if major else 0.005, 0.5, 0.0005]), np.array([xm, 0.0, 0.0005]),
                np.eye(3).ravel(),
                np.array([0.25, 0.3, 0.3, 1.0] if major else [0.45, 0.5, 0.5, 1.0], np.float32))
            scene.ngeom += 1

    def _push_arrow(self, scene, torso_com: np.ndarray) -> None:
        """An arrow into the torso along the push (horizontal in the gravity frame), its length
        growing with the force (0.5 m per 100 N, 0.3 .. 1.2 m)."""
        import mujoco

        if scene.ngeom >= scene.maxgeom:
            return
        f, sl = float(self.scn.push_force), float(self.scn.slope)
        u = np.sign(f) * np.array([math.cos(sl), 0.0, -math.sin(sl)])
        tip = np.asarray(torso_com, dtype=np.float64) - 0.11 * u - np.array([0.0, 0.15, 0.0])
        tail = tip - float(np.clip(abs(f) / 200.0, 0.3, 1.2)) * u
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3),
                            np.eye(3).ravel(), np.array([*np.divide(PUSH_RGB, 255), 1.0],
                                                        np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, 0.05, tail, tip)
        scene.ngeom += 1

    def _overlay(self, draw, t, v, mean, x, push, fell) -> None:
        w, h = self.size
        slope = self.slope_deg
        hill = "uphill" if slope > 0 else "downhill" if slope < 0 else "level"
        mean_txt = f"{mean:.2f}" if math.isfinite(mean) else " -- "
        lines = [f"t {t:5.2f} s    x {x:5.2f} m    slope {slope:+.1f} deg ({hill})",
                 f"command {float(self.scn.speed):.2f} m/s    CoM speed {v:5.2f} m/s    "
                 f"1 s mean {mean_txt} m/s"]
        draw.rectangle((0, 0, w, 52), fill=(0, 0, 0, 150))
        for j, line in enumerate(lines):
            draw.text((10, 5 + 23 * j), line, font=self.font, fill=(255, 255, 255, 255))
        if push:
            f = float(self.scn.push_force)
            draw.text((10, 62), f"PUSH {f:+.0f} N {'forward' if f > 0 else 'backward'}",
                      font=self.big, fill=(*PUSH_RGB, 255))
        if fell:
            draw.text((w - 90, 62), "FELL", font=self.big, fill=(255, 60, 60, 255))
        if self.label:
            draw.text((10, h - 24), self.label, font=self.font, fill=(220, 220, 220, 255))

    def close(self) -> int:
        """Finish the MP4 and move it into place; returns the number of frames."""
        try:
            self.w.close()
            self.r.close()
            if self.k == 0:
                raise GLUnavailable("--video: the run ended before its first frame")
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.tmp, 0o666 & ~umask)  # mkstemp makes it private; a video is to share
            os.replace(self.tmp, self.path)
        finally:
            if self.tmp.exists():
                self.tmp.unlink()
        return self.k

    def abort(self) -> None:
        """Drop the unfinished file (on an error during the run)."""
        try:
            self.w.close()
        except Exception:  # noqa: BLE001 - the run already failed; keep its error
            pass
        self.r.close()
        if self.tmp.exists():
            self.tmp.unlink()


# ---- GIF ---------------------------------------------------------------------------------------
def stick_figure_gif(trace, body_ids: Mapping[str, int], result: Mapping, path: str | Path, *,
                     fps: int = GIF_FPS, width_m: float = 3.4) -> int:
    """An animated GIF of one run as a stick figure (matplotlib and Pillow only, no GL).

    ``trace`` is the CPU runner's :class:`~mjx_walk.cpu.Trace` (body origins ``xpos`` (T, nbody,
    3), heel/toe centres ``geom`` (T, 4, 3), torso ``pitch`` (T,), forward CoM speed ``v_fw``
    (T,), step end times ``t`` (T,)); ``body_ids`` names the torso, shank and foot bodies;
    ``result`` is the replay JSON (command, slope, push). The view follows the torso over
    ``width_m`` metres, gravity points down (the ground is drawn at the slope), and the push is an
    arrow while it acts. Written atomically; returns the number of frames.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle
    from PIL import Image

    from mjx_walk.plots import stick_points
    from mjx_walk.policy_io import atomic_write_bytes

    idx = frame_indices(trace.t, fps)
    if idx.size == 0:
        raise ValueError("the trace is empty: nothing to animate")
    sl = math.radians(float(result["slope_deg"]))
    rot = np.array([[math.cos(sl), -math.sin(sl)], [math.sin(sl), math.cos(sl)]])

    def view(p):  # sim (x, z) -> screen, gravity down: the floor rises by the slope
        return np.asarray(p)[..., [0, 2]] @ rot.T

    push = result.get("push") or None
    cmd = float(result["speed_cmd"])
    tid = body_ids["torso"]
    dpi = 100
    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=dpi)
    fig.subplots_adjust(0, 0, 1, 1)
    ax.set_axis_off()
    ax.set_aspect("equal")
    x_ticks = np.arange(math.floor(trace.xpos[:, tid, 0].min()) - 3,
                        math.ceil(trace.xpos[:, tid, 0].max()) + 3.01, 0.25)
    g0, g1 = view(np.array([[x_ticks[0], 0, 0], [x_ticks[-1], 0, 0]]))
    ax.fill([g0[0], g1[0], g1[0], g0[0]], [g0[1], g1[1], g1[1] - 5, g0[1] - 5],
            color="0.85", zorder=0)
    ax.plot([g0[0], g1[0]], [g0[1], g1[1]], color="k", lw=1.2, zorder=1)
    for xm in x_ticks:
        a, b = view(np.array([[xm, 0, 0], [xm, 0, -0.06 if abs(xm - round(xm)) < 1e-6 else -0.03]]))
        ax.plot([a[0], b[0]], [a[1], b[1]], color="0.3", lw=1, zorder=1)
    blue, green, ochre = (0.3, 0.4, 0.7), (0.2, 0.6, 0.3), (0.7, 0.5, 0.2)  # as in the model
    red = tuple(np.divide(PUSH_RGB, 255))
    (trunk,) = ax.plot([], [], color=blue, lw=5, solid_capstyle="round", zorder=3)
    head = ax.add_patch(Circle((0.0, 0.0), 0.1, color=blue, zorder=3))
    (leg_l,) = ax.plot([], [], "-o", color=green, lw=2.5, ms=3, zorder=2)
    (leg_r,) = ax.plot([], [], "-o", color=ochre, lw=2.5, ms=3, zorder=4)
    txt = ax.text(0.01, 0.98, "", transform=ax.transAxes, va="top", fontsize=9, family="monospace")
    push_txt = ax.text(0.01, 0.78, "", transform=ax.transAxes, va="top", fontsize=11,
                       color=red, weight="bold")
    dt = float(trace.t[0])  # the first control step ends at one control period
    arrow = None
    frames = []
    for i in idx:
        pts = stick_points(trace.xpos[i], trace.geom[i], float(trace.pitch[i]), body_ids)
        hip = view(trace.xpos[i, tid])
        trunk.set_data(*view(pts["trunk"]).T)
        head.center = tuple(view(pts["head"]))
        leg_l.set_data(*view(pts["leg_l"]).T)
        leg_r.set_data(*view(pts["leg_r"]).T)
        ax.set_xlim(hip[0] - width_m / 2, hip[0] + width_m / 2)
        ax.set_ylim(hip[1] - 1.1, hip[1] - 1.1 + width_m * 0.5625)
        t = float(trace.t[i])
        txt.set_text(f"t {t:5.2f} s   slope {result['slope_deg']:+.1f} deg\n"
                     f"command {cmd:.2f} m/s   CoM speed {float(trace.v_fw[i]):5.2f} m/s")
        if arrow is not None:
            arrow.remove()
            arrow = None
        t0 = t - dt  # the push acted during this step if it was on at the step's start
        on = bool(push) and push["start_s"] <= t0 < push["start_s"] + push["duration_s"]
        push_txt.set_text(f"PUSH {push['force_n']:+.0f} N" if on else "")
        if on:
            u = np.sign(push["force_n"]) * np.array([1.0, 0.0])  # horizontal on screen
            tip = view(pts["trunk"]).mean(axis=0) - 0.12 * u
            tail = tip - float(np.clip(abs(push["force_n"]) / 250.0, 0.25, 1.0)) * u
            arrow = ax.annotate("", xy=tip, xytext=tail, zorder=5,
                                arrowprops=dict(arrowstyle="-|>", color=red, lw=3))
        fig.canvas.draw()
        rgba = np.asarray(fig.canvas.buffer_rgba())
        frames.append(Image.fromarray(rgba[..., :3]).quantize(colors=64))
    plt.close(fig)
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
                   duration=round(1000 / fps), loop=0, disposal=1)
    atomic_write_bytes(path, buf.getvalue())
    return len(frames)
