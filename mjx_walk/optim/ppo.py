"""PPO (Brax) on the full robot: residual MLP policies over the descriptive controller.

The environment is :class:`mjx_walk.env.WalkEnv` (the ES rollout's ``control_step`` in the loop);
the optimiser is ``brax.training.agents.ppo.train`` (through :mod:`mjx_walk.brax_compat`), with
:func:`mjx_walk.env.wrap_for_training` as its ``wrap_env_fn`` (every finished episode draws a new
command and push).

Training runs in *segments*, as :mod:`mjx_walk.optim.ip_rl` does: segment k is one ``ppo.train``
call that starts from the parameters at the end of segment k-1 (``restore_params``) with seed
``seed * 100_003 + k``, and ends in an orbax checkpoint (Brax's ``checkpoint.save``, under
``OUT/checkpoints/<env_steps>/``) and one ``metrics.csv`` row. A segment is a pure function of
(parameters at its start, seed, k), so a run killed at any moment and resumed from its latest
checkpoint ends where an uninterrupted one does. (Adam's moments restart at each segment, in both
cases alike.) Segment 0 starts from a policy whose mean action is exactly 0 (the last layer's
location half is zero): the untrained policy IS the base descriptive policy.

The fitness of a segment is the mean return of the deterministic policy on a fixed evaluation
set of scenarios (``eval``: grid cells, optionally pushed), in the same environment without
auto-reset; iteration 0 is the untrained (base) policy. ``policy.npz`` is the best policy so far
(controller ``descriptive+mlp``: the base policy's arrays plus the MLP's, :mod:`mjx_walk.residual`).
"""

from __future__ import annotations

import copy
import csv
import functools
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mjx_walk import env as walk_env
from mjx_walk import episode, policy_io, residual
from mjx_walk import model as robot
from mjx_walk import params as P
from mjx_walk.optim import run_folder

PRESETS: dict[str, dict] = {
    # The grid of the ES campaign (10 speeds x 5 slopes), pushes, 4 s episodes: a GPU run.
    "grid": {
        "base": "shipped",
        "robot": {},  # RobotSpec field overrides (--robot ROBOT.json)
        "env": {"episode_length": 1000, "action_repeat": 2, "speeds": list(P.SPEED_KNOTS),
                "slopes_deg": [-10.0, -5.0, 0.0, 5.0, 10.0], "push_prob": 0.5,
                "push_force": [20.0, 80.0], "init_noise": 0.01},
        "segments": 20,
        "timesteps_per_segment": 5_000_000,
        "ppo": {"num_envs": 2048, "batch_size": 1024, "num_minibatches": 16, "unroll_length": 20,
                "num_updates_per_batch": 4, "learning_rate": 3e-4, "entropy_cost": 1e-3,
                "discounting": 0.99, "reward_scaling": 1.0, "clipping_epsilon": 0.2,
                "gae_lambda": 0.95, "max_grad_norm": 1.0, "normalize_observations": True,
                "policy_hidden": [64, 64], "value_hidden": [64, 64], "init_noise_std": 0.3},
        "eval": {"speeds": list(P.SPEED_KNOTS), "slopes_deg": [-10.0, -5.0, 0.0, 5.0, 10.0],
                 "push_force": [0.0], "push_start": 2.0, "push_duration": 0.2},
    },
    # A few minutes on a 2-core CPU: the weaker hand-set policy where it walks much too fast
    # (slow commands, 10 deg downhill: 0.72 and 0.83 m/s for 0.4 and 0.6), so learning to brake
    # to the commanded speed shows quickly.
    "quick": {
        "base": "default",
        "robot": {},
        "env": {"episode_length": 600, "action_repeat": 16, "speeds": [0.4, 0.6],
                "slopes_deg": [-10.0], "push_prob": 0.0, "push_force": [20.0, 60.0],
                "init_noise": 0.01},
        "segments": 5,
        "timesteps_per_segment": 65_536,
        "ppo": {"num_envs": 32, "batch_size": 32, "num_minibatches": 4, "unroll_length": 8,
                "num_updates_per_batch": 8, "learning_rate": 1e-3, "entropy_cost": 1e-3,
                "discounting": 0.95, "reward_scaling": 1.0, "clipping_epsilon": 0.2,
                "gae_lambda": 0.95, "max_grad_norm": 1.0, "normalize_observations": True,
                "policy_hidden": [32, 32], "value_hidden": [64, 64], "init_noise_std": 0.5},
        "eval": {"speeds": [0.4, 0.6], "slopes_deg": [-10.0], "push_force": [0.0],
                 "push_start": 2.0, "push_duration": 0.2},
    },
}


def default_config(quick: bool = False) -> dict:
    """A fresh copy of the ``quick`` or ``grid`` preset (JSON-serialisable dict).

    Keys: ``base`` ("shipped": checkpoints/default.npz, "default": ``params.default_params()``,
    or a policy path), ``env`` (overrides of :func:`mjx_walk.env.default_config`: episode_length
    in control steps, action_repeat, speeds m/s, slopes_deg, push_prob, push_force N range,
    init_noise), ``segments``, ``timesteps_per_segment`` (env steps = control periods / action
    repeat... counted as Brax counts them, policy steps x action_repeat), ``ppo`` (``ppo.train``
    keywords, network sizes, ``init_noise_std`` of the untrained policy), ``eval`` (the fixed
    evaluation grid).
    """
    return copy.deepcopy(PRESETS["quick" if quick else "grid"])


def resolve_config(name_or_path: str | None, *, quick: bool = False) -> dict:
    """A config from a preset name, a JSON file (overrides on ``base_preset``, default 'grid';
    nested dicts merge), or None (the quick preset with ``quick``, else 'grid')."""
    if name_or_path is None:
        return validate(default_config(quick))
    if name_or_path in PRESETS:
        return validate(copy.deepcopy(PRESETS[name_or_path]))
    over = json.loads(Path(name_or_path).read_text())
    if not isinstance(over, dict):
        raise ValueError("a config file must hold a JSON object")
    base = copy.deepcopy(PRESETS[over.pop("base_preset", "quick" if quick else "grid")])
    return validate(run_folder.merge(base, over))


def validate(cfg: dict) -> dict:
    """Check a config's keys and numbers; returns it (ValueError says what is wrong)."""
    known = set(PRESETS["grid"])
    unknown = set(cfg) - known
    if unknown:
        raise ValueError(f"unknown config keys {sorted(unknown)}")
    for sec in ("env", "ppo", "eval"):
        bad = set(cfg[sec]) - set(PRESETS["grid"][sec])
        if bad:
            raise ValueError(f"unknown {sec} keys {sorted(bad)}")
    cfg.setdefault("robot", {})
    robot.spec_from_overrides(cfg["robot"])  # ValueError with one line if it is not a robot
    e, p = cfg["env"], cfg["ppo"]
    if int(cfg["segments"]) < 1 or int(cfg["timesteps_per_segment"]) < 1:
        raise ValueError("segments and timesteps_per_segment must be >= 1")
    if int(e["episode_length"]) < 1 or int(e["action_repeat"]) < 1:
        raise ValueError("episode_length and action_repeat must be >= 1")
    for key in ("speeds", "slopes_deg"):
        for sec in (e, cfg["eval"]):
            v = np.asarray(sec[key], float)
            if v.size == 0 or not np.isfinite(v).all():
                raise ValueError(f"{key} must be a non-empty list of finite numbers")
    if min(e["speeds"]) <= 0 or min(cfg["eval"]["speeds"]) <= 0:
        raise ValueError("speeds must be > 0 m/s")
    if (p["batch_size"] * p["num_minibatches"]) % p["num_envs"]:
        raise ValueError("ppo.batch_size * ppo.num_minibatches must be a multiple of num_envs")
    return cfg




def spec_of(cfg: dict) -> robot.RobotSpec:
    """The robot of a config (its ``robot`` overrides on the shipped spec)."""
    return robot.spec_from_overrides(cfg.get("robot") or {})


def base_params(cfg: dict) -> dict[str, np.ndarray]:
    """The base descriptive policy of a config (``base``: shipped, default or a path; a path
    must be a policy of the config's robot, the shipped policy is a warm start for any)."""
    b = cfg["base"]
    if b == "shipped":
        return policy_io.load_policy(policy_io.SHIPPED)[0]
    if b == "default":
        return P.default_params()
    return policy_io.load_policy(b, spec_of(cfg))[0]


def env_config(cfg: dict, *, track_metrics: bool = False):
    """The :func:`mjx_walk.env.default_config` of a train-ppo config."""
    c = walk_env.default_config()
    e = cfg["env"]
    with c.unlocked():
        c.episode_length = int(e["episode_length"])
        c.action_repeat = int(e["action_repeat"])
        c.speeds = [float(x) for x in e["speeds"]]
        c.slopes_deg = [float(x) for x in e["slopes_deg"]]
        c.init_noise = float(e["init_noise"])
        c.push.prob = float(e["push_prob"])
        c.push.force = [float(x) for x in e["push_force"]]
        c.track_metrics = track_metrics
    return c


def make_env(cfg: dict, base: dict | None = None, *, track_metrics: bool = False):
    """The training (or, with ``track_metrics``, evaluation) environment of a config."""
    return walk_env.WalkEnv(env_config(cfg, track_metrics=track_metrics),
                            base_params=base if base is not None else base_params(cfg),
                            spec=spec_of(cfg))


def network_factory(cfg: dict):
    """Brax's ``make_ppo_networks`` with the config's sizes (swish, tanh-normal head)."""
    from brax.training.agents.ppo import networks as ppo_networks

    return functools.partial(ppo_networks.make_ppo_networks,
                             policy_hidden_layer_sizes=tuple(cfg["ppo"]["policy_hidden"]),
                             value_hidden_layer_sizes=tuple(cfg["ppo"]["value_hidden"]))


def initial_params(cfg: dict, seed: int) -> tuple:
    """(normaliser, policy, value) parameters of the untrained policy: Brax's initialisation
    with the last layer's location half zeroed (mean action exactly 0: the base policy) and its
    scale bias set so that the exploration std is ``init_noise_std`` (pre-tanh)."""
    from brax.training.acme import running_statistics, specs

    nets = network_factory(cfg)(residual.OBS_SIZE, residual.ACTION_SIZE,
                                preprocess_observations_fn=running_statistics.normalize)
    kp, kv = jax.random.split(jax.random.PRNGKey(seed))
    pol = nets.policy_network.init(kp)
    val = nets.value_network.init(kv)
    layers = pol["params"]
    last = sorted(layers, key=lambda s: int(s.split("_")[-1]))[-1]
    a = residual.ACTION_SIZE
    std = float(cfg["ppo"]["init_noise_std"])
    b_scale = np.log(np.expm1(max(std - 0.001, 1e-3)))  # NormalTanh: softplus(b) + 0.001
    k = np.array(layers[last]["kernel"])
    k[:, :] = 0.0
    b = np.zeros(2 * a, np.float32)
    b[a:] = b_scale
    layers = dict(layers)
    layers[last] = {"kernel": jnp.asarray(k), "bias": jnp.asarray(b)}
    norm = running_statistics.init_state(specs.Array((residual.OBS_SIZE,), jnp.dtype("float32")))
    return norm, {"params": layers}, val


def policy_weights(params: tuple) -> dict:
    """The deterministic policy of Brax PPO parameters as :func:`mjx_walk.residual.mlp_forward`
    takes it: ``{"w": [(kernel, bias), ...], "mean", "std"}`` (numpy float32 arrays)."""
    norm, pol = params[0], params[1]
    layers = pol["params"]
    names = sorted(layers, key=lambda s: int(s.split("_")[-1]))
    w = [(np.asarray(layers[n]["kernel"]), np.asarray(layers[n]["bias"])) for n in names]
    return {"w": w, "mean": np.asarray(norm.mean), "std": np.asarray(norm.std)}


def _ppo_env_steps(cfg: dict) -> int:
    """Env steps one ``ppo.train`` call takes (rounded up to whole training steps)."""
    p = cfg["ppo"]
    per = p["batch_size"] * p["unroll_length"] * p["num_minibatches"] * cfg["env"]["action_repeat"]
    return int(np.ceil(cfg["timesteps_per_segment"] / per)) * per


class Evaluator:
    """The fixed evaluation of a config: the deterministic policy on every (speed, slope, push)
    cell for one episode, jitted once. ``__call__(weights) -> dict`` of numpy per-scenario
    ``return`` plus the replay summaries (fell, mean_speed, mean_stance_knee_deg, CoT, ...)."""

    def __init__(self, cfg: dict, base: dict):
        self.cfg = cfg
        self.env = make_env(cfg, base, track_metrics=True)
        e = cfg["eval"]
        scns = [walk_env.grid_scenarios(e["speeds"], e["slopes_deg"], push_force=f,
                                        push_start=e["push_start"],
                                        push_duration=e["push_duration"])
                for f in e["push_force"]]
        self.scn = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *scns)
        self.q, self.v = walk_env.initial_states(self.env, self.scn)
        n = int(cfg["env"]["episode_length"])
        fn = walk_env.make_eval_fn(self.env, n)
        mc = self.env.sim.mc

        def run(pp, scn, q, v):
            ret, s = fn(pp, scn, q, v)
            summ = jax.vmap(lambda acc, sc: episode.summarize(jnp, acc, sc, mc))(
                s.info["acc"], scn)
            return ret, summ

        self._run = jax.jit(run)

    def __call__(self, weights: dict) -> dict:
        pp = jax.tree_util.tree_map(jnp.asarray, weights)
        ret, summ = self._run(pp, self.scn, self.q, self.v)
        out = {k: np.asarray(v) for k, v in summ.items()}
        out["return"] = np.asarray(ret)
        out["speed_cmd"] = np.asarray(self.scn.speed)
        out["slope"] = np.asarray(self.scn.slope)
        return out


def summary_row(ev: dict) -> dict:
    """Scalar evaluation metrics: mean return, cells walked, speed error, knee, CoT."""
    ok = ~ev["fell"].astype(bool)
    err = np.abs(ev["mean_speed"] - ev["speed_cmd"]) / np.maximum(ev["speed_cmd"], 1e-6)
    pick = (lambda x: float(np.mean(x[ok]))) if ok.any() else (lambda x: float("nan"))
    return {"eval_return": float(ev["return"].mean()), "walked": int(ok.sum()),
            "n_eval": int(ok.size), "speed_error": pick(err),
            "stance_knee_deg": pick(ev["mean_stance_knee_deg"]),
            "cost_of_transport": pick(ev["cost_of_transport"])}


class _Stop(Exception):
    """Raised from Brax's ``policy_params_fn`` to end a ``ppo.train`` call at a segment."""


def train(
    cfg: dict,
    *,
    seed: int = 0,
    base: dict | None = None,
    # --- resuming ---------------------------------------------------------------------------
    start: tuple[int, tuple, int, float] | None = None,
    # --- reporting (Brax style) -------------------------------------------------------------
    progress_fn: Callable[[dict], None] = lambda row: None,
    policy_params_fn: Callable[[int, tuple, dict], None] = lambda k, params, row: None,
    checkpoint_fn: Callable[[int, int, tuple], None] = lambda k, steps, params: None,
    best_so_far: float = -np.inf,
    time_budget_s: float | None = None,
) -> tuple[tuple, dict]:
    """``cfg["segments"]`` segments of PPO in ONE ``brax.training.agents.ppo.train`` call (one
    compile): a segment is one of its evaluation epochs (``timesteps_per_segment`` env steps).
    A resumed run starts a new call from the checkpointed parameters (normaliser, policy,
    value); Brax 0.14's ``ppo.train`` neither returns nor restores its optimiser state, so Adam's
    moments start afresh at a resume (only there).

    Args:
      cfg: a validated config (:func:`default_config`).
      seed: a call starting at segment k trains with seed ``seed * 100_003 + k``; the
        untrained policy is :func:`initial_params` of ``seed``.
      base: base descriptive policy (default :func:`base_params` of the config).
      start: ``(first segment, params at its start, env steps so far, wall s so far)`` to
        resume from.
      progress_fn: one metrics row per segment (and row 0 for the untrained policy):
        ``iteration``, ``fitness_best``, ``fitness_mean`` (= eval return), ``env_steps``,
        ``wall_s``, ``eval_return``, ``walked``, ``speed_error``, ``stance_knee_deg``,
        ``cost_of_transport``, ``train_sps``.
      policy_params_fn: called with (segment, params, row) when the eval return improves.
      checkpoint_fn: called with (segment, env_steps, params) after every segment.
      best_so_far: the best eval return of the run before ``start``.
      time_budget_s: stop after the first segment that ends past this wall time.
    Returns:
      ``(params, metrics)``: the last segment's Brax parameters (normaliser, policy, value) and
      ``{"segments", "env_steps", "fitness_best", "wall_s", "rows"}``.
    """
    from brax.training.agents.ppo import train as ppo

    from mjx_walk import brax_compat

    brax_compat.install()
    base = base if base is not None else base_params(cfg)
    env = make_env(cfg, base)
    evaluate = Evaluator(cfg, base)
    p = cfg["ppo"]
    kw = {k: p[k] for k in ("num_envs", "batch_size", "num_minibatches", "unroll_length",
                            "num_updates_per_batch", "learning_rate", "entropy_cost",
                            "discounting", "reward_scaling", "clipping_epsilon", "gae_lambda",
                            "max_grad_norm", "normalize_observations")}
    t_call = time.perf_counter()
    rows: list[dict] = []
    if start is None:
        first, params, env_steps = 0, initial_params(cfg, seed), 0
        row = {"iteration": 0, "env_steps": 0, "wall_s": 0.0, "train_sps": 0.0}
        row.update(summary_row(evaluate(policy_weights(params))))
        best_so_far = row["eval_return"]
        row.update(fitness_mean=row["eval_return"], fitness_best=best_so_far)
        rows.append(row)
        progress_fn(row)
        policy_params_fn(0, params, row)
        wall0 = 0.0
    else:
        first, params, env_steps, wall0 = start
    n_seg = int(cfg["segments"])
    steps_seg = _ppo_env_steps(cfg)
    if first >= n_seg:
        return params, {"segments": first, "env_steps": env_steps, "fitness_best": best_so_far,
                        "wall_s": time.perf_counter() - t_call, "rows": rows}
    # ONE ppo.train call for the remaining segments (one compile): a segment is one of its
    # evaluation epochs; after each, Brax hands the parameters to policy_params_fn, where the
    # fixed evaluation, the metrics row, the best policy and the checkpoint are written, and
    # where a spent time budget stops the call.
    st = {"k": first, "params": params, "best": best_so_far, "t": time.perf_counter(),
          "calls": 0, "env_steps": env_steps}
    steps0 = env_steps

    def on_params(step, make_policy, pr):
        st["calls"] += 1
        if st["calls"] == 1:  # Brax's call before training: the parameters it was given
            return
        pr = jax.tree_util.tree_map(np.asarray, pr)
        k = st["k"] + 1
        now = time.perf_counter()
        steps = steps0 + int(step)
        row = {"iteration": k, "env_steps": steps,
               "wall_s": round(wall0 + now - t_call, 3),
               "train_sps": round((steps - st["env_steps"]) / max(now - st["t"], 1e-9), 1)}
        row.update(summary_row(evaluate(policy_weights(pr))))
        if row["eval_return"] > st["best"]:
            st["best"] = row["eval_return"]
            policy_params_fn(k, pr, row)
        row.update(fitness_mean=row["eval_return"], fitness_best=st["best"])
        rows.append(row)
        progress_fn(row)
        checkpoint_fn(k, steps, pr)  # last: a resume redoes a segment it lacks
        st.update(k=k, params=pr, env_steps=steps, t=time.perf_counter())
        if (k < n_seg and time_budget_s is not None
                and time.perf_counter() - t_call > time_budget_s):
            raise _Stop

    try:
        ppo.train(
            environment=env,
            num_timesteps=(n_seg - first) * steps_seg,
            episode_length=int(cfg["env"]["episode_length"]),
            action_repeat=int(cfg["env"]["action_repeat"]),
            wrap_env_fn=walk_env.wrap_for_training,
            network_factory=network_factory(cfg),
            seed=int(seed) * 100_003 + first,
            num_evals=n_seg - first + 1,
            run_evals=False,
            policy_params_fn=on_params,
            restore_params=params,
            **kw,
        )
    except _Stop:
        pass
    params, env_steps, best_so_far = st["params"], st["env_steps"], st["best"]
    return params, {"segments": rows[-1]["iteration"] if rows else first, "env_steps": env_steps,
                    "fitness_best": best_so_far, "wall_s": time.perf_counter() - t_call,
                    "rows": rows}


# --- run folder -------------------------------------------------------------------------------

_FIELDS = ["iteration", "fitness_best", "fitness_mean", "env_steps", "wall_s", "eval_return",
           "walked", "n_eval", "speed_error", "stance_knee_deg", "cost_of_transport",
           "train_sps"]


def _checkpoints(root: Path) -> list[Path]:
    if not root.exists():
        return []
    return sorted(p for p in root.iterdir() if p.is_dir() and p.name.isdigit())


def save_mlp_policy(path: str | Path, base: dict, params: tuple, cfg: dict, meta: dict) -> None:
    """Write a ``descriptive+mlp`` policy file atomically: the base policy's arrays and the MLP
    of Brax PPO ``params`` (:func:`mjx_walk.residual.to_arrays`)."""
    w = policy_weights(params)
    arrays = residual.to_arrays(w["w"], "swish", w["mean"], w["std"],
                                list(env_config(cfg).residual_scale))
    policy_io.save_policy(path, base, meta, controller="descriptive+mlp", extra=arrays,
                          spec=spec_of(cfg))


def train_ppo(out: str | Path, *, config: dict | None = None, seed: int = 0,
              resume: bool = False, progress: bool = True,
              time_budget_s: float | None = None) -> dict:
    """:func:`train` with a run folder: ``config.json`` (first), ``base.npz``, Brax/orbax
    checkpoints ``checkpoints/<env_steps>/`` after every segment, ``metrics.csv`` (row 0 = the
    untrained policy), ``policy.npz`` (best eval return so far, atomic), a tqdm bar with ETA.

    Args:
      out: run folder. config: see :func:`default_config`. seed: master seed.
      resume: continue from the latest checkpoint (config.json and seed must match).
      time_budget_s: stop cleanly after the segment that passes this wall time.
    Returns:
      ``{"fitness_best", "fitness_first", "segments", "env_steps", "wall_s", "rows"}``.
    """
    from brax.training import checkpoint as brax_checkpoint

    cfg = validate(copy.deepcopy(config or default_config()))
    out = run_folder.write_config(out, cfg, seed, resume)
    if resume and (out / "base.npz").exists():
        base = policy_io.load_policy(out / "base.npz", spec_of(cfg))[0]
    else:
        base = base_params(cfg)
        policy_io.save_policy(out / "base.npz", base, {"role": "train-ppo base policy"},
                              spec=spec_of(cfg))

    root = out / "checkpoints"
    ckpts = _checkpoints(root) if resume else []
    rows: list[dict] = []
    start = None
    best = -np.inf
    if ckpts:
        with open(out / "metrics.csv") as f:
            rows = [r for r in csv.DictReader(f)][: len(ckpts) + 1]
        raw = brax_checkpoint.load(ckpts[-1])  # [normaliser state, policy, value]
        start = (len(ckpts), (raw[0], raw[1], raw[2]), int(ckpts[-1].name),
                 float(rows[-1]["wall_s"]))
        best = max(float(r["fitness_best"]) for r in rows)
    elif root.exists() and not resume:
        for c in _checkpoints(root):  # a fresh run does not mix with an old one's checkpoints
            import shutil

            shutil.rmtree(c)

    n_seg = int(cfg["segments"])
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_seg, initial=len(ckpts), desc="train-ppo", unit="seg")

    def progress_fn(row):
        rows.append(row)
        run_folder.write_metrics_csv(out / "metrics.csv", rows, _FIELDS)
        if bar is not None:
            if row["iteration"] > 0:
                bar.update(1)
            bar.set_postfix(ret=f"{row['eval_return']:.3f}", best=f"{row['fitness_best']:.3f}",
                            walked=f"{row['walked']}/{row['n_eval']}",
                            sps=f"{row['train_sps']:.0f}")

    def policy_params_fn(k, params, row):
        meta = {"optimiser": "brax ppo (residual over the descriptive controller)", "seed": seed,
                "segment": k, "fitness": row["eval_return"], "base": cfg["base"],
                "grid": {kk: cfg["env"][kk] for kk in ("speeds", "slopes_deg")}}
        save_mlp_policy(out / "policy.npz", base, params, cfg, meta)

    def checkpoint_fn(k, steps, params):  # written aside, then renamed: never half a checkpoint
        import os

        tmp = out / ".checkpoint_partial"
        brax_checkpoint.save(tmp, steps, params, _ckpt_config(cfg))
        root.mkdir(parents=True, exist_ok=True)
        os.replace(tmp / f"{steps:012d}", root / f"{steps:012d}")

    _, res = train(cfg, seed=seed, base=base, start=start, progress_fn=progress_fn,
                   policy_params_fn=policy_params_fn, checkpoint_fn=checkpoint_fn,
                   best_so_far=best, time_budget_s=time_budget_s)
    if bar is not None:
        bar.close()
    first = float(rows[0]["eval_return"]) if rows else float("nan")
    return {"fitness_best": res["fitness_best"], "fitness_first": first,
            "segments": len(rows) - 1, "env_steps": res["env_steps"], "wall_s": res["wall_s"],
            "rows": rows}


def _ckpt_config(cfg: dict):
    from brax.training import checkpoint as brax_checkpoint

    return brax_checkpoint.network_config(
        observation_size=residual.OBS_SIZE, action_size=residual.ACTION_SIZE,
        normalize_observations=bool(cfg["ppo"]["normalize_observations"]),
        network_factory=network_factory(cfg))


def load_run_policy(run: str | Path) -> tuple[dict, Any]:
    """(base params, :class:`mjx_walk.residual.MLP`) of a run's ``policy.npz``."""
    cfg_path = Path(run) / "config.json"  # the run's robot
    spec = spec_of(json.loads(cfg_path.read_text())["config"]) if cfg_path.exists() else None
    params, meta, kind = policy_io.load_policy(Path(run) / "policy.npz", spec)
    return params, residual.MLP(meta["mlp"])


__all__ = ["PRESETS", "default_config", "resolve_config", "train", "train_ppo", "Evaluator",
           "initial_params", "policy_weights", "save_mlp_policy", "make_env", "env_config"]
