"""The one worker of this folder's probes (``emulate.py``, ``probe.py``, ``probe14.py``): walk
jobs ``(params, speed, slope_deg, start, seed)`` for 20 s in plain MuJoCo on spawn workers, one
cached Runner per worker; each result is the run's ``replay`` JSON object with ``accepted``.
:func:`walk_variants` walks every variant of a policy on every cell and groups the results."""

from multiprocessing import get_context

_RUNNER = []


def _walk_one(job):
    from mjx_walk import cpu, metrics, scenario

    params, v, s, start, seed = job
    if not _RUNNER:
        _RUNNER.append(cpu.Runner())
    out, _ = cpu.replay_json(
        _RUNNER[0], params, scenario.make(v, s, None, start, seed), 20.0, policy="probe"
    )
    out["accepted"] = metrics.acceptance(out)
    return out


def walk(jobs, workers=2):
    """Results of ``jobs`` in order."""
    with get_context("spawn").Pool(workers) as pool:
        return pool.map(_walk_one, jobs)


def walk_variants(names, cells, params_of):
    """``{name: [(cell, result), ...]}`` in ``cells`` order: every cell ``(speed, slope_deg,
    start, seed)`` walked with ``params_of(name, cell)`` for each variant name, in one pool."""
    jobs = [(nm, c) for nm in names for c in cells]
    out = walk([(params_of(nm, c), *c) for nm, c in jobs])
    return {nm: [(c, r) for (n, c), r in zip(jobs, out, strict=True) if n == nm] for nm in names}
