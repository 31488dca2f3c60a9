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


def test_version_1_files_are_refused_with_one_line(tmp_path, default_params):
    """Version 1 (polynomial policies, no ``controller_version``) is no longer read: refused by
    name, not misread through the schema."""
    path = tmp_path / "v1.npz"
    _write(path, dict(format=np.array("mjx_walk.policy/1"), controller=np.array("descriptive"),
                      meta_json=np.array("{}"), **default_params))
    with pytest.raises(policy_io.PolicyError, match="controller_version 1 "):
        policy_io.load_policy(path)


def test_load_returns_one_policy_object(tmp_path, default_params):
    path = tmp_path / "p.npz"
    policy_io.save_policy(path, default_params, {"note": "x"})
    pol = policy_io.load_policy(path)
    assert pol.controller == "descriptive" and pol.meta["note"] == "x" and pol.network is None
    params, meta, kind = pol  # unpacks as before
    assert params is pol.params and kind == "descriptive"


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
    (lambda a: a.update(meta_json=np.array('{"controller_version": 9}')), "controller_version 9"),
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


def test_version_2_ip_tables_load_with_a_slope_axis(tmp_path, default_params):
    """A version-2 file's (10, 32) foot-placement tables load as (10, 3, 32), the same on every
    slope knot (the schema of ``ip_table`` entries), so the controller reads exactly the old
    table on any slope."""
    rng = np.random.default_rng(1)
    th, pu = rng.uniform(0.1, 0.5, P.IP_TABLE_SHAPE_V2), rng.uniform(0, 30, P.IP_TABLE_SHAPE_V2)
    arrays = dict(_good(default_params), ip_theta_table=th, ip_push_table=pu,
                  ip_mode=np.array(1.0))
    path = tmp_path / "v2.npz"
    _write(path, arrays)
    params, meta, _ = policy_io.load_policy(path)
    assert meta["converted_from"] == "controller_version 2"
    assert params["ip_theta_table"].shape == P.IP_TABLE_SHAPE == (10, 3, 32)
    for j in range(P.NS):
        np.testing.assert_array_equal(params["ip_theta_table"][:, j], th)
        np.testing.assert_array_equal(params["ip_push_table"][:, j], pu)
    for deg in (-12.0, -10.0, -3.7, 0.0, 5.0, 8.3):
        at = P.at_command(np, params, np.float64(0.9), np.float64(np.deg2rad(deg)))
        np.testing.assert_array_equal(at["ip_theta_table"], th)  # bit-exact: same behaviour
        np.testing.assert_array_equal(at["ip_push_table"], pu)
    # re-saved, it is a current-version file and loads unconverted
    policy_io.save_policy(path, params, meta)
    again, meta3, _ = policy_io.load_policy(path)
    assert meta3["controller_version"] == policy_io.CONTROLLER_VERSION == 8
    assert "converted_from" not in meta3
    np.testing.assert_array_equal(again["ip_theta_table"], params["ip_theta_table"])
    shipped, meta_s, _ = policy_io.load_policy(policy_io.SHIPPED)  # written by this version
    assert meta_s["controller_version"] == policy_io.CONTROLLER_VERSION
    assert "converted_from" not in meta_s
    assert shipped["ip_theta_table"].shape == P.IP_TABLE_SHAPE
    # a table of neither shape is refused, named
    _write(path, dict(_good(default_params), ip_theta_table=th[:, :7],
                      meta_json=np.array(json.dumps({"controller_version": 3}))))
    with pytest.raises(policy_io.PolicyError, match="ip_theta_table' has shape"):
        policy_io.load_policy(path)


def test_at_command_blends_ip_tables_over_slope(default_params):
    """Tables that differ by slope are blended with the posture tables' tent weights in slope:
    a knot's slice on the knot, the mean of the 0 and +10 deg slices at +5 deg, held beyond
    the outer knots; the same in numpy and jax."""
    import jax.numpy as jnp

    rng = np.random.default_rng(2)
    th = rng.uniform(0.1, 0.5, P.IP_TABLE_SHAPE)
    pu = rng.uniform(0.0, 30.0, P.IP_TABLE_SHAPE)
    p = dict(default_params, ip_theta_table=th, ip_push_table=pu)

    def at(deg, xp=np):
        a = P.at_command(xp, p, xp.asarray(1.1), xp.asarray(np.deg2rad(deg)))
        return np.asarray(a["ip_theta_table"]), np.asarray(a["ip_push_table"])

    for j, deg in enumerate(P.SLOPE_KNOTS_DEG):
        np.testing.assert_allclose(at(deg)[0], th[:, j], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(at(0.0)[0], th[:, 1])
    np.testing.assert_allclose(at(5.0)[0], 0.5 * (th[:, 1] + th[:, 2]), atol=1e-15)
    np.testing.assert_allclose(at(5.0)[1], 0.5 * (pu[:, 1] + pu[:, 2]), atol=1e-13)
    np.testing.assert_allclose(at(-2.5)[0], 0.25 * th[:, 0] + 0.75 * th[:, 1], atol=1e-15)
    np.testing.assert_allclose(at(-14.0)[0], th[:, 0], atol=1e-15)
    # the slope weights are the posture tables': a table entry built from the same slices agrees
    sa = P.at_command(np, dict(default_params, step_angle=th[:, :, 7]),
                      np.asarray(P.SPEED_KNOTS[3]), np.asarray(np.deg2rad(3.0)))["step_angle"]
    assert sa == pytest.approx(at(3.0)[0][3, 7], abs=1e-12)
    np.testing.assert_allclose(at(5.0, jnp)[0], at(5.0)[0], rtol=1e-6)


def test_read_tables_stacks_runs_per_slope(slope_table_files):
    """``ip_policy.read_tables``: one (10, 32) file goes on every slope; three files, one per
    slope knot, are stacked, and a file whose recorded target slope is not its knot's is
    refused."""
    from mjx_walk import ip_policy

    files = slope_table_files(3)
    th, pu = ip_policy.read_tables(files)
    assert th.shape == pu.shape == P.IP_TABLE_SHAPE
    for j, f in enumerate(files):
        with np.load(f) as z:
            np.testing.assert_array_equal(th[:, j], z["theta_table"])
            np.testing.assert_array_equal(pu[:, j], z["push_table"])
    one, _ = ip_policy.read_tables(files[1:2])
    np.testing.assert_array_equal(one, np.repeat(th[:, 1:2], P.NS, axis=1))
    with pytest.raises(ValueError, match="slope 10 deg at the -10 deg knot"):
        ip_policy.read_tables(files[::-1])
    with pytest.raises(ValueError, match="give 1 file or 3"):
        ip_policy.read_tables(files[:2])


def test_version_3_file_loads_without_the_back_step(tmp_path, default_params):
    """A version-3 file has no ``back_step``: it loads with the back step off (its behaviour
    unchanged), marked converted; a current file keeps its value."""
    arrays = {k: v for k, v in _good(default_params).items() if k != "back_step"}
    path = tmp_path / "v3.npz"
    _write(path, dict(arrays, meta_json=np.array(json.dumps({"controller_version": 3}))))
    params, meta, _ = policy_io.load_policy(path)
    assert params["back_step"] == 0.0 and meta["converted_from"] == "controller_version 3"
    assert default_params["back_step"] == 1.0
    policy_io.save_policy(path, params, {})
    again, meta4, _ = policy_io.load_policy(path)
    assert again["back_step"] == 0.0 and "converted_from" not in meta4
    shipped, _, _ = policy_io.load_policy(policy_io.SHIPPED)
    assert shipped["back_step"] == 1.0


def test_knot_indices_round_and_refuse_off_knot_values():
    """``params.speed_index`` / ``slope_index`` (the experiments' knot lookups): float sums land
    on their knot, a value between knots is refused."""
    assert P.speed_index(0.2 + 0.2) == 1  # 0.4000000000000001
    assert P.speed_index(np.float32(1.4)) == 6
    assert P.slope_index(-10) == 0 and P.slope_index(np.float64(10.0)) == P.NS - 1
    with pytest.raises(ValueError):
        P.speed_index(0.3)
    with pytest.raises(ValueError):
        P.slope_index(5.0)


def test_version_4_push_off_gain_loads_with_a_slope_axis(tmp_path, default_params):
    """A version-4 file's per-speed ``po_gain`` (NV,) loads as (NV, NS), the same on every slope
    knot, with the version-6 latency predictor off (``pred_lead`` 0) and the version-7 speed
    trim off (``speed_trim`` gain 0 on every knot), the version-8 Smith term off
    (``pred_smith`` 0), and the controller reads
    bit for bit the old scheduled gain on any command (numpy and jax); a version-5 gain that
    differs by slope is bilinear: the level column on level ground, the mean of the 0 and
    +10 deg columns at +5 deg, the +10 column beyond +10 deg."""
    import jax.numpy as jnp

    rng = np.random.default_rng(4)
    g4 = rng.uniform(0.0, 8.0, P.NV)
    path = tmp_path / "v4.npz"
    v4 = {k: a for k, a in _good(default_params).items()
          if k not in ("pred_lead", "speed_trim", "pred_smith")}  # no predictor, no trim
    _write(path, dict(v4, po_gain=g4, meta_json=np.array(json.dumps({"controller_version": 4}))))
    params, meta, _ = policy_io.load_policy(path)
    assert meta["converted_from"] == "controller_version 4"
    assert params["po_gain"].shape == (P.NV, P.NS)
    for xp in (np, jnp):
        for v, deg in [(0.2, 0.0), (0.9, -7.3), (1.3, 5.0), (1.3, 7.5), (2.0, 12.0), (1.1, 2.5)]:
            c = (xp.asarray(v), xp.asarray(np.deg2rad(deg)))
            old = P.sched_value(xp, P.speed_weights(xp, c[0]), xp.asarray(g4))
            assert P.at_command(xp, params, *c)["po_gain"] == old  # bit-exact
    g5 = rng.uniform(0.0, 8.0, (P.NV, P.NS))
    p5 = dict(params, po_gain=g5)

    def at(v, deg):
        return float(P.at_command(np, p5, np.float64(v), np.float64(np.deg2rad(deg)))["po_gain"])

    assert at(1.2, 0.0) == g5[5, 1]
    assert at(1.2, 5.0) == pytest.approx(0.5 * (g5[5, 1] + g5[5, 2]), abs=1e-12)
    assert at(1.3, -10.0) == pytest.approx(0.5 * (g5[5, 0] + g5[6, 0]), abs=1e-12)
    assert at(1.2, 14.0) == pytest.approx(g5[5, 2], abs=1e-12)
    assert not params["pred_lead"].any() and params["pred_lead"].shape == (P.NV,)  # off
    assert params["speed_trim"].shape == (P.NV, P.NS, 3)
    assert not params["speed_trim"][..., 0].any()  # trim gain 0: off
    assert not params["pred_smith"].any() and params["pred_smith"].shape == (P.NV,)  # off
    policy_io.save_policy(path, p5, {})
    again, meta5, _ = policy_io.load_policy(path)
    assert "converted_from" not in meta5
    np.testing.assert_array_equal(again["po_gain"], g5)
