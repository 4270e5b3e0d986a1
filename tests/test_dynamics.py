import pickle

import numpy as np
import pytest
from conftest import TRIALS

from contactbench.data.robot import GazFriction, ModelError, RobotModel

POSE1 = np.array([0.062, 0.688, -0.079, -1.621, 0.028, 2.288, 0.847])


@pytest.fixture(scope="module")
def panda():
    return RobotModel.for_robot("panda")


def states(n=5, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield POSE1 + rng.uniform(-0.5, 0.5, 7), rng.uniform(-1.0, 1.0, 7)


def test_mdot_equals_c_plus_ct(panda):
    h = 1e-6
    for q, dq in states():
        dM = (panda.mass_matrix(q + h * dq) - panda.mass_matrix(q - h * dq)) / (2 * h)
        C = panda.coriolis(q, dq)
        assert np.abs(dM - (C + C.T)).max() < 1e-7


def test_coriolis_and_gravity_make_nonlinear_effects(panda):
    for q, dq in states():
        np.testing.assert_allclose(
            panda.coriolis(q, dq) @ dq + panda.gravity(q), panda.nonlinear_effects(q, dq), atol=1e-10
        )


def test_mass_matrix_is_symmetric_positive_definite(panda):
    for q, _ in states():
        M = panda.mass_matrix(q)
        assert np.array_equal(M, M.T) and np.all(np.linalg.eigvalsh(M) > 0)


def test_forward_and_inverse_dynamics_agree(panda):
    for q, dq in states():
        tau = np.linspace(-2, 2, 7)
        ddq = panda.forward_dynamics(q, dq, tau)
        np.testing.assert_allclose(panda.inverse_dynamics(q, dq, ddq), tau, atol=1e-9)


def test_real_static_trials_match_gravity(real_trials, panda):
    """No-contact tau_J of the real trials is g(q) of the model with the hand, within 1 Nm (joints 1-4)."""
    for name in TRIALS:
        rec = real_trials[name]
        free = rec.contact == 0
        g = np.array([panda.gravity(q) for q in rec.q[free][::10]])
        median = np.median(rec.tau_J[free][::10] - g, axis=0)
        assert np.all(np.abs(median[:4]) < 1.0), (name, median)


def test_hand_and_payload_change_gravity(panda):
    bare = RobotModel.for_robot("panda", hand=False)
    loaded = RobotModel.for_robot("panda", payload_kg=1.0)
    g, g_bare, g_loaded = panda.gravity(POSE1), bare.gravity(POSE1), loaded.gravity(POSE1)
    # the 0.76 kg hand and fingers hang ~0.7 m from joint 2's axis at pose 1
    assert 3.0 < abs(g[1] - g_bare[1]) < 8.0 and abs(g_loaded[1] - g[1]) > 5.0
    assert bare.model.inertias[7].mass == pytest.approx(0.735522)
    assert panda.model.inertias[7].mass == pytest.approx(0.735522 + 0.73 + 0.03)


def test_gaz_friction():
    friction = GazFriction()
    assert np.allclose(friction(np.zeros(7)), 0.0)
    fast = friction(np.full(7, 5.0))
    np.testing.assert_allclose(fast, [0.246, 0.385, 0.394, 0.575, 0.374, 0.179, 0.277], atol=2e-3)
    assert np.all(friction(np.full(7, -5.0)) < 0)
    assert np.all(np.diff(friction(np.linspace(-1, 1, 50)[:, None] * np.ones(7)), axis=0) > 0)


def test_point_jacobian_matches_finite_differences(panda):
    import pinocchio as pin

    point = np.array([0.03, -0.02, 0.15])  # on the hand, in joint 7's frame
    data = panda.create_data()

    def world(q):
        pin.forwardKinematics(panda.model, data, q)
        return data.oMi[7].act(point)

    h = 1e-7
    numeric = np.stack([(world(POSE1 + h * e) - world(POSE1 - h * e)) / (2 * h) for e in np.eye(7)], axis=1)
    position, J = panda.point_jacobian(POSE1, 7, point)
    np.testing.assert_allclose(J, numeric, atol=1e-7)
    np.testing.assert_allclose(position, world(POSE1))
    flange = panda.point_jacobian(POSE1, 7, [0.0, 0.0, 0.107])[1]
    np.testing.assert_allclose(flange, panda.frame_jacobian(POSE1, "panda_link8")[:3], atol=1e-12)


def test_perturbed_plant_is_seeded_and_different(panda):
    a = panda.perturbed(np.random.default_rng(4))
    b = panda.perturbed(np.random.default_rng(4))
    np.testing.assert_array_equal(a.gravity(POSE1), b.gravity(POSE1))
    assert np.abs(a.gravity(POSE1) - panda.gravity(POSE1)).max() > 0.1
    assert not np.allclose(a.friction.p1, panda.friction.p1)


def test_models_pickle(panda):
    copy = pickle.loads(pickle.dumps(panda))
    np.testing.assert_array_equal(copy.gravity(POSE1), panda.gravity(POSE1))


def test_bad_urdf_and_joint(tmp_path, panda):
    with pytest.raises(ModelError, match="not found"):
        RobotModel.from_urdf(tmp_path / "nope.urdf")
    (tmp_path / "bad.urdf").write_text("<robot>")
    with pytest.raises(ModelError, match="bad.urdf"):
        RobotModel.from_urdf(tmp_path / "bad.urdf")
    with pytest.raises(ModelError, match="joint index 9"):
        panda.point_jacobian(POSE1, 9, [0, 0, 0])
