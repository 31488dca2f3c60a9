"""How far the stance ankle is from the controller's stance-foot point ``foot_x`` (latched at
touchdown) between touchdown and mid-stance, with the stance foot on the floor, from the third
step on: ``ankle_shift.py POLICY nom|var`` (var: mass x0.95, friction 0.6, 8 ms, noise 0.02),
walking start, 6 s, 15 cells. Plain MuJoCo."""

import sys

import numpy as np

from mjx_walk import cpu, policy_io, scenario


class Logged(cpu.Descriptive):
    """The descriptive controller, recording ankle x - foot_x while it acts."""

    def act(self, mc, cs, d, scn, dt, **kw):
        obs, ctrl, cs2, info = super().act(mc, cs, d, scn, dt, **kw)
        st = int(cs2.stance)
        if (bool(obs.contact[st]) and not bool(cs2.mid_done) and not bool(info.touchdown)
                and int(cs2.steps) >= 2):
            self.shift.append(float(obs.ankle[st, 0] - cs2.foot_x))
        return obs, ctrl, cs2, info


def main() -> None:
    p = policy_io.load_policy(sys.argv[1])[0]
    kw = (dict(mass_scale=0.95, friction=0.6, delay_ms=8, obs_noise=0.02)
          if sys.argv[2] == "var" else {})
    r = cpu.Runner()
    for v in (0.2, 0.6, 1.0, 1.4, 2.0):
        for s in (-10, 0, 10):
            a = Logged(p)
            a.shift = []
            out, _, _ = r.run(a, scenario.make(v, s, None, "walking", 0, **kw), 6.0)
            sh = np.array(a.shift)
            print(v, s, out["fell"], f"shift min {sh.min():.3f} max {sh.max():.3f} "
                  f"p95 {np.percentile(np.abs(sh), 95):.3f}")


if __name__ == "__main__":
    main()
