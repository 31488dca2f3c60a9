"""experiments/assemble_rows.py: a policy assembled a speed row at a time from graded variants."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import assemble_rows as A  # noqa: E402

from mjx_walk import params as P  # noqa: E402
from mjx_walk.policy_io import load_policy  # noqa: E402


@pytest.fixture(scope="module")
def base():
    return load_policy("checkpoints/latency_8ms.npz")[0]


def _grid(tmp_path, name, accepted_by_speed):
    runs = [{"speed_cmd": v, "slope_deg": 0.0, "accepted": k < acc}
            for v, acc in accepted_by_speed.items() for k in range(10)]
    f = tmp_path / f"{name}.json"
    f.write_text(json.dumps(runs))
    return str(f)


def test_each_row_from_the_variant_that_accepted_most(tmp_path, base):
    i02, i12, i16 = P.speed_index(0.2), P.speed_index(1.2), P.speed_index(1.6)
    var = {k: np.array(v) for k, v in base.items()}
    var["st_knee"][i02] += 0.01  # a table row
    var["speed_trim"][i12, 0, 0] += 0.1  # a slope_sched row
    var["st_knee"][i16] += 0.02
    # the variant wins at 0.2 m/s, loses at 1.2, ties at 1.6 (the base is kept on a tie)
    cb = A.row_counts([_grid(tmp_path, "b", {0.2: 5, 1.2: 9, 1.6: 7})])
    cv = A.row_counts([_grid(tmp_path, "v", {0.2: 8, 1.2: 6, 1.6: 7})])
    assert cb[i02] == (5, 10) and cv[i12] == (6, 10)
    out, choice = A.assemble(base, [var], [cb, cv])
    assert choice[i02] == 1 and choice[i12] == 0 and choice[i16] == 0
    np.testing.assert_array_equal(out["st_knee"][i02], var["st_knee"][i02])
    np.testing.assert_array_equal(out["speed_trim"][i12], base["speed_trim"][i12])
    np.testing.assert_array_equal(out["st_knee"][i16], base["st_knee"][i16])
    assert not P.check(out)


def test_a_variant_changing_a_non_row_entry_is_refused(base):
    var = {k: np.array(v) for k, v in base.items()}
    var["ip_theta_table"] = var["ip_theta_table"] + 0.01  # not per speed knot: rows interact
    with pytest.raises(SystemExit, match="ip_theta_table"):
        A.assemble(base, [var], [{}, {}])
