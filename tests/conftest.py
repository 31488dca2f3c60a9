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
