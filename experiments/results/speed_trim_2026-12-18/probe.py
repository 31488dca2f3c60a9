"""Walk cells of the shipped policy with the speed trim (controller_version 7) set by hand, in
plain MuJoCo, 20 s (``DUR``), two spawn workers; prints one line per run and the count.

    GAIN=0.2 MAX=0.4 [ERR=0.1] [LEVEL=1] [MODE=both|fp|ankle] [POLICY=...] \\
        python probe.py "(1.3,2.5,'walking',0)" "(1.2,10,'rest',1)" ...

A cell is ``(speed, slope_deg, start, seed)``. ``GAIN``/``MAX``/``ERR``: ``speed_trim`` =
[GAIN, MAX, ERR] on every speed x slope knot (``ERR=10``: no error clip, as the first runs),
or (``LEVEL=1``) GAIN on the level-ground column only and 0 at -10 and +10 deg (bilinear in
between: GAIN / 2 at +-5 deg); GAIN may also be 10 comma-separated values, one per speed knot;
no ``GAIN``: the policy as it is.
``MODE`` (a diagnostic): ``fp`` aims only the foot placement at the trimmed command (the
stance-ankle law at the command), ``ankle`` the reverse; ``both`` is the controller.
"""

import os
import sys
from multiprocessing import get_context

import numpy as np

_R = []


def _setup():
    from mjx_walk import controller as C
    from mjx_walk import episode as E
    from mjx_walk import policy_io

    mode = os.environ.get("MODE", "both")
    ob, ov, os_ = C.balance, C.velocity, C.step
    seen = {}

    def step(xp, p, cs, *a, **k):
        seen["trim"] = cs.v_trim
        return os_(xp, p, cs, *a, **k)

    if mode in ("fp", "ankle"):
        C.step = E.controller.step = step
    if mode == "ankle":  # foot placement at the command
        C.balance = lambda xp, p, cs, obs, ph, v, *a: ob(xp, p, cs, obs, ph, v - cs.v_trim, *a)
    if mode == "fp":  # the stance-ankle law at the command
        C.velocity = lambda xp, p, obs, legs, bal, v, *a: ov(
            xp, p, obs, legs, bal, v - seen["trim"], *a
        )
    p = policy_io.load_policy(os.environ.get("POLICY", "checkpoints/default.npz"))[0]
    if "GAIN" in os.environ:
        p["speed_trim"] = env_trim(p["speed_trim"].shape, level=bool(os.environ.get("LEVEL")))
    return p


def env_trim(shape, level: bool) -> np.ndarray:
    """A ``speed_trim`` array from the environment: ``GAIN`` (one value, or one per speed knot,
    comma-separated) on every knot or (``level``) on the level-ground column only, ``MAX``
    (default 0.4) and ``ERR`` (default 0.1) everywhere. Also used by ``trace.py`` and
    ``basin_probe.py``."""
    gain = np.array(os.environ["GAIN"].split(","), float)
    t = np.zeros(shape)
    t[..., 1] = float(os.environ.get("MAX", "0.4"))
    t[..., 2] = float(os.environ.get("ERR", "0.1"))
    if not level:
        t[..., 0] = gain[:, None]
    t[:, 1, 0] = gain  # the level-ground column
    return t


def one(job):
    from mjx_walk import cpu, metrics, scenario

    if not _R:
        _R.extend([cpu.Runner(), _setup()])
    v, s, start, seed = job
    out, _ = cpu.replay_json(
        _R[0],
        _R[1],
        scenario.make(v, s, None, start, seed),
        float(os.environ.get("DUR", "20")),
        policy="probe",
    )
    out["accepted"] = metrics.acceptance(out)
    return out


if __name__ == "__main__":
    cells = [tuple(eval(c)) for c in sys.argv[1:]]
    with get_context("spawn").Pool(2) as pool:
        outs = pool.map(one, cells)
    for c, r in zip(cells, outs, strict=True):
        print(
            c,
            round(r["mean_speed"], 4),
            r["cadence_steps_per_s"],
            "fell" if r["fell"] else "",
            r["accepted"],
        )
    print(
        "accepted",
        sum(r["accepted"] for r in outs),
        "of",
        len(outs),
        "fell",
        sum(r["fell"] for r in outs),
    )
