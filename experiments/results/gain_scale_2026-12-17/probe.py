"""Which PD-loop changes buy tolerance of actuation delay, and at what nominal cost?

Every variant is the shipped policy with some entries scaled, run in plain MuJoCo on the whole
default grid (speeds 0.2:2.0:0.2 m/s x slopes -10:10:5 deg, walking start, seed 0, 10 s) under
each condition: a delay in ms (``0``, ``4``, ``8``) or ``all`` (issue 13's combined variation:
mass x U(0.85, 1.15), friction U(0.5, 1.2), 8 ms delay, observation noise 0.02, drawn per cell
with numpy seed 0). A run counts as accepted by the grid's acceptance
(:func:`mjx_walk.metrics.acceptance`). Run from the repository root:

    python experiments/results/gain_scale_2026-12-17/probe.py 0,8 VARIANT [VARIANT ...]

VARIANT: ``base`` or ``+``-joined edits ``ENTRY:I:F`` (column I of the (knots, 2) gain ENTRY times
F: 0 = stiffness kp, 1 = damping kd) or ``ENTRY:mul:F`` (the whole entry times F). Appends one
JSON line per (variant, condition) to ``runs.jsonl`` here; ``probe.py --table`` prints them as
the table of ``README.md`` (accepted / no fall, of 50); ``probe.py --write-base KP KD OUT.npz``
writes the scaled policy (:func:`write_base`). The policy is
``checkpoints/default.npz`` or the file named by the environment variable ``POLICY``.
"""

import json
import os
import sys
from multiprocessing import get_context
from pathlib import Path

import numpy as np

OUT = Path(__file__).parent
CELLS = [(v, s) for v in np.round(np.arange(0.2, 2.01, 0.2), 2) for s in (-10., -5., 0., 5., 10.)]
DUR = 10.0
POLICY = os.environ.get('POLICY', 'checkpoints/default.npz')
GROUPS = ('torso_pd', 'swing_hip_pd', 'knee_pd', 'swing_knee_pd', 'ankle_pd')
_S = {}


def variant(p: dict, name: str) -> dict:
    q = {k: np.array(v, dtype=np.float64) for k, v in p.items()}
    for part in name.split('+'):
        if part == 'base':
            continue
        k, i, f = part.split(':')
        if i == 'mul':
            q[k] = q[k] * float(f)
        else:
            q[k][..., int(i)] *= float(f)
    return q


def scenario_of(v: float, s: float, cond: str, n: int):
    from mjx_walk import scenario
    if cond == 'all':
        u = np.random.default_rng(0).uniform(size=(len(CELLS), 2))[n]
        return scenario.make(v, s, start='walking', mass_scale=0.85 + 0.3 * u[0],
                             friction=0.5 + 0.7 * u[1], delay_ms=8.0, obs_noise=0.02)
    return scenario.make(v, s, start='walking', delay_ms=float(cond))


def work(a):
    from mjx_walk import cpu, metrics
    from mjx_walk.policy_io import load_policy
    name, n, cond = a
    if not _S:
        _S['r'] = cpu.Runner()
        _S['p'] = load_policy(POLICY)[0]
    v, s = CELLS[n]
    out, _ = cpu.replay_json(_S['r'], variant(_S['p'], name), scenario_of(v, s, cond, n), DUR,
                             policy=POLICY)
    return dict(speed=float(v), slope_deg=float(s), fell=out['fell'],
                fall_time_s=out['fall_time_s'], mean_speed=out['mean_speed'],
                accepted=metrics.acceptance(out), knee_deg=out['mean_stance_knee_deg'])


def label(name: str) -> str:
    """A short label: the same kp and kd factors on all five PD groups are named so."""
    f = {}
    for part in name.split('+'):
        k, i, v = (part.split(':') + ['', ''])[:3]
        f[(k, i)] = v
    if set(f) == {(g, i) for g in GROUPS for i in '01'}:
        kp, kd = {f[(g, '0')] for g in GROUPS}, {f[(g, '1')] for g in GROUPS}
        if len(kp) == 1 and len(kd) == 1:
            return f'all five PD groups kp x{kp.pop()}, kd x{kd.pop()}'
    return f'`{name}`'


def write_base(kp: float, kd: float, path: str) -> None:
    """Write the policy with kp x ``kp``, kd x ``kd`` on all five PD groups (:func:`variant`),
    clipped to the parameter bounds, as a policy file (``base_kp0.4_kd0.3.npz``: 0.4 0.3)."""
    from mjx_walk import params as P
    from mjx_walk import policy_io
    p, m, _ = policy_io.load_policy(POLICY)
    lo, hi = P.bounds()
    name = '+'.join(f'{g}:{i}:{f}' for g in GROUPS for i, f in ((0, kp), (1, kd)))
    q = {k: np.clip(v, lo[k], hi[k]) if k in GROUPS else v for k, v in variant(p, name).items()}
    meta = {'note': f'{POLICY} with every joint PD group ({", ".join(GROUPS)}) at kp x{kp:g}, '
                    f'kd x{kd:g}, clipped to the parameter bounds; a base for a delay-robust ES '
                    '(issue 13), not a shipped policy',
            'machine': '2-core Intel Xeon CPU (scaled by probe.py --write-base)',
            'base': f"{POLICY} (h), created {m['created']}"}
    policy_io.save_policy(path, q, meta)


def table() -> str:
    """Markdown table of ``runs.jsonl``: accepted / no fall per (policy, variant) and condition."""
    rows: dict = {}
    for line in (OUT / 'runs.jsonl').read_text().splitlines():
        d = json.loads(line)
        r = d['runs']
        cell = f"{sum(x['accepted'] for x in r)} / {sum(not x['fell'] for x in r)}"
        rows.setdefault((Path(d['policy']).name, d['variant']), {})[d['condition']] = cell
    conds = ['0', '4', '8', 'all']
    out = ['| policy | variant | ' + ' | '.join(f'{c} ms' if c != 'all' else 'all four'
                                                for c in conds) + ' |',
           '|---|---|' + '---|' * len(conds)]
    for (pol, var), c in rows.items():
        out.append(f'| {pol} | {label(var)} | ' + ' | '.join(c.get(k, '') for k in conds) + ' |')
    return '\n'.join(out)


if __name__ == '__main__':
    if sys.argv[1:] == ['--table']:
        print(table())
        sys.exit(0)
    if sys.argv[1:2] == ['--write-base']:
        write_base(float(sys.argv[2]), float(sys.argv[3]), sys.argv[4])
        sys.exit(0)
    pool = get_context('spawn').Pool(2)
    for name in sys.argv[2:]:
        for cond in sys.argv[1].split(','):
            res = pool.map(work, [(name, n, cond) for n in range(len(CELLS))])
            nf = sum(not r['fell'] for r in res)
            ac = sum(r['accepted'] for r in res)
            print(f'{POLICY} | {name} | {cond} | no fall {nf}/50 | accepted {ac}/50', flush=True)
            with open(OUT / 'runs.jsonl', 'a') as fh:
                rec = dict(policy=POLICY, variant=name, condition=cond, runs=res)
                fh.write(json.dumps(rec) + '\n')
