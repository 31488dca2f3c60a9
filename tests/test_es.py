"""ES over the grid: improves, resumes exactly; fitness terms; forward-mode gradient."""

import copy
import csv

import numpy as np
import pytest

from mjx_walk.optim import es
from mjx_walk.optim import fitness as F

# Tiny: 2 cells, 1.5 s episodes, population 6; the starting point is deliberately detuned (a
# deeply bent stance knee, ~29 deg, which the fitness penalises beyond 15 deg) so the untrained
# policy scores badly and ES has something to find (the knee term costs beyond 8 deg).
CFG = dict(es.PRESETS["quick"], popsize=6, generations=6, duration=1.5, speeds=[0.8, 1.2],
           sigma=2.0, tune=["st_knee", "torso_pd"])


def _detuned(default_params):
    p = dict(default_params)
    p["st_knee"] = np.full_like(p["st_knee"], 0.5)
    return p


@pytest.fixture(scope="module")
def es_run(tmp_path_factory, default_params):
    out = tmp_path_factory.mktemp("es")
    r = es.train_es(out / "full", config=copy.deepcopy(CFG), seed=1, progress=False,
                    base=_detuned(default_params))
    return out, r


def test_es_improves_fitness(es_run):
    _, r = es_run
    rows = r["rows"]
    first, best = float(rows[0]["fitness_mean"]), float(r["fitness_best"])
    assert best > first + 0.25, (first, best)
    assert float(rows[-1]["term_knee"]) > float(rows[0]["term_knee"])
    assert len(rows) == CFG["generations"]
    # each generation's batched rollout is timed on its own (the rest is the ES's overhead)
    walls = [0.0] + [float(x["wall_s"]) for x in rows]
    for x, w0, w1 in zip(rows, walls[:-1], walls[1:], strict=True):
        assert 0.0 < float(x["rollout_s"]) <= w1 - w0 + 2e-3, (x, w0, w1)


def test_es_beats_random_search_at_equal_evaluations(es_run, default_params):
    """The best of as many random candidates (same distribution as ES's first generation) as ES
    evaluated in all its generations scores below ES's best."""
    _, r = es_run
    prob = es.Problem(copy.deepcopy(CFG), _detuned(default_params))
    pop = CFG["popsize"]
    n = pop * CFG["generations"]
    rng = np.random.default_rng(123)
    z = (CFG["sigma"] * rng.standard_normal((1, n, prob.dim))).astype(np.float32)
    # a generation's worth at a time: the batch ES evaluated, so the program es_run compiled
    evaluate = prob.sharded_evaluate(None)
    f = np.concatenate([np.asarray(evaluate(z[:, i:i + pop])[0]) for i in range(0, n, pop)],
                       axis=1)
    assert f.shape == (1, n)
    assert float(r["fitness_best"]) > float(np.max(f)), (r["fitness_best"], float(np.max(f)))


def test_kill_and_resume_is_identical(es_run, default_params, tmp_path):
    """SIGKILL a train-es process mid-run, resume it: the result equals the uninterrupted run."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    out, full = es_run
    part = tmp_path / "part"
    base = _detuned(default_params)
    cfg_file = tmp_path / "cfg.json"
    cfg_file.write_text(json.dumps(dict(copy.deepcopy(CFG), base="quick")))
    base_file = tmp_path / "base.npz"
    from mjx_walk import policy_io

    policy_io.save_policy(base_file, base)
    cmd = [sys.executable, "-m", "mjx_walk.cli", "train-es", "--config", str(cfg_file),
           "--seed", "1", "--out", str(part), "--base", str(base_file)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    while time.time() - t0 < 300:
        if (part / "metrics.csv").exists():
            with open(part / "metrics.csv") as f:
                if len(list(csv.DictReader(f))) >= 2:
                    break
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with open(part / "metrics.csv") as f:
        n_done = len(list(csv.DictReader(f)))
    assert 2 <= n_done < CFG["generations"]
    r = es.train_es(part, config=es.resolve_config(str(cfg_file)), seed=1, progress=False,
                    base=base, resume=True)
    assert r["fitness_best"] == full["fitness_best"]
    for a, b in zip(full["rows"], r["rows"], strict=True):
        assert float(a["fitness_best"]) == float(b["fitness_best"])
        assert float(a["fitness_mean"]) == float(b["fitness_mean"])
    policy_io.load_policy(part / "policy.npz")
    assert (part / "config.json").exists()


def test_resume_rejects_other_config(es_run, default_params):
    out, _ = es_run
    cfg = dict(CFG, popsize=8)
    with pytest.raises(ValueError, match="differ"):
        es.train_es(out / "full", config=cfg, seed=1, progress=False, resume=True)


def test_fitness_terms_and_weights():
    s = {"fell": np.array([False, True]), "fall_time_s": np.array([-1.0, 2.0]),
         "mean_speed": np.array([0.9, 0.0]), "cost_of_transport": np.array([0.5, 9.0]),
         "mean_stance_knee_deg": np.array([10.0, 30.0]), "torque_use": np.array([0.1, 0.2]),
         "cadence_steps_per_s": np.array([2.0, 0.0]), "torque_chatter": np.array([0.1, 0.0])}
    t = F.terms(s, np.array([1.0, 1.0]), duration=4.0)
    np.testing.assert_allclose(t["survival"], [1.0, 0.5])
    np.testing.assert_allclose(t["speed"], [0.9, -1.0])
    np.testing.assert_allclose(t["cot"], [-0.5, -2.0])
    np.testing.assert_allclose(t["knee"], [-0.2, -2.2])
    total, means = F.aggregate(t, {"survival": 2.0, "speed": 1.0})
    np.testing.assert_allclose(total, 2.0 * 0.75 + 1.0 * (-0.05))
    np.testing.assert_allclose(means["torque"], -0.15)


def test_forward_mode_gradient_matches_finite_differences(default_params):
    from mjx_walk.optim import grad

    cfg = dict(CFG, popsize=2, duration=0.3, speeds=[1.0], start=["walking"],
               weights={"speed": 1.0, "torque": 1.0, "cot": 1.0},
               tune=["torso", "st_knee", "vel_gain"])
    prob = es.Problem(cfg, default_params)
    rng = np.random.default_rng(0)
    z = 0.05 * rng.standard_normal(prob.x0.size)
    v = rng.standard_normal(prob.x0.size)
    v /= np.linalg.norm(v)
    f0, dv = grad.directional(prob, z, v)
    eps = 0.02  # the values at z +- eps v from the same compiled program
    fd = (grad.directional(prob, z + eps * v, v)[0]
          - grad.directional(prob, z - eps * v, v)[0]) / (2 * eps)
    assert abs(dv) > 1e-4
    np.testing.assert_allclose(dv, fd, rtol=0.1, atol=2e-3)


def test_regions_tune_their_own_speed_and_combine_exactly(tmp_path, default_params):
    """regions "speed": one CMA-ES per grid speed, each searching only its speed knot's
    parameters; the combined policy scores, at each speed, exactly what that region's ES
    reported (on a grid speed only its own knot acts)."""
    cfg = dict(CFG, popsize=4, generations=2, duration=1.0, speeds=[0.4, 1.2], sigma=1.0,
               regions="speed", tune=["st_knee", "torso", "knee_pd"])
    r = es.train_es(tmp_path / "reg", config=copy.deepcopy(cfg), seed=0, progress=False,
                    base=default_params)
    prob = es.Problem(cfg, default_params)
    assert prob.n_regions == 2 and prob.dim == 3 + 3 + 2
    # region r moves only knot r of each tuned entry
    p = r["params"]
    moved = {k: np.flatnonzero(np.any(np.asarray(p[k]) != default_params[k],
                                      axis=tuple(range(1, np.ndim(p[k])))))
             for k in cfg["tune"]}
    knots = {1, 5}  # 0.4 and 1.2 m/s
    assert set().union(*[set(v.tolist()) for v in moved.values()]) <= knots
    assert any(len(v) for v in moved.values())
    # The combined policy scored at each speed: the problem started from it, every candidate
    # at z = 0 (the policy itself), in the batch the ES ran; region r's block of scenarios is
    # speed r's cells alone.
    again = es.Problem(cfg, p)
    np.testing.assert_array_equal(np.asarray(again.scn.speed, np.float32).reshape(2, -1),
                                  np.float32([[0.4], [1.2]]))
    f, _ = again.sharded_evaluate(None)(np.zeros((2, cfg["popsize"], again.dim), np.float32))
    for v, got in zip((0.4, 1.2), np.asarray(f), strict=True):
        reported = float(r["rows"][-1][f"fitness_best_v{v:g}"])
        np.testing.assert_allclose(got, reported, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("with_base", [True, False])
def test_export_is_exactly_the_runs_best(tmp_path, default_params, with_base, request):
    """`mjx-walk export --run` writes exactly the run's policy.npz, whether the run started from
    --base (the module's run, :func:`es_run`: from the detuned policy) or from the default (the
    shipped policy), whatever --policy says."""
    from mjx_walk import cli, policy_io

    base = _detuned(default_params) if with_base else None
    if with_base:
        run = request.getfixturevalue("es_run")[0] / "full"
    else:
        run = tmp_path / "run"
        # the module run's config (its program: the base policy is an argument, not baked in)
        cfg = dict(CFG, generations=1)
        es.train_es(run, config=copy.deepcopy(cfg), seed=0, progress=False, base=base)
    out = tmp_path / "exported.npz"
    assert cli.main(["export", "--run", str(run), "--out", str(out)]) == 0
    want, _, _ = policy_io.load_policy(run / "policy.npz")
    got, meta, _ = policy_io.load_policy(out)
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)
    start = base if with_base else policy_io.load_policy(policy_io.SHIPPED)[0]
    assert not np.array_equal(got["st_knee"], default_params["st_knee"]) or with_base
    np.testing.assert_array_equal(got["vel_gain"], start["vel_gain"])  # untuned: from the start


def test_midpoint_scenarios_blend_the_region_with_its_neighbours():
    """``midpoints``: every speed's block also holds the speeds halfway to its neighbour knots
    (mirrored at the ends), all slopes x the first N seeds, and the regions stay equal blocks."""
    from mjx_walk.optim import problem

    cfg = es.validate(dict(es.resolve_config("grid_regions"), speeds=[0.2, 1.4, 2.0],
                           slopes_deg=[-10, 0, 10], seeds=4, midpoints=2))
    scn = problem.scenarios_of(cfg)
    v = np.asarray(scn.speed).reshape(3, -1)
    assert v.shape == (3, 3 * 4 + 2 * 3 * 2)
    np.testing.assert_allclose(v[0, 12:], 0.3)
    np.testing.assert_allclose(np.sort(np.unique(v[1, 12:])), [1.3, 1.5])
    np.testing.assert_allclose(v[2, 12:], 1.9)
    assert np.all(v[:, :12] == np.array([0.2, 1.4, 2.0])[:, None])
    assert set(np.asarray(scn.seed).reshape(3, -1)[:, 12:].ravel()) == {0, 1}
    with pytest.raises(ValueError, match="midpoints"):
        es.validate(dict(cfg, regions="none"))


def test_knot_regions_tune_their_own_knot_and_combine_exactly(tmp_path, default_params):
    """regions "knot": one CMA-ES per speed x slope knot, each moving only that knot's numbers
    (posture tables, push-off, speed trim) and scored on the cells it moves; two knots at one
    speed (+10 and -10 deg: cells +10, +5 and -10, -5) combine exactly, so the combined policy
    scores in each region what that region's ES reported."""
    from mjx_walk import params as P

    cfg = dict(es.resolve_config("latency_knots"), popsize=4, generations=2, duration=0.6,
               seeds=1, sigma=2.0, knots=[[0.4, 10], [0.4, -10]])
    r = es.train_es(tmp_path / "knots", config=copy.deepcopy(cfg), seed=0, progress=False,
                    base=default_params)
    p = r["params"]
    for k in P.TUNABLE:
        moved = ~np.isclose(np.asarray(p[k]), default_params[k], rtol=1e-6)
        assert not (moved & ~(P.knot_mask(k, 1, 0) | P.knot_mask(k, 1, 2))).any(), k
    assert any(not np.allclose(p[k][1, j], default_params[k][1, j]) for k in ("torso", "st_knee")
               for j in (0, 2))
    again = es.Problem(cfg, p)
    f, _ = again.sharded_evaluate(None)(np.zeros((2, cfg["popsize"], again.dim), np.float32))
    for lab, got in zip(("k0.4_+10", "k0.4_-10"), np.asarray(f)[:, 0], strict=True):
        # float32 sums over batches of another shape: equal to 1e-4 (a knot acting on the other
        # region's cells would move that region's fitness by far more)
        np.testing.assert_allclose(got, float(r["rows"][-1][f"fitness_best_{lab}"]), rtol=1e-4)


def test_knot_scenarios_cover_each_knots_cells_with_their_own_draws():
    """Each knot region's block: the cells the knot moves (an end knot's own cell twice) x
    seeds, every run its own start seed (from first_seed) and its own draw of all four; knots
    off the table or sharing a cell are refused."""
    from mjx_walk.optim import problem

    cfg = es.validate(dict(es.resolve_config("latency_knots"), seeds=5,
                           knots=[[1.0, 10], [1.0, -10], [0.2, 0]]))
    scn = problem.scenarios_of(cfg)
    sl = np.rad2deg(np.asarray(scn.slope)).reshape(3, 3, 5)
    np.testing.assert_allclose(sl[:, :, 0], [[10, 5, 10], [-10, -5, -10], [0, -5, 5]])
    assert (np.asarray(scn.speed).reshape(3, 15) == np.array([[1.0], [1.0], [0.2]])).all()
    seeds = np.asarray(scn.seed).reshape(3, 15)
    assert all(len(set(s)) == 15 and s.min() == 1000 for s in seeds)
    fr, ms = np.asarray(scn.friction), np.asarray(scn.mass_scale)
    assert len(np.unique(fr)) == fr.size and 0.5 <= fr.min() and fr.max() <= 1.2
    assert 0.85 <= ms.min() and ms.max() <= 1.15
    assert set(np.asarray(scn.delay_steps)) == {2} and set(np.asarray(scn.obs_noise)) == {0.02}
    other = problem.scenarios_of(dict(cfg, first_seed=2000))
    assert not np.allclose(np.asarray(other.friction), fr)
    for bad in ([[1.0, 10], [1.0, 0]], [[1.1, 10]], [[1.0, 5]], []):
        with pytest.raises(ValueError, match="regions 'knot'"):
            es.validate(dict(cfg, knots=bad))
