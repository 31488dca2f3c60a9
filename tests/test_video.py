"""See it walk: the GL backend choice, a 1 s MP4 (frames, size, codec, the push shown), the
stick-figure GIF with GL off, and the demo's walk.mp4 / walk.gif."""

import ctypes.util
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mjx_walk import video

# A run from rest with a push inside its one second: frames 15..20 of the MP4 (t in 0.5..0.7 s)
# and 10..13 of the GIF show it.
PUSH = ["--push", "100,0.2,0.5"]


def _env(**kv):
    """The test's environment without a display or a chosen GL backend, plus ``kv``."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env.update(kv)
    return env


def _cli(args, env, timeout=600):
    return subprocess.run([sys.executable, "-m", "mjx_walk.cli", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


def _red_pixels(rgb: np.ndarray) -> int:
    """Pixels in the colour of the push arrow and label (video.PUSH_RGB, after compression)."""
    a = rgb.astype(int)
    return int(((a[..., 0] > 150) & (a[..., 1] < 70) & (a[..., 2] < 70)).sum())


# ---- the backend choice (no GL needed) ----------------------------------------------------------
class _Probe:
    def __init__(self, works):
        self.works, self.calls = set(works), []

    def __call__(self, backend):
        self.calls.append(backend)
        return backend in self.works


@pytest.mark.parametrize("env,works,expect,calls", [
    ({}, {"egl", "osmesa"}, "egl", ["egl"]),  # EGL first
    ({}, {"osmesa"}, "osmesa", ["egl", "osmesa"]),  # then OSMesa
    ({}, set(), None, ["egl", "osmesa"]),  # none works
    ({"DISPLAY": ":0"}, {"glfw", "egl"}, "glfw", ["glfw"]),  # a display: its window system
    ({"DISPLAY": ":0"}, {"egl"}, "egl", ["glfw", "egl"]),  # ... or EGL where that fails
    ({"MUJOCO_GL": "osmesa"}, {"egl"}, "osmesa", []),  # the user's choice is kept, no probing
    ({"MUJOCO_GL": "disable"}, {"egl"}, None, []),  # ... also when it turns GL off
])
def test_choose_gl_backend(env, works, expect, calls):
    probe = _Probe(works)
    assert video.choose_gl_backend(env, probe) == expect
    assert probe.calls == calls


def test_ensure_gl_backend_sets_mujoco_gl_only_when_it_chose():
    env = {}
    assert video.ensure_gl_backend(env, _Probe({"osmesa"})) == "osmesa"
    assert env == {"MUJOCO_GL": "osmesa"}
    env = {}
    assert video.ensure_gl_backend(env, _Probe(set())) is None
    assert env == {}
    env = {"MUJOCO_GL": "egl"}
    assert video.ensure_gl_backend(env, _Probe(set())) == "egl" and env == {"MUJOCO_GL": "egl"}


def test_frame_indices_real_time():
    t = 0.004 * np.arange(1, 251)  # 1 s of 4 ms control steps (step i ends at (i + 1) dt)
    idx = video.frame_indices(t, 30)
    assert len(idx) == 30 == video.frame_count(1.0, 30)
    shown = t[idx]
    k = np.arange(30)
    assert (shown > k / 30).all() and (shown - 0.004 <= k / 30 + 1e-9).all()  # first step after
    assert len(video.frame_indices(t[:125], 20)) == 10  # 0.5 s at 20 fps


# ---- MP4 -----------------------------------------------------------------------------------------
def _gl_library_present() -> bool:
    return bool(ctypes.util.find_library("EGL") or ctypes.util.find_library("OSMesa"))


@pytest.mark.skipif(not _gl_library_present(), reason="neither libEGL nor libOSMesa here")
def test_replay_video_1s(tmp_path):
    """With MUJOCO_GL unset and no display the CLI finds a backend by itself and writes a 1 s
    H.264 MP4 of 30 frames at 30 fps, 640 x 360, with the push drawn only while it acts."""
    import imageio.v2 as imageio

    out = tmp_path / "v.mp4"
    p = _cli(["replay", "--duration", "1", *PUSH, "--video", str(out),
              "--json", str(tmp_path / "r.json")], _env())
    assert p.returncode == 0, p.stderr
    assert out.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    assert sorted(f.name for f in tmp_path.iterdir()) == ["r.json", "v.mp4"]  # no temp files
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["video"]["frames"] == 30 and r["video"]["fps"] == 30
    reader = imageio.get_reader(out)
    meta = reader.get_meta_data()
    assert meta["codec"] == "h264" and meta["fps"] == 30 and tuple(meta["size"]) == (640, 360)
    frames = [f for f in reader]
    reader.close()
    assert abs(len(frames) - 30) <= 1
    assert all(f.shape == (360, 640, 3) for f in frames)
    assert min(float(f.std()) for f in frames) > 20  # rendered scenes, not blank frames
    label = [_red_pixels(f[55:100]) for f in frames]  # "PUSH +100 N forward" under the text
    arrow = [_red_pixels(f[100:]) for f in frames]  # the arrow on the torso, in the scene
    for red in (label, arrow):
        assert min(red[16:20]) > 150 and max(red[:14] + red[22:]) < 30, (label, arrow)
    assert "wrote" in p.stderr and str(out) in p.stderr


@pytest.mark.parametrize("env", [
    _env(MUJOCO_GL="disable"),  # GL turned off
    _env(PYOPENGL_PLATFORM="none"),  # automatic choice where neither EGL nor OSMesa loads
])
def test_video_without_gl_exits_2_one_line(tmp_path, env):
    out = tmp_path / "v.mp4"
    p = _cli(["replay", "--duration", "1", "--video", str(out)], env, timeout=300)
    lines = [ln for ln in p.stderr.strip().splitlines() if "warp" not in ln]
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert "--video needs OpenGL" in lines[0] and "--gif" in lines[0]
    assert "Traceback" not in p.stderr and not list(tmp_path.iterdir())


# ---- GIF --------------------------------------------------------------------------------------
def test_replay_gif_with_gl_disabled(tmp_path):
    """The stick figure needs no GL: with MUJOCO_GL=disable a 1 s run gives 20 frames at 20 fps
    (50 ms each), frames that change, and the push drawn only while it acts."""
    from PIL import Image

    out = tmp_path / "g.gif"
    p = _cli(["replay", "--duration", "1", *PUSH, "--gif", str(out)], _env(MUJOCO_GL="disable"))
    assert p.returncode == 0, p.stderr
    with Image.open(out) as g:
        assert g.format == "GIF" and g.size == (640, 360) and g.n_frames == 20
        frames, durations = [], []
        for k in range(g.n_frames):
            g.seek(k)
            durations.append(g.info["duration"])
            frames.append(np.asarray(g.convert("RGB")))
    assert set(durations) == {50}
    assert np.abs(frames[0].astype(int) - frames[-1]).sum() > 0
    red = [_red_pixels(f) for f in frames]
    assert min(red[10:14]) > 200 and max(red[:10] + red[14:]) == 0, red


# ---- demo ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("gl", ["auto", "disable"])
def test_demo_writes_its_video(tmp_path, gl):
    if gl == "auto" and not _gl_library_present():
        pytest.skip("neither libEGL nor libOSMesa here")
    env = _env() if gl == "auto" else _env(MUJOCO_GL="disable")
    out = tmp_path / "demo"
    p = _cli(["demo", "--duration", "0.5", "--out", str(out)], env)
    assert p.returncode == 0, p.stderr
    made = {f.name for f in out.iterdir()}
    if gl == "auto":
        assert "walk.mp4" in made and "walk.gif" not in made
        assert f"video: {out / 'walk.mp4'} (15 frames" in p.stdout
    else:
        assert "walk.gif" in made and "walk.mp4" not in made
        assert "stick-figure GIF instead" in p.stdout and str(out / "walk.gif") in p.stdout
