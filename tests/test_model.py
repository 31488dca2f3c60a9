import mujoco
import numpy as np

from mjx_walk import model as robot


def test_invariants():
    m = robot.load_model()
    assert m.nq == 9 and m.nv == 9 and m.nu == 6
    assert abs(m.body_mass.sum() - 30.0) < 1e-9
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)]
    assert tuple(names) == robot.JOINTS
    acts = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)]
    assert tuple(acts) == robot.ACTUATORS
    lim = np.abs(m.actuator_ctrlrange).max(axis=1)
    np.testing.assert_allclose(lim, [120, 120, 80, 120, 120, 80])
    assert all(m.jnt_limited[3:])


def test_only_feet_collide_with_floor():
    m = robot.load_model()
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    feet = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in robot.FOOT_GEOMS}
    for g in range(m.ngeom):
        for h in range(g + 1, m.ngeom):
            collide = (m.geom_contype[g] & m.geom_conaffinity[h]) or (
                m.geom_contype[h] & m.geom_conaffinity[g])
            expect = (g == floor and h in feet) or (h == floor and g in feet)
            assert bool(collide) == expect, (g, h)
    assert all(m.geom_condim[list(feet)] == 3)


def test_shipped_xml_is_generated():
    assert robot.MODEL_XML.read_text() == robot.build_mjcf()


def test_standing_height_and_leg_length():
    m = robot.load_model()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    soles = d.geom_xpos[[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
                         for n in robot.FOOT_GEOMS], 2] - robot.RobotSpec().contact_radius
    np.testing.assert_allclose(soles, 0.0, atol=1e-9)
    assert 0.8 < d.subtree_com[1, 2] < 0.95


def test_a_kneeling_robot_is_a_fall():
    """Knees on the floor (shanks horizontal, torso upright above): a fall, by the geometric
    check that any non-foot body touches the ground; standing is not."""
    import mujoco
    import numpy as np

    from mjx_walk import descriptors as D
    from mjx_walk import model as robot

    m = robot.load_model()
    mc = robot.model_consts(m)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    stand = D.observe(np, mc, d)
    assert stand.body_clearance > D.BODY_TOUCH and not D.fallen(np, stand, 0.0, mc)
    # Kneel: thighs vertical, knees bent 90 deg (shanks and feet behind, horizontal), lowered
    # until the shank capsules rest on the floor.
    d.qpos[:] = 0.0
    for _hip, knee, _ankle in robot.Q_LEG:
        d.qpos[knee] = np.pi / 2
    s = robot.RobotSpec()
    d.qpos[robot.Q_Z] = -(s.leg_length - s.thigh_length) + 0.035 - s.ankle_height + 0.001
    mujoco.mj_forward(m, d)
    kneel = D.observe(np, mc, d)
    assert kneel.body_clearance < D.BODY_TOUCH
    assert D.fallen(np, kneel, 0.0, mc)
    # the geometric test alone decides it: hip and head are high, the torso upright
    assert kneel.hip[1] > 0.3 and abs(float(kneel.pitch)) < 0.1
