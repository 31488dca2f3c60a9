import io
import json

import numpy as np
import pytest

from mjx_walk import params as P
from mjx_walk import policy_io


def test_round_trip(tmp_path, default_params):
    path = tmp_path / "p.npz"
    policy_io.save_policy(path, default_params, {"optimiser": "test", "seed": 3})
    with np.load(path, allow_pickle=False) as z:
        assert str(z["format"]) == "mjx_walk.policy/1" == policy_io.FORMAT
        assert str(z["controller"]) == "descriptive"
    params, meta, kind = policy_io.load_policy(path)
    assert kind == "descriptive" and meta["seed"] == 3 and "model_hash" in meta
    for k in P.NAMES:
        np.testing.assert_array_equal(params[k], default_params[k])


def test_alias_format_loads(tmp_path, default_params):
    """Files written as ``mjx_walk.policy/2`` (the same container) load unchanged."""
    path = tmp_path / "p2.npz"
    policy_io.save_policy(path, default_params, {"seed": 1})
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    _write(path, dict(arrays, format=np.array("mjx_walk.policy/2")))
    params, meta, _ = policy_io.load_policy(path)
    assert "converted_from" not in meta
    for k in P.NAMES:
        np.testing.assert_array_equal(params[k], default_params[k])


def _write(path, arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())


def test_format_1_file_loads_exactly_on_the_knots(tmp_path):
    """A format-1 policy (polynomial posture policies, scalar gains) still loads; its tables equal
    the polynomials at every speed x slope knot and its gains are the scalars at every speed."""
    rng = np.random.default_rng(0)
    old = {k: rng.uniform(0.1, 0.5, size=sh) for k, sh in P.legacy_shapes().items()}
    path = tmp_path / "v1.npz"
    _write(path, dict(format=np.array("mjx_walk.policy/1"), controller=np.array("descriptive"),
                      meta_json=np.array("{}"), **old))
    params, meta, _ = policy_io.load_policy(path)
    assert meta["converted_from"] == "controller_version 1"
    for i, v in enumerate(P.SPEED_KNOTS):
        for j, s in enumerate(np.deg2rad(P.SLOPE_KNOTS_DEG)):
            phi = P.legacy_features(np, np.float64(v), np.float64(s))
            assert params["torso"][i, j] == pytest.approx(float(phi @ old["torso"]))
            at = P.at_command(np, params, np.float64(v), np.float64(s))
            assert at["step_angle"] == pytest.approx(float(phi @ old["step_angle"]))
    np.testing.assert_array_equal(params["knee_pd"], np.broadcast_to(old["knee_pd"], (P.NV, 2)))
    # a format-1 file with format-2 shapes is refused, naming the entries
    _write(path, dict(format=np.array("mjx_walk.policy/1"), controller=np.array("descriptive"),
                      meta_json=np.array("{}"), **P.default_params()))
    with pytest.raises(policy_io.PolicyError, match="version-1 shapes"):
        policy_io.load_policy(path)


def _good(default_params):
    return dict(format=np.array(policy_io.FORMAT), controller=np.array("descriptive"),
                meta_json=np.array(json.dumps({"controller_version": 2})), **default_params)


@pytest.mark.parametrize("mutate,msg", [
    (lambda a: a.pop("format"), "lacks 'format'"),
    (lambda a: a.update(format=np.array("other/2")), "has format"),
    (lambda a: a.update(controller=np.array("neural9")), "unknown controller"),
    (lambda a: a.update(meta_json=np.array("{not json")), "meta_json is not JSON"),
    (lambda a: a.pop("torso"), "missing parameter 'torso'"),
    (lambda a: a.update(meta_json=np.array('{"model_hash": "0000"}')), "model 0000"),
    (lambda a: a.update(meta_json=np.array('{"controller_version": 7}')), "controller_version 7"),
    (lambda a: a.update(torso=np.zeros(3)), "has shape"),
    (lambda a: a.update(fp_gain=np.full(P.NV, np.nan)), "non-finite"),
    (lambda a: a.update(extra=np.zeros(2)), "unknown parameter 'extra'"),
])
def test_validation_errors(tmp_path, default_params, mutate, msg):
    arrays = _good(default_params)
    mutate(arrays)
    path = tmp_path / "bad.npz"
    _write(path, arrays)
    with pytest.raises(policy_io.PolicyError, match=msg):
        policy_io.load_policy(path)


def test_not_an_npz_and_missing(tmp_path):
    bad = tmp_path / "x.npz"
    bad.write_text("hello")
    with pytest.raises(policy_io.PolicyError, match="not a valid .npz"):
        policy_io.load_policy(bad)
    with pytest.raises(policy_io.PolicyError, match="does not exist"):
        policy_io.load_policy(tmp_path / "nope.npz")


def test_atomic_write_keeps_old_file_on_failure(tmp_path, default_params):
    path = tmp_path / "p.npz"
    policy_io.save_policy(path, default_params)
    before = path.read_bytes()
    with pytest.raises(policy_io.PolicyError):
        policy_io.save_policy(path, dict(default_params, torso=np.full(5, np.inf)))
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["p.npz"]
