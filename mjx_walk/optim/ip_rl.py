"""RL foot placement: PPO (Brax) on the IP step-to-step MDP, checked against exact DP.

The MDP (paper section IV): state (omega_k, v_des), v_des ~ U[0.2, 2.0] m/s fixed per episode;
action (theta_sw in [theta_min, theta_max], push in [0, push_max]); reward ``mjx_walk.ip.step``;
done when the step is not viable. ``IPStepEnv`` is a ``brax.envs.base.Env`` (one env step = one
walking step). The policy's action box [-1, 1]^2 maps onto the whole bounds box; with
``action_center = "nominal"`` (default) action 0 is the nominal steady gait (theta*, p*) of v_des
(a feed-forward of v_des only: the feedback on omega is learned), piecewise affine on each side.
The observation adds the relative deviation of omega from omega*(v_des) to the scaled state.
Training start states mix uniform omega_0 with omega_0 near the gait (incl. near-stall states).

Target gait (``target_gait``): None is the paper's MDP (reward ``ip.reward``, the IP's own
reward-optimal gait ``ip.nominal_gait`` as the nominal). A robot policy's own nominal step instead
(``ip_dp.robot_target``: its ``step_angle`` table at ``slope_deg``, omega* and p* of
``controller.nominal``) makes the learned table a feedback around the gait the robot was tuned
for: reward ``ip.tracking_reward``, actions in ``target_box`` around (theta*, p*) (action 0 is the
target; [-1, 1] spans the box), and the tables written for the controller apply the robot
policy's ``fp_gain`` of the correction (``ip_dp.robot_tables``). Give ``{"policy": PATH}``: the
run resolves it into the policy's tables (``resolve_target``) before writing ``config.json``.

``train_ip`` trains in *segments*: each segment is one ``brax.training.agents.ppo.train`` call that
starts from the previous segment's parameters (restore_params) with its own seed, ends in an orbax
checkpoint under ``out_dir/checkpoints/`` and one row of ``metrics.csv``. Because a segment is a
pure function of (parameters at its start, seed, segment index), a run killed at any moment and
resumed from the latest checkpoint ends with the same result as one never interrupted. (Adam's
moments restart at every segment boundary, in both cases alike.) The learning rate decays
geometrically over segments (``learning_rate`` -> ``learning_rate_final``), a function of the
segment index, so resume stays exact.

Model selection: the reported policy is the segment with the best mean return on a held-out
VALIDATION set of random start states (``validation_start_states``), not on the comparison states.

The fitness of an iteration, and ``rl_return`` / ``dp_return`` of ``report.json``, are mean
discounted returns over ``eval.horizon`` steps in the float64 numpy IP model, from the same fixed
start states: v_des on ``IP_TABLE_VDES`` x omega_0 = (factor x omega*(v_des)). The DP policy is
the greedy policy of ``ip_dp.solve_dp`` on its fine grid, interpolated in omega.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from brax.training import checkpoint as brax_checkpoint
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo
from tqdm.auto import tqdm

from mjx_walk import brax_compat, ip, ip_policy, policy_io
from mjx_walk.model import RobotSpec
from mjx_walk.optim import ip_dp, run_folder

ROBOT = RobotSpec()
IP_LEG = ROBOT.ip_leg_length  # m: the robot's standing CoM height, the IP's leg


def default_config(quick: bool = False) -> dict:
    """The train-ip configuration as plain data (JSON-serialisable dict).

    Args:
      quick: the preset that finishes in a few minutes on a 2-core CPU.
    Returns:
      a fresh dict; keys: ip (g, leg, mass), reward (``ip.RewardParams``), bounds
      (``ip.ActionBounds``), target_gait (None or a robot policy's nominal, see the module
      docstring), tracking (``ip.TrackingReward``), target_box (``ip.TargetBox``), vdes_range,
      omega0_range (training start states, rad/s), gamma,
      episode_length, segments, timesteps_per_segment, ppo (``ppo.train`` kwargs and network
      sizes), dp (``ip_dp.DPGrid``), eval (omega0_factors, horizon).
    """
    cfg = {
        "ip": {"g": ip.G, "leg": IP_LEG, "mass": ROBOT.total_mass},
        "reward": ip.RewardParams()._asdict(),
        "bounds": ip.ActionBounds()._asdict(),
        # None: the paper's MDP around the IP's own gait; {"policy": PATH} (resolved by
        # resolve_target into step_angle, fp_gain, slope_deg, source, blend): a robot policy's
        "target_gait": None,
        "tracking": ip.TrackingReward()._asdict(),
        "target_box": ip_dp.DEFAULT_BOX._asdict(),
        "vdes_range": [0.2, 2.0],
        "omega0_range": [0.0, 2.8],
        # training start states: this fraction of the env slots starts at omega_0 = f omega*(v_des),
        # f ~ U(gait_factor_range) (near the gait, incl. near-stall at low v_des); the rest U(...)
        "start_gait_fraction": 0.7,
        "gait_factor_range": [0.3, 1.7],
        # "nominal": action 0 is the nominal steady gait of v_des (theta*, p*); each half of
        # [-1, 1] maps affinely onto [bound, nominal] / [nominal, bound] (still the full box).
        # "box": action [-1, 1] maps affinely onto the bounds (the original parameterisation).
        "action_center": "nominal",
        "gamma": 0.95,
        # short episodes (truncation is bootstrapped by PPO's GAE, falls are terminal): more of the
        # samples are recovery transients instead of steady walking after convergence
        "episode_length": 25,
        "segments": 20,
        "timesteps_per_segment": 1_000_000,
        "ppo": {
            "num_envs": 256,
            "batch_size": 256,
            "num_minibatches": 8,
            "unroll_length": 10,
            "num_updates_per_batch": 4,
            "learning_rate": 3e-4,
            # per-segment learning rate, geometric from learning_rate (segment 1) to this (last)
            "learning_rate_final": 1e-4,
            "entropy_cost": 1e-3,
            "reward_scaling": 1.0,
            "clipping_epsilon": 0.2,
            "gae_lambda": 0.95,
            "max_grad_norm": 1.0,
            "policy_hidden": [64, 64],
            "value_hidden": [64, 64],
        },
        "dp": ip_dp.DPGrid()._asdict(),
        "eval": {"omega0_factors": [0.5, 0.75, 1.0, 1.25, 1.5], "horizon": 100},
        # model selection ("best segment") on held-out random start states, never on the
        # comparison start states of "eval": v_des ~ U(vdes_range) and omega_0 = f omega*(v_des),
        # f ~ U(factor_range), drawn with their own seed.
        "validation": {"n": 200, "seed": 2024, "factor_range": [0.5, 1.5]},
    }
    if quick:
        cfg["segments"] = 8
        cfg["timesteps_per_segment"] = 300_000
        cfg["ppo"].update(num_envs=256, batch_size=256)
        cfg["dp"] = ip_dp.DPGrid(n_omega=331, n_theta=81, n_push=101)._asdict()
    return cfg


# ----------------------------------------------------------------------------------------------
# The environment


def action_to_ip(action: Any, bounds: ip.ActionBounds, center: Any = None) -> tuple[Any, Any]:
    """Map an action in [-1, 1]^2 (clipped) to (theta_sw (rad), push (N s)); shape (..., 2).

    center None: affine onto the bounds box. center (theta_c, push_c) (broadcastable with
    action[..., 0], inside the bounds): 0 maps to the centre, [-1, 0] affinely onto
    [lower bound, centre] and [0, 1] onto [centre, upper bound], so the whole box stays reachable.
    """
    xp = jnp if isinstance(action, jax.Array) else np
    a = xp.clip(action, -1.0, 1.0)
    if center is None:
        theta = bounds.theta_min + 0.5 * (a[..., 0] + 1.0) * (bounds.theta_max - bounds.theta_min)
        push = 0.5 * (a[..., 1] + 1.0) * bounds.push_max
        return theta, push

    def half(x: Any, c: Any, lo: float, hi: float) -> Any:
        return c + x * xp.where(x < 0.0, c - lo, hi - c)

    theta = half(a[..., 0], center[0], bounds.theta_min, bounds.theta_max)
    push = half(a[..., 1], center[1], 0.0, bounds.push_max)
    return theta, push


def resolve_target(cfg: dict) -> dict:
    """``cfg`` with a ``target_gait`` of ``{"policy": PATH}`` replaced by that policy's data:
    ``step_angle`` (its (NV, NS) table), ``fp_gain`` ((NV,)), ``slope_deg`` (default 0), ``blend``
    (default True) and ``source`` (PATH), so that config.json alone rebuilds the MDP."""
    tg = cfg.get("target_gait")
    if not tg or "policy" not in tg:
        return cfg
    p, _, _ = policy_io.load_policy(tg["policy"])
    resolved = {"source": str(tg["policy"]), "step_angle": p["step_angle"].tolist(),
                "fp_gain": p["fp_gain"].tolist(), "slope_deg": float(tg.get("slope_deg", 0.0)),
                "blend": bool(tg.get("blend", True))}
    return {**cfg, "target_gait": resolved}


def robot_params(cfg: dict) -> dict | None:
    """The robot-policy entries of a resolved ``target_gait`` (``step_angle``, ``fp_gain`` as
    arrays), or None for the paper's MDP."""
    tg = cfg.get("target_gait")
    if not tg:
        return None
    return {"step_angle": np.asarray(tg["step_angle"], float),
            "fp_gain": np.asarray(tg["fp_gain"], float)}


def target_gait(cfg: dict, v_des: np.ndarray) -> ip.Gait:
    """The MDP's nominal gait at the speeds ``v_des`` (m/s, numpy, (n,)): the robot policy's
    (``ip_dp.robot_target``) with a ``target_gait``, else the IP's own (``ip.nominal_gait``)."""
    v = np.atleast_1d(np.asarray(v_des, float))
    robot = robot_params(cfg)
    if robot is None:
        return ip.nominal_gait(v, params=ip.RewardParams(**cfg["reward"]),
                               bounds=ip.ActionBounds(**cfg["bounds"]), **cfg["ip"])
    return ip_dp.robot_target(robot, v, np.deg2rad(cfg["target_gait"]["slope_deg"]),
                              **cfg["ip"])


def reward_params(cfg: dict) -> ip.RewardParams | ip.TrackingReward:
    """The reward constants of the MDP: ``tracking`` with a target gait, else ``reward``."""
    if robot_params(cfg) is None:
        return ip.RewardParams(**cfg["reward"])
    return ip.TrackingReward(**cfg["tracking"])


class NominalGait:
    """The MDP's nominal gait (``target_gait``) tabulated on a fine v_des grid (numpy or jax).

    ``ip.nominal_gait`` is a bisection over a grid of angles: too heavy inside the env step, so it
    is solved once here and interpolated linearly in v_des.
    """

    def __init__(self, cfg: dict, n: int = 181):
        self.v = np.linspace(min(cfg["vdes_range"][0], 0.2), max(cfg["vdes_range"][1], 2.0), n)
        gait = target_gait(cfg, self.v)
        self.omega, self.theta, self.push = gait.omega, gait.theta_sw, gait.push
        self.speed, self.step_time = gait.speed, gait.step_time

    def __call__(self, v_des: Any) -> tuple[Any, Any, Any]:
        """(omega*, theta*, p*) at v_des (rad/s, rad, N s), shape of v_des."""
        xp = jnp if isinstance(v_des, jax.Array) else np
        return tuple(xp.interp(v_des, xp.asarray(self.v), xp.asarray(t))
                     for t in (self.omega, self.theta, self.push))

    def gait(self, v_des: Any) -> ip.Gait:
        """The whole gait at v_des (``ip.Gait``; ``viable`` true), shape of v_des."""
        xp = jnp if isinstance(v_des, jax.Array) else np
        f = [xp.interp(v_des, xp.asarray(self.v), xp.asarray(t))
             for t in (self.omega, self.theta, self.push, self.step_time, self.speed)]
        return ip.Gait(*f, xp.ones_like(f[0], dtype=bool))


def box_to_ip(action: Any, center: Any, box: ip.TargetBox,
              bounds: ip.ActionBounds) -> tuple[Any, Any]:
    """Map an action in [-1, 1]^2 (clipped) onto the box around ``center`` = (theta*, p*):
    theta* + a_0 theta_half_width, p* + a_1 push_half_width, clipped to ``bounds``."""
    xp = jnp if isinstance(action, jax.Array) else np
    a = xp.clip(action, -1.0, 1.0)
    theta = xp.clip(center[0] + a[..., 0] * box.theta_half_width, bounds.theta_min,
                    bounds.theta_max)
    push = xp.clip(center[1] + a[..., 1] * box.push_half_width, 0.0, bounds.push_max)
    return theta, push


def ip_to_action(theta: Any, push: Any, bounds: ip.ActionBounds) -> np.ndarray:
    """Inverse of ``action_to_ip`` (numpy): (theta (rad), push (N s)) -> action (..., 2)."""
    a0 = 2.0 * (np.asarray(theta) - bounds.theta_min) / (bounds.theta_max - bounds.theta_min) - 1
    a1 = 2.0 * np.asarray(push) / bounds.push_max - 1.0
    return np.stack([a0, a1], axis=-1)


def observe(omega: Any, v_des: Any, omega_star: Any = None) -> Any:
    """Policy observation: omega and v_des scaled to about [-1, 1] (numpy or jax), shape (..., 2).

    With ``omega_star`` (the nominal omega*(v_des)) a third feature, the relative deviation
    (omega - omega*) / (omega* + 0.2) clipped to [-3, 3], makes the near-gait region (where the
    policy must be precise, also at low speed where omega* is tiny) well resolved; shape (..., 3).
    """
    xp = jnp if isinstance(omega, jax.Array) or isinstance(v_des, jax.Array) else np
    w, v = xp.asarray(omega), xp.asarray(v_des)
    feats = [w / 1.5 - 1.0, (v - 1.1) / 0.9]
    if omega_star is not None:
        feats.append(xp.clip((w - omega_star) / (omega_star + 0.2), -3.0, 3.0))
    return xp.stack(feats, axis=-1)


class IPStepEnv(Env):
    """The IP foot-placement MDP as a Brax env; one ``step`` is one walking step.

    ``pipeline_state`` is the array (omega_k (rad/s), v_des (m/s)): Brax's AutoResetWrapper
    restores pipeline_state and obs on done, so the physical state must live there, not in info.
    """

    def __init__(self, cfg: dict):
        self._ip = dict(cfg["ip"])
        self._bounds = ip.ActionBounds(**cfg["bounds"])
        self._vdes_range = tuple(cfg["vdes_range"])
        self._omega0_range = tuple(cfg["omega0_range"])
        self._gait_frac = float(cfg.get("start_gait_fraction", 0.0))
        self._gait_factors = tuple(cfg.get("gait_factor_range", (1.0, 1.0)))
        self._nominal_center = cfg.get("action_center", "box") == "nominal"
        self._gait = NominalGait(cfg)
        self._tracking = robot_params(cfg) is not None
        self._reward = reward_params(cfg)
        self._box = ip.TargetBox(**cfg["target_box"])

    def reset(self, rng: jax.Array) -> State:
        """Start state: v_des ~ U(vdes_range); omega_0 = f omega*(v_des), f ~ U(gait_factor_range)
        with probability start_gait_fraction, else omega_0 ~ U(omega0_range)."""
        k1, k2, k3, k4 = jax.random.split(rng, 4)
        v = jax.random.uniform(k1, (), minval=self._vdes_range[0], maxval=self._vdes_range[1])
        w_u = jax.random.uniform(k2, (), minval=self._omega0_range[0],
                                 maxval=self._omega0_range[1])
        f = jax.random.uniform(k3, (), minval=self._gait_factors[0], maxval=self._gait_factors[1])
        w_g = f * self._gait(v)[0]
        w = jnp.where(jax.random.uniform(k4, ()) < self._gait_frac, w_g, w_u)
        zero = jnp.zeros(())
        return State(jnp.stack([w, v]), self.observe(w, v), zero, zero, {}, {})

    def observe(self, w: Any, v: Any) -> Any:
        """Observation of state (omega, v_des) (see module ``observe``)."""
        return observe(w, v, self._gait(v)[0])

    def to_ip(self, action: Any, v: Any) -> tuple[Any, Any]:
        """(theta_sw, push) of an action at commanded speed v (per ``action_center``; with a
        target gait, the ``target_box`` around it)."""
        if self._tracking:
            _, th_c, p_c = self._gait(v)
            return box_to_ip(action, (th_c, p_c), self._box, self._bounds)
        if not self._nominal_center:
            return action_to_ip(action, self._bounds)
        _, th_c, p_c = self._gait(v)
        return action_to_ip(action, self._bounds, (th_c, p_c))

    def step(self, state: State, action: jax.Array) -> State:
        """Apply one step; reward per ``ip.step``; done when not viable."""
        w, v = state.pipeline_state[0], state.pipeline_state[1]
        theta, push = self.to_ip(action, v)
        target = self._gait.gait(v) if self._tracking else None
        out = ip.step(w, theta, push, v, params=self._reward, target=target, **self._ip)
        w_next = out.omega_next
        done = 1.0 - out.viable.astype(jnp.float32)
        return state.replace(
            pipeline_state=jnp.stack([w_next, v]),
            obs=self.observe(w_next, v),
            reward=out.reward.astype(jnp.float32),
            done=done,
        )

    @property
    def observation_size(self) -> int:
        return 3

    @property
    def action_size(self) -> int:
        return 2

    @property
    def backend(self) -> str:
        return "ip"


# ----------------------------------------------------------------------------------------------
# Evaluation


def eval_start_states(cfg: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fixed evaluation start states: (omega_0 (rad/s), v_des (m/s), v_index into the table grid).

    v_des on ``IP_TABLE_VDES`` (so the DP is solved exactly there) times omega_0 = factor x
    omega*(v_des) for each factor of ``cfg['eval']['omega0_factors']``; shapes (n,).
    """
    vgrid = ip_policy.IP_TABLE_VDES
    gait = target_gait(cfg, vgrid)
    f = np.asarray(cfg["eval"]["omega0_factors"], float)
    vi = np.repeat(np.arange(vgrid.size), f.size)
    w0 = (gait.omega[:, None] * f[None, :]).ravel()
    return w0, vgrid[vi], vi


def validation_start_states(cfg: dict) -> tuple[np.ndarray, np.ndarray]:
    """Held-out start states for model selection: (omega_0 (rad/s), v_des (m/s)), shapes (n,).

    v_des ~ U(vdes_range), omega_0 = f omega*(v_des), f ~ U(validation.factor_range), from their
    own seed: disjoint from the comparison states of ``eval_start_states`` (those have v_des on
    ``IP_TABLE_VDES``), which therefore never influence which segment is reported.
    """
    val = cfg["validation"]
    rng = np.random.default_rng(int(val["seed"]))
    v = rng.uniform(*cfg["vdes_range"], size=int(val["n"]))
    f = rng.uniform(*val["factor_range"], size=int(val["n"]))
    return f * target_gait(cfg, v).omega, v


def _rollout(cfg: dict, policy_fn, w0: np.ndarray, v0: np.ndarray) -> np.ndarray:
    """Discounted returns from (w0, v0) under the MDP of ``cfg`` (reward and target gait)."""
    target = target_gait(cfg, v0) if robot_params(cfg) is not None else None
    ret, _ = ip_dp.rollout_return(
        policy_fn, w0, v0, horizon=int(cfg["eval"]["horizon"]), gamma=float(cfg["gamma"]),
        params=reward_params(cfg), target=target, **cfg["ip"],
    )
    return ret


def _val_returns(cfg: dict, policy) -> np.ndarray:
    w0, v0 = validation_start_states(cfg)
    return _rollout(cfg, lambda w, k: policy(w, v0), w0, v0)


def _segment_lr(cfg: dict, k: int) -> float:
    """Learning rate of segment k (0-based): geometric from learning_rate to learning_rate_final."""
    p = cfg["ppo"]
    lr0 = float(p["learning_rate"])
    lr1 = float(p.get("learning_rate_final", lr0))
    n = int(cfg["segments"])
    return lr0 * (lr1 / lr0) ** (k / max(n - 1, 1))


def _ppo_network_factory(cfg: dict):
    return functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=tuple(cfg["ppo"]["policy_hidden"]),
        value_hidden_layer_sizes=tuple(cfg["ppo"]["value_hidden"]),
    )


def make_rl_policy(cfg: dict):
    """Build ``params -> ((omega, v_des) -> (theta_sw, push))`` for PPO parameters (numpy I/O).

    The inner function is jitted once (the network structure comes from the config) and returns
    deterministic actions (the mode of the tanh-normal) as float64 numpy arrays.
    """
    env = IPStepEnv(cfg)
    nets = _ppo_network_factory(cfg)(env.observation_size, env.action_size)
    make_inference = ppo_networks.make_inference_fn(nets)

    @jax.jit
    def act(params, obs):
        action, _ = make_inference(params, deterministic=True)(obs, jax.random.PRNGKey(0))
        return action

    def bind(params):
        def policy(omega, v_des):
            w = np.asarray(omega, float)
            v = np.broadcast_to(np.asarray(v_des, float), w.shape)
            obs = env.observe(w, v).astype(np.float32)
            n_obs = obs.shape[-1]
            a = np.asarray(act(params, jnp.asarray(obs.reshape(-1, n_obs))), float)
            return env.to_ip(a.reshape(w.shape + (2,)), v)

        return policy

    return bind


def _returns(cfg: dict, policy_vi) -> np.ndarray:
    w0, v0, vi = eval_start_states(cfg)
    return _rollout(cfg, lambda w, k: policy_vi(w, v0, vi), w0, v0)


# ----------------------------------------------------------------------------------------------
# Files


def _atomic_npz(path: Path, **arrays: np.ndarray) -> None:
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    policy_io.atomic_write_bytes(path, buf.getvalue())


_METRIC_FIELDS = ["iteration", "env_steps", "wall_s", "fitness_mean", "fitness_best",
                  "fitness_min", "ratio_to_dp", "val_mean", "learning_rate"]


def _write_metrics(path: Path, rows: list[dict]) -> None:
    run_folder.write_metrics_csv(path, rows, _METRIC_FIELDS)


def _read_metrics(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def _checkpoints(root: Path) -> list[Path]:
    if not root.exists():
        return []
    return sorted(p for p in root.iterdir() if p.is_dir() and p.name.isdigit())


def _dp_solution(cfg: dict, out_dir: Path) -> ip_dp.DPSolution:
    """Solve (or load the cached) DP on ``IP_TABLE_VDES``; cached in dp_solution.npz."""
    path = out_dir / "dp_solution.npz"
    if path.exists():
        z = np.load(path, allow_pickle=False)
        return ip_dp.DPSolution(z["vdes"], z["omega"], z["value"], z["theta"], z["push"],
                                float(z["gamma"]), int(z["iterations"]), float(z["residual"]),
                                z["theta_grid"], z["push_grid"])
    vgrid = ip_policy.IP_TABLE_VDES
    target = target_gait(cfg, vgrid) if robot_params(cfg) is not None else None
    sol = ip_dp.solve_dp(
        vgrid, gamma=float(cfg["gamma"]), grid=ip_dp.DPGrid(**cfg["dp"]),
        params=reward_params(cfg), target=target, box=ip.TargetBox(**cfg["target_box"]),
        bounds=ip.ActionBounds(**cfg["bounds"]), **cfg["ip"],
    )
    _atomic_npz(path, **sol._asdict())
    return sol


# ----------------------------------------------------------------------------------------------
# Training


def train_ip(
    out_dir: str | Path,
    *,
    config: dict | None = None,
    seed: int = 0,
    resume: bool = False,
    quick: bool = False,
    progress: bool = True,
) -> dict:
    """Train the PPO foot-placement policy on the IP MDP and compare it with the DP optimum.

    Writes into ``out_dir``: ``config.json`` (first), ``dp_solution.npz``, orbax checkpoints under
    ``checkpoints/<env_steps>/`` (normalizer, policy and value params; one per segment),
    ``metrics.csv`` (one row per segment: iteration, env_steps, wall_s, fitness_mean,
    fitness_best, fitness_min, ratio_to_dp, val_mean, learning_rate; fitness = mean discounted
    return from the evaluation start states, higher is better; fitness_best = fitness of the
    segment with the best validation return val_mean so far), ``ip_tables.npz`` (theta_table,
    push_table: the RL policy as the controller reads it, i.e. with a robot target gait applying
    its ``fp_gain`` of the correction, ``ip_dp.robot_tables``; dp_theta_table, dp_push_table:
    the same for the DP policy; raw_theta_table, raw_push_table, raw_dp_theta_table,
    raw_dp_push_table: the policies themselves (equal to the above without a target);
    vdes_grid, omega_grid; shape (10, 32): one MDP is one slope; with a target gait also
    slope_deg, its slope: ``ip_policy.read_tables`` stacks the runs of the slope knots into a
    policy's slope axis), ``report.json`` and the PNGs of ``mjx_walk.plots_ip``; all written
    atomically.

    Args:
      out_dir: output folder (created).
      config: a ``default_config`` dict (missing keys taken from the preset); None: the preset.
      seed: PPO seed; segment k trains with seed ``seed * 100_003 + k``.
      resume: continue from the latest checkpoint in ``out_dir`` (same config and seed).
      quick: use the quick preset as the base config.
      progress: show a tqdm bar over segments.
    Returns:
      the report dict (also ``report.json``): rl_return (of the policy of the segment with the
      best validation return, rl_val_return; its tables are saved), rl_return_final (last
      segment), dp_return, ratio (rl / dp), dp_value (mean DP V at the start states),
      random_return, analytic_return, env_steps, wall_s, target (``ip`` or the robot policy's
      source), ...
    """
    brax_compat.install()
    cfg = resolve_target(run_folder.merge(default_config(quick), config or {}))
    resume = resume and (Path(out_dir) / "config.json").exists()
    # the run-folder convention of every train-* command: config.json ({config, seed}) first;
    # --resume refuses a folder whose config or seed differ
    out = run_folder.write_config(out_dir, cfg, seed, resume)

    t_start = time.time()
    sol = _dp_solution(cfg, out)
    t_dp = time.time() - t_start
    dp_ret = _returns(cfg, lambda w, v, vi: ip_dp.policy(sol, w, vi))
    dp_return = float(dp_ret.mean())

    ckpt_root = out / "checkpoints"
    ckpts = _checkpoints(ckpt_root) if resume else []
    rows = _read_metrics(out / "metrics.csv")[: len(ckpts)] if resume else []
    params = brax_checkpoint.load(ckpts[-1]) if ckpts else None
    env_steps = int(ckpts[-1].name) if ckpts else 0
    wall0 = rows[-1]["wall_s"] if rows else 0.0
    # the reported policy is the segment with the best VALIDATION return (held-out states)
    best_val = max((r["val_mean"] for r in rows), default=-np.inf)
    best = rows[int(np.argmax([r["val_mean"] for r in rows]))]["fitness_best"] if rows else -np.inf
    best_params = None
    if rows:  # the best segment so far is the checkpoint of its row (same order)
        k_best = int(np.argmax([r["val_mean"] for r in rows]))
        best_params = brax_checkpoint.load(ckpts[k_best])

    env = IPStepEnv(cfg)
    bind = make_rl_policy(cfg)
    pcfg = {k: v for k, v in cfg["ppo"].items()
            if k not in ("policy_hidden", "value_hidden", "learning_rate", "learning_rate_final")}
    n_seg = int(cfg["segments"])
    bar = tqdm(range(len(ckpts), n_seg), total=n_seg, initial=len(ckpts), disable=not progress,
               desc="train-ip", unit="seg")
    t_seg0 = time.time()
    for k in bar:
        _, params, _ = ppo.train(
            environment=env,
            num_timesteps=int(cfg["timesteps_per_segment"]),
            episode_length=int(cfg["episode_length"]),
            discounting=float(cfg["gamma"]),
            network_factory=_ppo_network_factory(cfg),
            seed=int(seed) * 100_003 + k,
            num_evals=2,
            run_evals=False,
            restore_params=params,
            learning_rate=_segment_lr(cfg, k),
            **pcfg,
        )
        params = jax.tree_util.tree_map(np.asarray, params)
        ppo_steps = _ppo_env_steps(cfg)
        env_steps += ppo_steps
        brax_checkpoint.save(ckpt_root, env_steps, params, _ckpt_config(cfg, env))
        ret = _returns(cfg, lambda w, v, vi, _p=params: bind(_p)(w, v))
        val = float(_val_returns(cfg, bind(params)).mean())
        if val > best_val:  # selection by validation only; "best" logs its comparison return
            best_val, best, best_params = val, float(ret.mean()), params
        rows.append({
            "iteration": k + 1, "env_steps": env_steps,
            "wall_s": round(wall0 + time.time() - t_seg0, 3),
            "fitness_mean": float(ret.mean()), "fitness_best": best,
            "fitness_min": float(ret.min()), "ratio_to_dp": float(ret.mean()) / dp_return,
            "val_mean": val, "learning_rate": _segment_lr(cfg, k),
        })
        _write_metrics(out / "metrics.csv", rows)
        bar.set_postfix(ret=f"{ret.mean():.3f}", dp=f"{dp_return:.3f}")
    bar.close()

    if params is None:
        raise RuntimeError("no PPO parameters: segments must be >= 1")
    final_ret = _returns(cfg, lambda w, v, vi, _p=params: bind(_p)(w, v))
    rl = bind(best_params)
    rl_ret = _returns(cfg, lambda w, v, vi: rl(w, v))
    w0, v0, vi = eval_start_states(cfg)
    rng = np.random.default_rng(seed)
    bounds = ip.ActionBounds(**cfg["bounds"])
    rand_ret = _returns(cfg, lambda w, v, vi: action_to_ip(rng.uniform(-1, 1, w.shape + (2,)),
                                                              bounds))
    robot = robot_params(cfg)
    an_gait = None if robot is None else target_gait(cfg, ip_policy.IP_TABLE_VDES)
    an_th, an_pu = ip_policy.analytic_tables(params=ip.RewardParams(**cfg["reward"]),
                                             bounds=bounds, gait=an_gait, **cfg["ip"])
    an_ret = _returns(cfg, lambda w, v, vi: ip_policy.evaluate(an_th, an_pu, w, v))

    dp_fn = ip_dp.table_policy(sol)
    tables = {}
    blend = robot is not None and cfg["target_gait"].get("blend", True)
    for name, fn in (("", rl), ("dp_", dp_fn)):
        th_raw, pu_raw = ip_policy.tabulate(fn)
        th_c, pu_c = (ip_dp.robot_tables(fn, robot,
                                         slope=np.deg2rad(cfg["target_gait"]["slope_deg"]),
                                         **cfg["ip"])
                      if blend else (th_raw, pu_raw))
        tables.update({f"raw_{name}theta_table": th_raw, f"raw_{name}push_table": pu_raw,
                       f"{name}theta_table": th_c, f"{name}push_table": pu_c})
    th_r, pu_r = tables["raw_theta_table"], tables["raw_push_table"]
    tab_ret = _returns(cfg, lambda w, v, vi: ip_policy.evaluate(th_r, pu_r, w, v))
    if robot is not None:
        tables["slope_deg"] = np.float64(cfg["target_gait"]["slope_deg"])
    _atomic_npz(out / "ip_tables.npz", **tables, vdes_grid=ip_policy.IP_TABLE_VDES,
                omega_grid=ip_policy.IP_TABLE_OMEGA)

    rl_return = float(rl_ret.mean())
    report = {
        "rl_return": rl_return,
        "dp_return": dp_return,
        "ratio": rl_return / dp_return,
        "rl_return_final": float(final_ret.mean()),
        "rl_val_return": float(best_val),
        "rl_table_return": float(tab_ret.mean()),
        "dp_value": float(np.mean([np.interp(w, sol.omega, sol.value[i])
                                   for w, i in zip(w0, vi, strict=True)])),
        "random_return": float(rand_ret.mean()),
        "analytic_return": float(an_ret.mean()),
        "rl_falls": int(np.sum(rl_ret < 0.5 * dp_ret)),
        "n_start_states": int(w0.size),
        "gamma": float(cfg["gamma"]),
        "horizon": int(cfg["eval"]["horizon"]),
        "env_steps": env_steps,
        "dp_solve_s": round(t_dp, 2),
        "wall_s": round(wall0 + time.time() - t_seg0, 2),
        "dp_iterations": int(sol.iterations),
        "dp_residual": float(sol.residual),
        "target": "ip" if robot is None else cfg["target_gait"]["source"],
    }
    policy_io.atomic_write_text(out / "report.json", json.dumps(report, indent=2))

    from mjx_walk import plots_ip  # matplotlib only when plotting

    plots_ip.write_all(out, sol_omega=sol.omega, sol_vdes=sol.vdes, sol_value=sol.value,
                       rl_policy=rl, dp_policy=dp_fn, cfg=cfg)
    return report


def _ppo_env_steps(cfg: dict) -> int:
    """Env steps one ``ppo.train`` call really takes (it rounds up to whole training steps)."""
    p = cfg["ppo"]
    per = p["batch_size"] * p["unroll_length"] * p["num_minibatches"]
    return int(np.ceil(cfg["timesteps_per_segment"] / per)) * per


def _ckpt_config(cfg: dict, env: IPStepEnv):
    return brax_checkpoint.network_config(
        observation_size=env.observation_size, action_size=env.action_size,
        normalize_observations=False, network_factory=_ppo_network_factory(cfg))


