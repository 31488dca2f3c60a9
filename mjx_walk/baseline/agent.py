"""The prescriptive baseline as a CPU agent: LIPM foot-placement MPC + task-space QP.

Same interface as :class:`mjx_walk.cpu.Descriptive`::

    agent = LipmAgent(mj_model)
    state, acc = agent.start(mc, d, scn, duration)
    obs, ctrl, state, info = agent.act(mc, state, d, scn, dt)

Gait: a short double-support phase lowers the CoM to the LIPM height, then single-support
steps of fixed duration T alternate (no double support, as the paper assumes). Every control
step the MPC (:func:`mjx_walk.baseline.lipm.plan_footholds`) re-plans the footholds from the
measured CoM state in the gravity frame (``scn.slope``), and the TSC
(:func:`mjx_walk.baseline.tsc.solve`) tracks: CoM along gravity's horizontal on the LIPM
trajectory of the current step, CoM height ``z_c`` above the ground line, torso upright with
respect to gravity, and the swing foot on a smooth path to the MPC foothold (flat, 5 cm clearance).
A step ends when the swing foot touches the floor after half the step time (or by force at
``T + late``). CPU only: the agent calls ``mujoco.mj_forward`` and Jacobian functions on ``d``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import mujoco
import numpy as np

from mjx_walk import descriptors as desc
from mjx_walk import metrics
from mjx_walk import model as robot
from mjx_walk.baseline import lipm, tsc
from mjx_walk.controller import Info


@dataclasses.dataclass(frozen=True)
class LipmConfig:
    """Baseline settings (SI units: m, s, rad; gains in 1/s^2 and 1/s)."""

    # m: LIPM CoM height z_c (straight-leg stand ~ 0.878). At 0.80 the knees bent so far (~50
    # deg) that the stance ankle reached its dorsiflexion stop, a force the QP does not model.
    com_height: float = 0.86
    # m per rad of downhill slope taken off z_c: downhill the stance leg must absorb the descent,
    # and at 0.86 m its knee ran out of travel at -10 deg (the descriptive policy's posture is a
    # table over slope knots for the same reason).
    com_height_downhill: float = 0.23
    # Tuned on the CPU runner by experiments/tune_baseline.py (the MPCConfig / TSCConfig class
    # defaults stay the paper-form values the unit tests use).
    mpc: lipm.MPCConfig = lipm.MPCConfig(step_time=0.35, r_step=1.92, q_pos=0.075, step_max=0.62)
    qp: tsc.TSCConfig = tsc.TSCConfig(cop_margin=0.0092, limit_margin=0.047)
    settle_time: float = 0.5  # s: initial double support that lowers the CoM (rest start)
    walk_settle_time: float = 0.05  # s: the same from a walking start (the CoM keeps moving)
    first_step_time: float = 0.285  # s: first step from a walking start (feet side by side)
    settle_shift: float = 0.03  # m: CoM moved forward during the settle phase
    early: float = 0.032  # s: touchdown accepted from T - early on (foot within 4 mm of floor)
    late: float = 0.12  # s: a step is forced to end at T + late without touchdown
    freeze: float = 0.06  # s: the foothold target is frozen this long before T
    swing_height: float = 0.063  # m: swing-foot clearance
    lift: float = 0.08  # fraction of T spent lifting the swing foot
    descend: float = 0.298  # fraction of T spent lowering it
    settle: float = 0.05  # fraction of T before the end by which the foot is over its target
    swing_down: float = 0.0  # m: the swing target ends this far below the floor at T
    land_speed: float = 0.088  # m/s: the swing target keeps descending after T (late touchdown)
    # The descent ends at T with the foot still moving down at land_speed (a cubic that starts
    # at rest), not easing in: an eased-in foot hovers within the contact threshold for ~30 ms,
    # so touchdowns came early and the MPC, which plans for a touchdown at T, misjudged every
    # step (1 cm of CoM travel ~ 0.08 m/s of speed).
    land_moving: bool = True
    kp_com_x: float = 7.17
    kd_com_x: float = 0.0
    kp_com_z: float = 186.7
    kd_com_z: float = 11.7
    kp_pitch: float = 71.9
    kd_pitch: float = 18.0
    kp_swing: float = 516.7
    kd_swing: float = 35.0
    kp_posture: float = 20.0
    kd_posture: float = 9.0
    w_com: float = 10.0
    w_pitch: float = 1.851
    w_swing: float = 0.5  # swing ankle x
    w_swing_z: float = 4.489  # swing ankle height and foot pitch
    w_posture: float = 1e-3
    dist_gain: float = 0.487  # per-step filter gain of the LIPM-error estimate (0 = plain MPC)
    knee_nominal: float = 0.6  # rad: posture-task knee angle (null space only)
    # Step time T(v) = clip(step_time + step_time_slope (v - 0.65), min, max): a fixed T would
    # need 0.45 m steps at 1 m/s; humans shorten T as they speed up.
    step_time_slope: float = -0.15  # s per m/s
    step_time_min: float = 0.30  # s
    step_time_max: float = 0.55  # s
    # Integral speed feedback: the MPC is commanded v_des + v_corr, v_corr += ki (v_des -
    # v_step) per step. The LIPM misses what swing-leg momentum and landing timing do to the
    # CoM, and its foot placement is so sensitive (1 cm ~ 0.08 m/s) that the offset-free
    # estimate alone leaves a steady speed error.
    speed_ki: float = 0.719
    speed_corr_max: float = 0.5  # fraction of v_des that the correction may add or remove
    # The planner's command ramps from the starting speed to v_des at this rate: from rest,
    # a 1 m/s command at once asks the LIPM for footholds the legs cannot reach in one step.
    accel_max: float = 0.5286  # m/s^2


@dataclasses.dataclass
class LipmState:
    """Agent state between control steps (mutable; one environment)."""

    stance: int = 0  # 0 = left stance, 1 = right
    settling: bool = True
    t: float = 0.0  # s since start
    t_step: float = 0.0  # s since the step began
    steps: int = 0
    foot_x: float = 0.0  # m: stance ankle x (ground frame)
    s_start: Any = None  # (2,) gravity-frame CoM state at the step start
    swing_start: Any = None  # (2,) swing ankle (x, z) at the step start
    target_x: float = 0.0  # m: swing ankle foothold (ground frame)
    com0: Any = None  # (2,) gravity-frame CoM (f, u) at t = 0
    footholds: Any = None  # latest MPC plan (gravity frame)
    qp_fail: int = 0
    dist: Any = None  # (2,) offset-free MPC: filtered per-step LIPM prediction error [m, m/s]
    td_state: Any = None  # (2,) gravity-frame CoM state at the last touchdown
    td_foot: float = 0.0  # m: support (gravity frame) during the step that just ended
    mpc: Any = None  # MPCConfig of this episode (its step time follows the commanded speed)
    settle_time: float = 0.5  # s: this episode's settle phase
    step_T: float = 0.45  # s: duration of the current step (the first one may be shorter)
    v0: float = 0.0  # m/s: gravity-frame CoM speed at t = 0
    v_corr: float = 0.0  # m/s: integral speed correction added to the MPC's command


def _smooth(s: float) -> tuple[float, float, float]:
    """Quintic (minimum-jerk) smoothstep on [0, 1]: value, d/ds, d2/ds2 (clamped outside)."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    return (10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4,
            60 * s - 180 * s**2 + 120 * s**3)


class LipmAgent:
    """LIPM foot-placement MPC + task-space QP walker (the paper's prescriptive baseline)."""

    name = "lipm"

    def __init__(self, mj_model: mujoco.MjModel, config: LipmConfig | None = None):
        self.m = mj_model
        self.cfg = config or LipmConfig()
        self.z_c = self.cfg.com_height
        self.w = lipm.omega(self.z_c)
        self.mc = robot.model_consts(mj_model)
        self.torso = self.mc.torso_body_id
        self.dofs = tsc.actuated_dofs(mj_model)

    # --- helpers -----------------------------------------------------------------------------
    def _com(self, d: mujoco.MjData, slope: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                             np.ndarray]:
        """Gravity-frame CoM (f, u) (m), velocity (m/s), the (2, nv) Jacobian of (f, u) and
        its ``Jdot qdot`` (m/s^2)."""
        jac, jdq = tsc.com_jac(self.m, d, self.torso)
        c, s = np.cos(slope), np.sin(slope)
        rot = np.array([[c, -s], [s, c]])
        j = rot @ jac
        pos = rot @ d.subtree_com[self.torso][[0, 2]]
        return pos, j @ d.qvel, j, rot @ jdq

    def step_time(self, v_des: float) -> float:
        """Step time T (s) for a commanded speed ``v_des`` (m/s)."""
        cfg = self.cfg
        t = cfg.mpc.step_time + cfg.step_time_slope * (v_des - 0.65)
        return float(np.clip(t, cfg.step_time_min, cfg.step_time_max))

    def _new_step(self, st: LipmState, d: mujoco.MjData, slope: float, stance: int,
                  v_des: float) -> None:
        cfg = self.cfg
        pos, vel, _, _ = self._com(d, slope)
        s_now = np.array([pos[0], vel[0]])
        if st.td_state is not None:
            if cfg.dist_gain > 0.0:
                pred = lipm.lipm_propagate(st.td_state, st.td_foot, st.t_step, self.w)
                err = (s_now - pred) * (st.mpc.step_time / max(st.t_step, 1e-3))
                st.dist = (1.0 - cfg.dist_gain) * st.dist + cfg.dist_gain * err
            v_step = (s_now[0] - st.td_state[0]) / max(st.t_step, 1e-3)
            lim = cfg.speed_corr_max * abs(v_des)
            st.v_corr = float(np.clip(st.v_corr + cfg.speed_ki * (v_des - v_step), -lim, lim))
        st.td_state = s_now
        st.td_foot = float(d.xpos[self.mc.foot_body_ids[stance], 0] * np.cos(slope))
        st.stance = stance
        st.t_step = 0.0
        st.step_T = st.mpc.step_time
        st.foot_x = float(d.xpos[self.mc.foot_body_ids[stance], 0])
        st.s_start = np.array([pos[0], vel[0]])
        sw = d.xpos[self.mc.foot_body_ids[1 - stance]]
        st.swing_start = np.array([sw[0], sw[2]])
        st.target_x = float(sw[0])

    def _swing_ref(self, st: LipmState, ankle_h: float):
        """Swing-ankle reference ((x, xd, xdd), (z, zd, zdd)) in the ground frame (m, s).

        The foot first lifts (z to ``swing_height`` over ``lift`` of the step), moves forward
        between ``lift / 2`` and ``1 - settle`` of the step, and lowers over the last
        ``descend`` of the step; past T it keeps descending at ``land_speed``.
        """
        cfg = self.cfg
        T = st.step_T
        sph = st.t_step / T
        x0, z0 = st.swing_start

        def seg(a: float, b: float) -> tuple[float, float, float]:
            v, dv, ddv = _smooth((sph - a) / (b - a))
            k = 1.0 / ((b - a) * T)
            return v, dv * k, ddv * k * k

        xa = seg(0.5 * cfg.lift, 1.0 - cfg.settle)
        dx = st.target_x - x0
        up = seg(0.0, cfg.lift)
        down = seg(1.0 - cfg.descend, 1.0)
        drop = cfg.swing_height + cfg.swing_down
        if cfg.land_moving:
            # d(s) = a s^2 + b s^3: d(0) = d'(0) = 0, d(1) = 1, d'(1) = k (ends at land_speed)
            dur = cfg.descend * T
            k = min(cfg.land_speed * dur / max(drop, 1e-6), 2.0)
            a_, b_ = 3.0 - k, k - 2.0
            sd = float(np.clip((sph - (1.0 - cfg.descend)) / cfg.descend, 0.0, 1.0))
            inside = 0.0 < sd < 1.0
            down = (a_ * sd**2 + b_ * sd**3, (2 * a_ * sd + 3 * b_ * sd**2) / dur * inside,
                    (2 * a_ + 6 * b_ * sd) / dur**2 * inside)
        top = ankle_h + cfg.swing_height
        late = max(st.t_step - T, 0.0)
        z = z0 + (top - z0) * up[0] - drop * down[0] - cfg.land_speed * late
        zd = (top - z0) * up[1] - drop * down[1] - cfg.land_speed * (late > 0.0)
        zdd = (top - z0) * up[2] - drop * down[2]
        return (x0 + dx * xa[0], dx * xa[1], dx * xa[2]), (z, zd, zdd)

    # --- agent interface ---------------------------------------------------------------------
    def start(self, mc: robot.ModelConsts, d: mujoco.MjData, scn, duration: float):
        """Initial agent state and metric accumulators (``d`` after forward kinematics)."""
        mujoco.mj_forward(self.m, d)
        slope = float(scn.slope)
        self.z_c = self.cfg.com_height - self.cfg.com_height_downhill * max(-slope, 0.0)
        self.w = lipm.omega(self.z_c)
        pos, vel, _, _ = self._com(d, slope)
        walking = bool(scn.walking)
        st = LipmState(com0=pos, dist=np.zeros(2),
                       mpc=dataclasses.replace(self.cfg.mpc,
                                               step_time=self.step_time(float(scn.speed))),
                       settle_time=self.cfg.walk_settle_time if walking else self.cfg.settle_time,
                       v0=float(vel[0]) if walking else 0.0)
        st.foot_x = float(d.xpos[mc.foot_body_ids[0], 0])
        obs = desc.observe(np, mc, d)
        return st, metrics.init(np, obs.com[0], duration)

    def act(self, mc: robot.ModelConsts, st: LipmState, d: mujoco.MjData, scn, dt: float):
        """One control step: (obs, ctrl (6,) N m, state, Info)."""
        cfg, m = self.cfg, self.m
        slope, v_goal = float(scn.slope), float(scn.speed)
        ramp = st.v0 + cfg.accel_max * max(st.t - st.settle_time, 0.0)
        v_des = min(v_goal, ramp)
        mujoco.mj_forward(m, d)
        obs = desc.observe(np, mc, d)
        touchdown = False
        st.t += dt
        st.t_step += dt
        # --- supervisory state machine ---
        if st.settling and st.t >= st.settle_time:
            st.settling = False
            self._new_step(st, d, slope, 0, v_des)
            if st.v0 > 0.0:  # feet side by side and already moving: a quick first step
                st.step_T = min(cfg.first_step_time, st.step_T)
        elif not st.settling:
            sw = 1 - st.stance
            T = st.step_T
            if (st.t_step >= T - cfg.early and bool(obs.contact[sw])) or st.t_step > T + cfg.late:
                self._new_step(st, d, slope, sw, v_des)
                st.steps += 1
                touchdown = True
        pos, vel, jcom, jcom_dq = self._com(d, slope)
        tasks: list[tsc.Task] = []
        c = np.cos(slope)
        # --- CoM ---
        if st.settling:
            dur = st.settle_time
            a, ad, add = _smooth(st.t / dur)
            shift = 0.0 if st.v0 > 0.0 else cfg.settle_shift
            f_ref = st.com0[0] + st.v0 * st.t + shift * a
            fd_ref, fdd_ref = st.v0 + shift * ad / dur, shift * add / dur**2
            u_goal = self.z_c + np.tan(slope) * f_ref
            u_ref = st.com0[1] + (u_goal - st.com0[1]) * a
            ud_ref = (u_goal - st.com0[1]) * ad / dur
            udd_ref = (u_goal - st.com0[1]) * add / dur**2
            stance_bodies = [0, 1]
        else:
            p0 = st.foot_x * c
            ref = lipm.lipm_propagate(st.s_start, p0, st.t_step, self.w)
            f_ref, fd_ref = ref
            fdd_ref = self.w**2 * (f_ref - p0)
            u_ref = self.z_c + np.tan(slope) * pos[0]
            ud_ref, udd_ref = np.tan(slope) * vel[0], 0.0
            stance_bodies = [st.stance]
        acc_f = fdd_ref + cfg.kp_com_x * (f_ref - pos[0]) + cfg.kd_com_x * (fd_ref - vel[0])
        acc_u = udd_ref + cfg.kp_com_z * (u_ref - pos[1]) + cfg.kd_com_z * (ud_ref - vel[1])
        tasks.append(tsc.Task(jcom, np.array([acc_f, acc_u]) - jcom_dq, cfg.w_com))
        # --- torso pitch: upright with respect to gravity ---
        jp = np.zeros((1, m.nv))
        jp[0, robot.Q_PITCH] = 1.0
        pitch, pitch_vel = d.qpos[robot.Q_PITCH], d.qvel[robot.Q_PITCH]
        acc_p = cfg.kp_pitch * (slope - pitch) - cfg.kd_pitch * pitch_vel
        tasks.append(tsc.Task(jp, np.array([acc_p]), cfg.w_pitch))
        # --- swing foot to the MPC foothold ---
        if not st.settling:
            t_rem = st.step_T - st.t_step
            if t_rem > cfg.freeze:
                p0 = st.foot_x * c
                plan = lipm.plan_footholds(np.array([pos[0], vel[0]]), p0, t_rem,
                                           v_des + st.v_corr, self.w, st.mpc, st.dist)
                st.footholds = plan
                st.target_x = float(plan[0] / c)
            sw = 1 - st.stance
            body = int(mc.foot_body_ids[sw])
            jf, jf_dq = tsc.foot_jac(m, d, body)
            ah = mc.leg_length - mc.thigh_length - mc.shank_length  # ankle height (m)
            (x_ref, xd_ref, xdd_ref), (z_ref, zd_ref, zdd_ref) = self._swing_ref(st, ah)
            vf = jf @ d.qvel
            foot_pitch = (d.qpos[robot.Q_PITCH] - d.qpos[robot.Q_LEG[sw][0]]
                          + d.qpos[robot.Q_LEG[sw][1]] - d.qpos[robot.Q_LEG[sw][2]])
            kp, kd = cfg.kp_swing, cfg.kd_swing
            acc_sw = np.array([
                xdd_ref + kp * (x_ref - d.xpos[body, 0]) + kd * (xd_ref - vf[0]),
                zdd_ref + kp * (z_ref - d.xpos[body, 2]) + kd * (zd_ref - vf[1]),
                kp * (0.0 - foot_pitch) - kd * vf[2],
            ])
            tasks.append(tsc.Task(jf, acc_sw - jf_dq,
                                  np.array([cfg.w_swing, cfg.w_swing_z, cfg.w_swing_z])))
        # --- posture (null space regulariser on the leg joints) ---
        jq = np.zeros((6, m.nv))
        jq[np.arange(6), self.dofs] = 1.0
        q_nom = np.tile([0.0, cfg.knee_nominal, 0.0], 2)
        acc_q = cfg.kp_posture * (q_nom - d.qpos[self.dofs]) - cfg.kd_posture * d.qvel[self.dofs]
        tasks.append(tsc.Task(jq, acc_q, cfg.w_posture))
        bodies = [int(mc.foot_body_ids[i]) for i in stance_bodies]
        geoms = [(int(mc.foot_geom_ids[i, 0]), int(mc.foot_geom_ids[i, 1])) for i in stance_bodies]
        res = tsc.solve(m, d, tasks, bodies, geoms, slope, cfg.qp)
        if not res.ok:
            st.qp_fail += 1
        lim = np.asarray(cfg.qp.torque_limit)
        ctrl = np.clip(res.tau, -lim, lim) if res.ok else np.zeros(m.nu)
        theta = desc.ip_state(np, obs, st.foot_x, slope)[0]
        info = Info(touchdown=np.bool_(touchdown), foothold=np.float64(st.foot_x),
                    theta=theta, flight=~obs.contact.any(),
                    stance_knee=obs.q[st.stance, 1])
        return obs, ctrl, st, info


def run(speed: float = 0.65, slope_deg: float = 0.0, duration: float = 20.0,
        push: tuple[float, float, float] | None = None,
        config: LipmConfig | None = None) -> dict:
    """Convenience: play one scenario with the baseline on the CPU runner; the summary dict."""
    from mjx_walk import cpu, scenario

    runner = cpu.Runner()
    summary, _, _ = runner.run(LipmAgent(runner.m, config), scenario.make(speed, slope_deg, push),
                               duration)
    return summary


__all__ = ["LipmAgent", "LipmConfig", "LipmState", "run"]
