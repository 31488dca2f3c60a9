"""The ``.npz`` policy format (``mjx_walk.policy/1``, interface.md): save atomically, load and
validate.

The container is interface.md's (``format``, ``controller``, named parameter arrays,
``meta_json``); ``meta_json``'s ``controller_version`` says which controller wrote it. What the
parameters mean comes from their schema (:func:`mjx_walk.params.conform`), not from a ladder of
per-version converters: a parameter a file lacks takes the value that means "the feature off"
(``back_step``, ``pred_lead``, ``speed_trim``, ``pred_smith``: files of versions 2-7 behave as
they did), and an entry stored without its slope axis (the IP tables of version 2, the push-off
of versions 2-4) holds the same value on every slope knot; such a file says so in
``meta["converted_from"]`` and ``meta["schema_filled"]``. Version-1 files (polynomial policies)
are no longer read (none is kept; the last code that read them is commit ``8e276d2``).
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
from typing import Any, NamedTuple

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
# versions 2-7 load through the parameters' schema (params.conform); version 1 is not read
RUNNABLE_VERSIONS = (2, 3, 4, 5, 6, 7, 8)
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
              if k not in ("model_hash", "controller_version", "converted_from",
                            "schema_filled")})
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


class Policy(NamedTuple):
    """A loaded policy file: its parameters (float64 arrays), ``meta_json`` and controller kind;
    unpacks as ``params, meta, controller``."""

    params: dict[str, np.ndarray]
    meta: dict
    controller: str

    @property
    def network(self) -> dict[str, np.ndarray] | None:
        """The residual network's arrays of a ``descriptive+mlp`` policy (else None)."""
        return self.meta.get("mlp")


def load_policy(path: str | Path, spec=None) -> Policy:
    """Load and validate a policy file (:class:`Policy`); ``spec``: the robot it must have been
    made for (None: the shipped one). Raises :class:`PolicyError`."""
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
    neural = {k: data.pop(k) for k in list(data) if k.startswith(NEURAL_PREFIX)}
    data, filled = P.conform(data)
    if filled:
        meta = dict(meta, converted_from=f"controller_version {ver}", schema_filled=filled)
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
    return Policy({k: np.asarray(v, dtype=np.float64) for k, v in data.items()}, meta, controller)
