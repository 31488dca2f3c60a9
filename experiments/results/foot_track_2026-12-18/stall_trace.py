"""One run of the descriptive controller, logging its supervisor at every control step:
``stall_trace.py POLICY SPEED SLOPE_DEG FRICTION MASS_SCALE SEED T0 T1`` (walking start, 8 ms
delay, observation noise 0.02; rows from T0 to T1 s): t, stance leg, foot_x, back step,
ankle x of the left and right leg, foot contacts, t_step, touchdown, IP theta."""

import sys

import numpy as np

from mjx_walk import cpu, policy_io, scenario


class Logged(cpu.Descriptive):
    """The descriptive controller, recording its supervisor's state while it acts."""

    def act(self, mc, cs, d, scn, dt, **kw):
        obs, ctrl, c2, info = super().act(mc, cs, d, scn, dt, **kw)
        self.log.append((d.time, int(c2.stance), float(c2.foot_x), bool(c2.back),
                         float(obs.ankle[0, 0]), float(obs.ankle[1, 0]), obs.contact.tolist(),
                         float(c2.t_step), bool(info.touchdown), float(info.theta)))
        return obs, ctrl, c2, info


def main() -> None:
    a = sys.argv[1:]
    v, s, f, m = (float(x) for x in a[1:5])
    seed, t0, t1 = int(a[5]), float(a[6]), float(a[7])
    agent = Logged(policy_io.load_policy(a[0])[0])
    agent.log = []
    scn = scenario.make(v, s, None, "walking", seed, mass_scale=m, friction=f, delay_ms=8,
                        obs_noise=0.02)
    cpu.Runner().run(agent, scn, t1)
    for row in agent.log:
        if row[0] >= t0:
            print(" ".join(str(np.round(x, 3)) if isinstance(x, float) else str(x)
                           for x in row))


if __name__ == "__main__":
    main()
