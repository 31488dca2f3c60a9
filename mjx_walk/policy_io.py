"""The ``.npz`` policy format (``mjx_walk.policy/1``, interface.md): save atomically, load and
validate.

The container is interface.md's (``format``, ``controller``, named parameter arrays,
``meta_json``); what the parameters mean is pinned by ``meta_json``'s ``controller_version``.
Version 2 (local control): posture policies are tables over speed x slope knots and gains are
scheduled over speed (:mod:`mjx_walk.params`). Version-1 files (policies linear in
``[1, v, sigma, v^2, v sigma]``, scalar gains) still load: they are sampled at the knots
(:func:`mjx_walk.params.from_legacy`), exact on the knots and interpolated between them.
Version 3: the learned IP foot-placement tables have a slope axis (v_des x slope knots x omega,
:data:`mjx_walk.params.IP_TABLE_SHAPE`); version-2 files (and version-1 files, converted) load
with their (v_des, omega) tables repeated on every slope knot
(:func:`mjx_walk.params.from_version2`: the same behaviour), and say so in
``meta["converted_from"]``.
Version 5: the push-off gain and phase ``po_gain``, ``po_phase`` have a slope axis (speed x
slope knots, kind ``slope_sched`` of :mod:`mjx_walk.params`), so uphill cells can push off
harder than level ground; files of versions 1-4 load with their per-speed values on every
slope knot
(:func:`mjx_walk.params.from_version4`: the same behaviour, bit for bit).
Version 6: an actuation-latency predictor (``pred_lead``, per speed knot: the joint loops see
the joint state predicted that far ahead); files of versions 1-5 load with it off
(:func:`mjx_walk.params.from_version5`: the same behaviour, bit for bit).
Version 7: a speed trim (``speed_trim``, over speed x slope knots: an integral of the step
speed's error on the command the IP layer aims at); files of versions 1-6 load with it off
(:func:`mjx_walk.params.from_version6`: the same behaviour, bit for bit).
Version 8: the Smith term of the latency predictor (``pred_smith``, per speed knot: the
prediction also counts the torques commanded and not yet acting); files of versions 1-7 load
with it off (:func:`mjx_walk.params.from_version7`: the same behaviour, bit for bit).
Files written on 2026-12-14 say ``mjx_walk.policy/2`` for the same container; they load as is.

A policy file holds plain numpy arrays only (loadable with ``allow_pickle=False``): ``format``,
``controller``, one array per parameter of :mod:`mjx_walk.params` and ``meta_json`` (a JSON
string: model hash, optimiser, seed, grid, fitness, creation time).
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from mjx_walk import params as P

FORMAT = "mjx_walk.policy/1"
FORMAT_ALIASES = ("mjx_walk.policy/2",)  # the same container, as written for one day
# Bumped whenever the controller's behaviour for the same parameters changes. 2: local control
# (tables over knots), the geometric fall check. 3: IP foot-placement tables with a slope axis.
# 4: the back step (parameter ``back_step``). 5: push-off over speed x slope knots.
# 6: the actuation-latency predictor (``pred_lead``). 7: the speed trim (``speed_trim``).
# 8: the Smith term of the latency predictor (``pred_smith``).
# Files without the key are version 1.
CONTROLLER_VERSION = 8
# converted on load: version 1 (polynomials -> tables), version 2 (IP tables -> slope axis),
# versions 1-3 get ``back_step`` 0 (no back step: their behaviour unchanged), versions 2-4
# ``po_gain`` and ``po_phase`` on every slope knot (version 1's scalars: on every knot),
# versions 1-5 ``pred_lead`` 0 (no prediction), versions 1-6 ``speed_trim`` gain 0 (no trim),
# versions 1-7 ``pred_smith`` 0 (no Smith term)
RUNNABLE_VERSIONS = (1, 2, 3, 4, 5, 6, 7, 8)
CONTROLLERS = ("descriptive", "lipm", "descriptive+mlp")
# A neural policy (descriptive+mlp) also stores its network as plain arrays whose names start
# with this prefix (mjx_walk.residual.to_arrays); load_policy returns them as meta["mlp"].
NEURAL_PREFIX = "mlp_"


SHIPPED = Path(__file__).resolve().parent.parent / "checkpoints" / "default.npz"


class PolicyError(ValueError):
    """A policy file is missing, malformed or inconsistent (the message says exactly what)."""


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file in the same folder + os.replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def save_policy(path: str | Path, params: dict[str, Any], meta: dict | None = None,
                controller: str = "descriptive",
                extra: dict[str, np.ndarray] | None = None, spec=None) -> None:
    """Validate and write a policy file atomically. ``extra``: a neural policy's arrays (names
    starting with :data:`NEURAL_PREFIX`), stored as they are; ``spec``: the
    :class:`mjx_walk.model.RobotSpec` it was made for (its model hash is recorded; None: the
    shipped robot)."""
    errs = P.check(params)
    if errs:
        raise PolicyError("; ".join(errs))

    m = {"model_hash": _hash(spec), "controller_version": CONTROLLER_VERSION,
         "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")}
    m.update({k: v for k, v in (meta or {}).items()
              if k not in ("model_hash", "controller_version", "converted_from")})
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in params.items()}
    for k, v in (extra or {}).items():
        if not k.startswith(NEURAL_PREFIX) or k in arrays:
            raise PolicyError(f"extra array {k!r} must start with {NEURAL_PREFIX!r}")
        arrays[k] = np.asarray(v)
    buf = io.BytesIO()
    np.savez(buf, format=np.array(FORMAT), controller=np.array(controller),
             meta_json=np.array(json.dumps(m, default=float)), **arrays)
    atomic_write_bytes(path, buf.getvalue())


def _hash(spec) -> str:
    from mjx_walk.model import model_hash

    return model_hash() if spec is None else model_hash(spec)


def load_policy(path: str | Path, spec=None) -> tuple[dict[str, np.ndarray], dict, str]:
    """Load and validate a policy file: (params, meta, controller); ``spec``: the robot it must
    have been made for (None: the shipped one). Raises :class:`PolicyError`."""
    path = Path(path)
    if not path.exists():
        raise PolicyError(f"policy file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise PolicyError(f"policy file {str(path)!r} is not a valid .npz: {e}") from None
    for key in ("format", "controller", "meta_json"):
        if key not in data:
            raise PolicyError(f"policy file {str(path)!r} lacks '{key}'")
    fmt = str(data.pop("format"))
    if fmt != FORMAT and fmt not in FORMAT_ALIASES:
        raise PolicyError(f"policy file {str(path)!r} has format {fmt!r}, expected {FORMAT!r}")
    controller = str(data.pop("controller"))
    if controller not in CONTROLLERS:
        raise PolicyError(f"policy file {str(path)!r}: unknown controller {controller!r}")
    try:
        meta = json.loads(str(data.pop("meta_json")))
    except json.JSONDecodeError as e:
        raise PolicyError(f"policy file {str(path)!r}: meta_json is not JSON ({e})") from None
    ver = meta.get("controller_version", 1)
    mh = meta.get("model_hash")
    if ver not in RUNNABLE_VERSIONS or (mh is not None and mh != _hash(spec)):
        raise PolicyError(
            f"policy file {str(path)!r} was made for controller_version {ver} on model "
            f"{mh}; this code runs controller_version {RUNNABLE_VERSIONS} on model "
            f"{_hash(spec)}")
    if ver == 1 and controller == "descriptive":
        old = P.legacy_shapes()
        bad = [k for k in data if k in old and np.shape(data[k]) != old[k]]
        if bad:
            raise PolicyError(f"policy file {str(path)!r} (controller_version 1): parameters "
                              f"{bad} do not have their version-1 shapes")
        data = P.from_legacy(data)
        meta = dict(meta, converted_from="controller_version 1")
    elif ver == 2:
        data = P.from_version2(data)
        meta = dict(meta, converted_from="controller_version 2")
    if 2 <= ver < 5:
        data = P.from_version4(data)
        meta.setdefault("converted_from", f"controller_version {ver}")
    if ver < 4 and "back_step" not in data:
        data["back_step"] = np.float64(0.0)
        meta.setdefault("converted_from", f"controller_version {ver}")
    if ver < 6 and "pred_lead" not in data:
        data = P.from_version5(data)
        meta.setdefault("converted_from", f"controller_version {ver}")
    if ver < 7 and "speed_trim" not in data:
        data = P.from_version6(data)
        meta.setdefault("converted_from", f"controller_version {ver}")
    if ver < 8 and "pred_smith" not in data:
        data = P.from_version7(data)
        meta.setdefault("converted_from", f"controller_version {ver}")
    neural = {k: data.pop(k) for k in list(data) if k.startswith(NEURAL_PREFIX)}
    if controller == "descriptive+mlp":
        from mjx_walk.residual import MLP

        try:
            MLP(neural)
        except ValueError as e:
            raise PolicyError(f"policy file {str(path)!r}: {e}") from None
        meta = dict(meta, mlp=neural)
    errs = P.check(data)
    if errs:
        raise PolicyError(f"policy file {str(path)!r}: " + "; ".join(errs))
    return {k: np.asarray(v, dtype=np.float64) for k, v in data.items()}, meta, controller
