"""In-process traction control for experiments (TRACTION=S0:S1 in m): the stance foot's push-off
torque is scaled by clip(1 - (b - S0) / S1, 0, 1), b how far the stance ankle has slid back
behind its touchdown point (m)."""

import os

from mjx_walk import controller as C

SPEC = os.environ.get("TRACTION", "")
_ph = {}
_sup = C.supervise
_vel = C.velocity


def supervise(xp, p, cs, obs, dt):
    ph = _sup(xp, p, cs, obs, dt)
    _ph["foot_x"], _ph["stance"] = ph.foot_x, int(ph.stance)
    return ph


def velocity(xp, p, obs, legs, bal, v_des, slope, mass):
    s0, s1 = (float(x) for x in SPEC.split(":"))
    back = _ph["foot_x"] - obs.ankle[_ph["stance"], 0]
    f = min(max(1.0 - (back - s0) / s1, 0.0), 1.0)
    push = bal.push * f
    return _vel(xp, p, obs, legs, bal._replace(push=push), v_des, slope, mass)


if SPEC:
    C.supervise = supervise
    C.velocity = velocity
