"""ES evaluation sharded over a device mesh equals one device (4 forced CPU host devices)."""

import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import numpy as np, jax
    from mjx_walk.optim import es
    cfg = dict(es.PRESETS["quick"], popsize=4, duration=0.4, speeds=[1.0], start=["walking"])
    prob = es.Problem(cfg)
    z = 0.3 * np.random.default_rng(0).standard_normal((1, 4, prob.dim)).astype(np.float32)
    assert len(jax.devices()) == 4
    f1, m1 = prob.sharded_evaluate(None)(z)
    sh = es.population_sharding()
    f4, m4 = prob.sharded_evaluate(sh)(jax.device_put(z, sh))
    assert len(f4.sharding.device_set) == 4, f4.sharding
    np.testing.assert_allclose(np.asarray(f4), np.asarray(f1), rtol=1e-5, atol=1e-6)
    for k in m1:
        np.testing.assert_allclose(np.asarray(m4[k]), np.asarray(m1[k]), rtol=1e-5, atol=1e-6)
    # the whole ES loop on the 4-device mesh
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        r = es.train_es(tmp, config=dict(cfg, generations=2), progress=False)
        assert len(r["rows"]) == 2 and np.isfinite(r["fitness_best"])
    print("OK", np.asarray(f1).tolist())
""")


def test_sharded_population_matches_single_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4",
               JAX_PLATFORMS="cpu")
    p = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env,
                       timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "OK" in p.stdout
