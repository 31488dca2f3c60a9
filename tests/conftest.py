"""Shared fixtures: build models once per session; JAX on CPU, float32 (as on the GPU).

Most of the suite's time is tracing and XLA-compiling MJX programs on the CPU, so the run is set
up around compiles (pyproject.toml runs it on two pytest-xdist workers, ``--dist loadgroup``):

* One persistent JAX compilation cache per checkout (``.pytest_cache/jax_cache``), shared by the
  workers and by the subprocesses the tests start (it is passed in the environment): a program
  compiled once in a run is loaded, not compiled again, wherever the same program is lowered
  later (another test, another process). A fresh clone starts empty (a cold run); a warm cache
  only makes later runs faster (its entries are keyed by the program, the jaxlib and the flags).
* Scheduling (:func:`pytest_collection_modifyitems`): a file's tests run in one worker process,
  in order, so its module fixtures and jitted programs are built once, except the expensive
  tests that share nothing costly with the rest of their file (:data:`SOLO`), which go to
  whichever worker is free; :data:`GROUPS` keeps tests of different files that run the same
  program in one process; the units start longest first (:data:`COST`), so the two workers
  end together.
"""

import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
_CACHE = Path(__file__).resolve().parent.parent / ".pytest_cache" / "jax_cache"
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(_CACHE))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "-1")

import pytest  # noqa: E402

# Expensive tests that share no costly module fixture or program with the rest of their file:
# each is its own scheduling unit.
SOLO = (
    "test_ppo.py::test_quick_ppo_improves_its_eval_return",
    "test_ppo.py::test_env_step_is_pure_and_jits_once_for_mixed_commands",
    "test_ppo.py::test_zero_residual_reproduces_the_es_rollout",
    "test_ppo.py::test_cpu_replay_of_exported_policy_needs_no_jax_and_matches_mjx",
    "test_env.py::test_brax_ppo_trains_through_the_playground_wrapper_with_evals",
    "test_es.py::test_regions_tune_their_own_speed_and_combine_exactly",
    "test_es.py::test_knot_regions_tune_their_own_knot_and_combine_exactly",
    "test_es.py::test_forward_mode_gradient_matches_finite_differences",
    "test_robustness.py::test_latency_policy_walks_the_combined_variation_over_the_grid",
    "test_robustness.py::test_mjx_variations_match_cpu",
    "test_robustness.py::test_terrain_mjx_grid_records_it",
    "test_robustness.py::test_terrain_mjx_replay_matches_cpu",
    "test_robustness.py::test_es_fitness_sees_each_scenarios_ground",
    "test_physics.py::test_mjx_matches_mj_step_pd_stance",
    "test_grid_policy.py::test_shipped_policy_60s_same_in_mjx_and_plain_mujoco",
    "test_sharding.py::test_sharded_population_matches_single_device",
    "test_bench_peers.py::test_brax_walker2d_counts_frame_skip",
    "test_baseline.py::test_compare_script_subgrid_writes_every_key",
)
# Tests of different files that run one program (one process traces and compiles it once).
GROUPS = {
    "replay_10s": (  # rollout.replay of 10 s
        "test_controller.py::test_mjx_and_cpu_replays_agree",
        "test_robustness.py::test_back_step_catches_a_backward_push",
        "test_robustness.py::test_back_step_catches_a_standing_start_nudged_backward",
    ),
}
# Rough cost (s on the 2-core CPU, cold cache; measured 2026-12-25) of a test or a whole file,
# to start the units longest first (:func:`_cost`).
COST = {
    "test_ppo.py::test_quick_ppo_improves_its_eval_return": 190,
    "test_es.py::test_es_improves_fitness": 50,  # the es_run fixture
    "test_es.py::test_kill_and_resume_is_identical": 70,
    "test_es.py::test_es_beats_random_search_at_equal_evaluations": 20,
    "test_tune.py::test_quick_tune_beats_its_start_on_its_own_validation": 70,
    "test_env.py::test_brax_ppo_trains_through_the_playground_wrapper_with_evals": 110,
    "test_env.py::test_playground_default_auto_reset_starts_every_episode_clean": 45,
    "test_env.py::test_randomization_fn_sets_per_env_model_fields_that_act": 40,
    "test_es.py::test_regions_tune_their_own_speed_and_combine_exactly": 45,
    "test_es.py::test_knot_regions_tune_their_own_knot_and_combine_exactly": 50,
    "test_es.py::test_forward_mode_gradient_matches_finite_differences": 40,
    "test_sharding.py::test_sharded_population_matches_single_device": 90,
    "test_ip_rl.py": 90,
    "test_robustness.py::test_latency_policy_walks_the_combined_variation_over_the_grid": 80,
    "test_robustness.py::test_mjx_variations_match_cpu": 45,
    "test_robustness.py::test_terrain_mjx_grid_records_it": 40,
    "test_robustness.py::test_terrain_mjx_replay_matches_cpu": 40,
    "test_robustness.py::test_es_fitness_sees_each_scenarios_ground": 50,
    "test_physics.py::test_seeds_differ_and_equal_seeds_agree": 45,
    "test_physics.py::test_mjx_matches_mj_step_pd_stance": 20,
    "test_ppo.py::test_env_step_is_pure_and_jits_once_for_mixed_commands": 55,
    "test_ppo.py::test_zero_residual_reproduces_the_es_rollout": 50,
    "test_ppo.py::test_cpu_replay_of_exported_policy_needs_no_jax_and_matches_mjx": 35,
    "test_controller.py": 40,
    "test_grid_policy.py::test_shipped_policy_60s_same_in_mjx_and_plain_mujoco": 40,
    "test_bench_peers.py::test_brax_walker2d_counts_frame_skip": 30,
    "test_baseline.py": 40,
    "test_controller.py::test_mjx_and_cpu_replays_agree": 30,
}


def _key(item) -> str:
    """``file.py::name[params]`` of a test item (its node id without the folder)."""
    return item.nodeid.rsplit("/", 1)[-1]


def _cost(group: str, tests: list) -> float:
    """A unit's rough cost: its tests' (:data:`COST`, 1 s if not named), or its file's figure."""
    total = 0.0
    for item in tests:
        key = _key(item)
        total += COST.get(key, COST.get(key.split("[", 1)[0], 1.0))
    return max(total, COST.get(group.rsplit("/", 1)[-1], 0.0))


def pytest_collection_modifyitems(config, items):
    """Scheduling units for ``--dist loadgroup`` (module docstring), longest first."""
    if not items:
        return
    solo = set(SOLO)
    grouped = {t: g for g, tests in GROUPS.items() for t in tests}
    units: dict[str, list] = {}
    for item in items:
        key = _key(item)
        base = key.split("[", 1)[0]
        group = grouped.get(key, grouped.get(base))
        if group is None:
            group = key if (key in solo or base in solo) else item.nodeid.split("::", 1)[0]
        units.setdefault(group, []).append(item)
        item.add_marker(pytest.mark.xdist_group(group))
    order = sorted(units, key=lambda g: -_cost(g, units[g]))
    items[:] = [i for g in order for i in units[g]]


@pytest.fixture(scope="session")
def default_params():
    from mjx_walk import params

    return params.default_params()


@pytest.fixture(scope="session")
def runner():
    from mjx_walk import cpu

    return cpu.Runner()


@pytest.fixture(scope="session")
def sim():
    from mjx_walk import rollout

    return rollout.Sim()


@pytest.fixture
def slope_table_files(tmp_path):
    """``make(seed)``: three train-ip style ``ip_tables.npz`` files in ``tmp_path``, one per slope
    knot (random (v_des, omega) tables, their ``slope_deg`` recorded), in knot order."""
    import numpy as np

    from mjx_walk import params as P

    def make(seed: int) -> list:
        rng = np.random.default_rng(seed)
        files = []
        for s in P.SLOPE_KNOTS_DEG:
            f = tmp_path / f"ip{s:+g}.npz"
            np.savez(f, theta_table=rng.uniform(0.1, 0.5, P.IP_TABLE_SHAPE_V2),
                     push_table=rng.uniform(0, 30, P.IP_TABLE_SHAPE_V2), slope_deg=np.float64(s))
            files.append(f)
        return files

    return make
