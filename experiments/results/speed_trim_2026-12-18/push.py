"""The paper's push (100 N x 0.2 s at 5 s, 0.65 m/s from rest, 12 s: the shipped-policy test
``test_shipped_policy_absorbs_the_papers_push``) with the speed trim of the shipped policy and
with the trim on the level column of every 0.2-1.6 m/s knot (gain 0.2, max 0.4, clip 0.2)."""

from mjx_walk import cpu, policy_io, scenario

if __name__ == "__main__":
    p = policy_io.load_policy("checkpoints/default.npz")[0]
    wide = p["speed_trim"].copy()
    wide[:8, 1, 0] = 0.2
    runner = cpu.Runner()
    for name, trim in (("shipped (j)", p["speed_trim"]), ("0.2-1.6 m/s knots", wide)):
        s, _, _ = runner.run(
            dict(p, speed_trim=trim), scenario.make(0.65, 0.0, (100.0, 0.2, 5.0), "rest"), 12.0
        )
        print(
            name,
            "fell",
            bool(s["fell"]),
            "fall time",
            s.get("fall_time_s"),
            "peak speed",
            round(float(s["peak_speed"]), 3),
            "recovery steps",
            int(s["recovery_steps"]),
        )
