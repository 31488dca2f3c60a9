"""In-process swing-leg retraction for experiments: the swing foot's landing target leads the
controller's (CoM-relative) one by ``R * v_fw * h``, h the swing ankle's height over its
flat-foot height (so the lead vanishes at touchdown and the IP's touchdown angle is unchanged),
while the foot is in the air; the knee's extension test keeps the unshifted target."""

import os

import numpy as np

from mjx_walk import controller as C
from mjx_walk import descriptors as desc

R = float(os.environ.get("RETRACT", "0"))
ANKLE_FLAT = 0.06


def swing_leg(xp, p, obs, legs, bal, t_step, v_des, slope):
    h_sw, k_sw, a_sw = legs.sw
    hd_sw, kd_sw, ad_sw = legs.sw_rate
    sw_knee_td = p["sw_knee"]
    v_fw = desc.forward_speed(xp, obs, slope)
    th_eff = bal.theta_sw + p["fp_kv"] * (v_fw - v_des)
    x_target = obs.com[0] + obs.com[1] * xp.tan(th_eff - slope)
    x_cp = obs.com[0] + obs.com_vel[0] * xp.sqrt(xp.maximum(obs.com[1], 0.3) / C.G)
    x_target = xp.where(bal.back, x_cp - C.BACK_MARGIN, x_target)
    sw = 1 - legs_stance[0]
    z_sw = obs.ankle[sw, 1]
    lead = R * xp.maximum(v_fw, 0.0) * xp.clip(z_sw - ANKLE_FLAT, 0.0, 0.15)
    x_lead = xp.where(bal.back, x_target, x_target + lead)
    dz = xp.maximum(obs.hip[1] - 0.06, 0.3)
    l1, l2 = C._SPEC.thigh_length, C._SPEC.shank_length
    half = xp.arctan2(l2 * xp.sin(sw_knee_td), l1 + l2 * xp.cos(sw_knee_td))
    thigh_target = xp.arctan2(x_target - obs.hip[0], dz) + half
    thigh_lead = xp.arctan2(x_lead - obs.hip[0], dz) + half
    thigh_sw = h_sw - obs.pitch
    far = xp.where(bal.back, xp.abs(thigh_sw - thigh_target), thigh_target - thigh_sw)
    short = (far > C.EXTEND_ANGLE) & (t_step < C.MAX_SWING)
    flexed = (t_step < p["flex_time"]) | short
    sw_knee_target = xp.where(flexed, p["sw_flex"], sw_knee_td)
    tau_hip = C._pd(p["swing_hip_pd"], thigh_lead - thigh_sw, hd_sw - obs.pitch_vel)
    tau_hip = xp.where(bal.back, xp.clip(tau_hip, -C.BACK_HIP, C.BACK_HIP), tau_hip)
    tau_knee = C._pd(p["swing_knee_pd"], sw_knee_target - k_sw, kd_sw)
    a_sw_target = obs.pitch - h_sw + k_sw + C.SWING_TOE_UP
    tau_ankle = C._pd(p["ankle_pd"], a_sw_target - a_sw, ad_sw)
    return tau_hip, tau_knee, tau_ankle


legs_stance = [0]
_split = C.split_legs


def split_legs(xp, obs, stance):
    legs_stance[0] = int(np.asarray(stance))
    return _split(xp, obs, stance)


if R:
    C.swing_leg = swing_leg
    C.split_legs = split_legs
