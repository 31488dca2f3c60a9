"""The one worker of this folder's probes (``emulate.py``, ``probe.py``, ``probe14.py``): walk
jobs ``(params, speed, slope_deg, start, seed)`` for 20 s in plain MuJoCo on spawn workers, one
cached Runner per worker; each result is the run's ``replay`` JSON object with ``accepted``."""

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
