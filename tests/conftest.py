"""Shared fixtures: build models once per session; JAX on CPU, float32 (as on the GPU)."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# Reuse compiled programs across jit wrappers and test processes (same HLO -> no recompile).
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", "/tmp/mjx_walk_jax_cache")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")

import pytest  # noqa: E402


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
