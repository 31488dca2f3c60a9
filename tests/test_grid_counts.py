"""experiments/grid_counts.py: the compact record of at-scale grids."""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import grid_counts as G  # noqa: E402


def _run(v, s, seed, accepted, fell=False, friction=1.0):
    return {"speed_cmd": v, "slope_deg": s, "seed": seed, "mass_scale": 1.0,
            "friction": friction, "delay_ms": 8.0, "obs_noise": 0.02, "fell": fell,
            "fall_time_s": 1.0 if fell else None, "mean_speed": 0.5,
            "mean_stance_knee_deg": 5.0, "cadence_steps_per_s": 2.0, "accepted": accepted,
            "backend": "mjx"}


def test_counts_per_cell_keep_every_miss_and_a_rerun_its_own_column(tmp_path):
    runs = [_run(0.2, 10.0, 0, True), _run(0.2, 10.0, 1, False, fell=True, friction=0.6),
            _run(1.0, 0.0, 0, False, friction=0.9), _run(1.0, 0.0, 1, True)]
    grid = tmp_path / "x_draw7.json"
    grid.write_text(json.dumps(runs))
    e = G.entry(grid, Path("checkpoints/latency_8ms.npz"), "t")
    assert (e["draw_seed"], e["seeds"], e["runs"], e["accepted"]) == (7, 2, 4, 2)
    assert e["cells"] == [[0.2, 10.0, 2, 1, 1, 1], [1.0, 0.0, 2, 1, 0, 0]]
    assert [(m["speed_cmd"], m["seed"], m["fell"]) for m in e["misses"]] == [
        (0.2, 1, True), (1.0, 0, False)]
    again = dict(e, accepted=1)
    text = G.summary([e, again])
    assert "draw 7 (2/cell) rerun 1" in text and "| 2 / 4 | 1 / 4 | 3 / 8 (37.5 %) |" in text
    assert "0.2 m/s +10 deg: 2 of 4 (2 falls, 2 low)" in text
