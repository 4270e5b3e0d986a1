"""Contact localisation on the surface: candidates, the exact cone fit, and a synthetic push found."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import nnls

from contactbench.data.robot import RobotModel
from contactbench.data.robots import PANDA
from contactbench.data.surface import noise_spacing, robot_surface
from contactbench.observers._cone import line_fit, misfit, prepare, pyramid_fit, subsets
from contactbench.observers.localisation import (
    MARGIN_TIES,
    SurfaceLocaliser,
    _choose_one,
    choose,
    fit_margin,
    surface_identifiability,
)


def test_the_panda_surface_comes_from_its_collision_meshes():
    surface = robot_surface(PANDA)
    assert surface.source == "mesh" and list(surface.bodies) == list(range(1, 9))
    assert np.allclose(np.linalg.norm(surface.normals, axis=1), 1.0)
    assert set(surface.joint[surface.body == 8]) == {7}  # the hand rides on joint 7
    # inward normals of a link point on average towards the link's own middle
    for body in range(2, 8):
        rows = surface.body == body
        towards = surface.points[rows].mean(axis=0) - surface.points[rows]
        assert np.mean(np.sum(towards * surface.normals[rows], axis=1) > 0) > 0.8, body
    coarse = robot_surface(PANDA, spacing=0.05)
    assert len(coarse) < len(surface)


def test_the_noise_spacing_is_finer_where_the_driven_joints_are_quieter():
    sigma = np.array([0.4, 0.09, 0.34, 0.12, 0.29, 0.010, 0.013])
    spacing = noise_spacing(PANDA, sigma, push=10.0, max_points=10**6)
    # half a spacing under 10 N moves the quietest driven joint's torque by one sigma (at most |F| |dp|)
    expected = {1: 0.025, 2: 0.018, 3: 0.018, 4: 0.018, 5: 0.018, 6: 0.005, 7: 0.005, 8: 0.005}
    assert spacing == pytest.approx(expected)  # link 1: 8 cm capped at the table's 2.5; 6-8: 2 mm raised to 5
    quieter = noise_spacing(PANDA, sigma * np.r_[1, 1, 1, 0.5, 1, 1, 1], push=10.0, max_points=10**6)
    assert quieter[4] == pytest.approx(0.012) and quieter[3] == spacing[3] and quieter[1] == spacing[1]
    assert noise_spacing(PANDA, sigma, push=20.0, max_points=10**6)[2] == pytest.approx(0.009)
    # a point budget coarsens the bodies that wanted the finest grid first, and is kept
    budget = noise_spacing(PANDA, sigma, push=10.0, max_points=3000)
    assert budget[6] == budget[7] == budget[8] > 0.005 and all(budget[b] == spacing[b] for b in range(1, 6))
    assert len(robot_surface(PANDA, spacing=budget)) <= 3000 * 1.02
    surface = robot_surface(PANDA, spacing={7: 0.01})  # one body finer, the others at the table's spacing
    plain = robot_surface(PANDA)
    assert np.sum(surface.body == 7) > 3 * np.sum(plain.body == 7)
    assert abs(np.sum(surface.body == 2) - np.sum(plain.body == 2)) <= 0.1 * np.sum(plain.body == 2)


@pytest.mark.parametrize("bad", [dict(sigma=[0.1] * 6), dict(sigma=[0.1, 0.1, 0.1, 0.0, 0.1, 0.1, 0.1]),
                                 dict(push=0.0), dict(finest=0.05), dict(max_points=0)])
def test_bad_noise_spacing_inputs_are_refused_in_one_line(bad):
    kwargs = {"sigma": [0.1] * 7, **bad}
    with pytest.raises(ValueError) as caught:
        noise_spacing(PANDA, **kwargs)
    assert "\n" not in str(caught.value) and any(name in str(caught.value) for name in kwargs)


def test_the_localiser_takes_its_candidates_from_the_noise_it_is_reset_with():
    model = RobotModel.for_robot("panda")
    loud = SurfaceLocaliser(resolution="noise").reset(model, PANDA, np.full(7, 0.2))
    quiet = SurfaceLocaliser(resolution="noise").reset(model, PANDA, np.array(PANDA.sim.tau_noise))
    table = SurfaceLocaliser(resolution="noise").reset(model, PANDA)  # the table's sensor noise
    assert all(v == pytest.approx(0.025) for v in loud.spacing_.values())  # 4 cm wanted, capped at the table's
    assert quiet.spacing_ == table.spacing_ and quiet.spacing_[8] < quiet.spacing_[2] < 0.025
    assert len(loud.surface_) == len(robot_surface(PANDA)) < len(quiet.surface_) <= 3000 * 1.02
    assert SurfaceLocaliser().reset(model, PANDA, np.full(7, 0.001)).spacing_ is None  # uniform: noise unused


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), generators=st.sampled_from([3, 4, 6]))
def test_the_cone_fit_is_the_exact_non_negative_least_squares(seed, generators):
    rng = np.random.default_rng(seed)
    angle = 2 * np.pi * np.arange(generators) / generators
    cone = np.stack([np.cos(angle), np.sin(angle), np.full(generators, 1.0 / rng.uniform(0.3, 1.5))])  # pointed
    rotation = np.linalg.qr(rng.normal(size=(5, 3, 3)))[0]
    A = rng.normal(size=(5, 7, 3)) @ rotation @ cone  # (n, G) of rank 3, as J_c^T D
    b = rng.normal(size=7)
    index, sizes = subsets(generators)
    inverse = np.zeros((5, len(sizes), 3, 3))
    prepare(A, index, sizes, 1e-12, inverse)
    error, coefficients = np.empty(5), np.empty((5, generators))
    misfit(A, inverse, index, sizes, b, error, coefficients)
    for k in range(5):
        g, norm = nnls(A[k], b)
        assert error[k] == pytest.approx(norm**2, rel=1e-6, abs=1e-9)
        assert np.all(coefficients[k] >= 0)
        assert np.sum((b - A[k] @ coefficients[k]) ** 2) == pytest.approx(error[k], rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("body", [5, 6, 7, 8])
def test_a_synthetic_push_is_found_on_its_body_within_a_few_cm(body):
    model = RobotModel.for_robot("panda")
    q = np.array(PANDA.poses["1"])
    sigma = np.array(PANDA.sim.tau_noise)
    localiser = SurfaceLocaliser(margin=0.0).reset(model, PANDA)
    surface = localiser.surface_
    rng = np.random.default_rng(body)
    rows = np.flatnonzero(surface.body == body)
    c = rows[len(rows) // 3]
    joint = int(surface.joint[c])
    point = surface.points[c] + 0.005 * rng.normal(size=3)  # off the candidate grid
    position, J = model.point_jacobian(q, joint, point)
    rotation = model._data.oMi[joint].rotation
    tilt = rng.normal(size=3)
    tilt -= (tilt @ surface.normals[c]) * surface.normals[c]
    direction = surface.normals[c] + 0.3 * tilt / np.linalg.norm(tilt)  # inside a mu = 0.7 cone
    force = 12.0 * rotation @ (direction / np.linalg.norm(direction))
    for _ in range(40):
        named = localiser.update(q, J.T @ force + rng.normal(0.0, sigma), sigma)
    assert named == body or {named, body} == {7, 8}, (named, localiser.errors_.round(1))
    assert np.linalg.norm(localiser.point_ - point) < 0.04
    # the force lies in the friction cone around the inward normal, and points like the push
    normal = rotation @ surface.normals[localiser.candidate_]
    f = localiser.force_
    assert f @ normal >= np.linalg.norm(f - (f @ normal) * normal) / localiser.mu - 1e-9
    assert f @ force / (np.linalg.norm(f) * np.linalg.norm(force)) > np.cos(np.radians(35))


@pytest.mark.parametrize(("body", "pose", "within"), [(5, "4", 0.03), (6, "4", 0.015), (8, "4", 0.015)])
def test_the_line_refinement_finds_a_push_between_the_candidates(body, pose, within):
    # link 5 rides on five joints: one direction of the wrench does not show, the point is looser
    model = RobotModel.for_robot("panda")
    q = np.array(PANDA.poses[pose])
    sigma = np.array(PANDA.sim.tau_noise)
    localiser = SurfaceLocaliser(margin=0.0).reset(model, PANDA)
    coarse = localiser.surface_
    fine = robot_surface(PANDA, spacing=0.005)
    rows = np.flatnonzero(fine.body == body)
    rng = np.random.default_rng(body + 10)
    gap = [np.linalg.norm(coarse.points[coarse.body == body] - fine.points[c], axis=1).min() for c in rows]
    c = rows[int(np.argmax(np.asarray(gap) > 0.01))]  # a surface point over 1 cm from every candidate
    point, normal, joint = fine.points[c], fine.normals[c], int(fine.joint[c])
    _, J = model.point_jacobian(q, joint, point)
    rotation = model._data.oMi[joint].rotation
    force = 10.0 * rotation @ normal
    errors = {}
    for refine in ("neighbours", "line"):
        localiser = SurfaceLocaliser(margin=0.0, refine=refine).reset(model, PANDA)
        rng = np.random.default_rng(body)
        for level in np.r_[np.linspace(0.2, 1.0, 40), np.ones(60)]:  # a push rising to its level, one direction
            localiser.update(q, J.T @ (level * force) + rng.normal(0.0, sigma), sigma)
        errors[refine] = float(np.linalg.norm(localiser.point_ - point))
    assert localiser.body_ == body or {localiser.body_, body} == {7, 8}
    assert errors["line"] < within and errors["line"] < errors["neighbours"], errors


def test_the_bound_says_a_push_on_link_1_does_not_show():
    model = RobotModel.for_robot("panda")
    bound = surface_identifiability(model, PANDA, np.array(PANDA.poses["1"]), np.array(PANDA.sim.tau_noise),
                                    stride=6, localiser=SurfaceLocaliser(spacing=0.05))
    assert bound[1]["identifiable_pct"] == 0.0 and bound[1]["rank"] <= 1  # joint 1 only, along its axis: nothing
    assert bound[7]["rank"] == 3 and bound[7]["nearest_pct"] > 80


@pytest.mark.parametrize("mu, bodies", [(0.7, range(1, 9)), (1.0, range(4, 9))])
def test_the_pyramid_fit_equals_the_fit_over_every_subset_of_edges(mu, bodies):
    # at mu 1 the unconstrained force of links 1-3 (J_c^T near rank 2 at pose 4) often lies inside the cone,
    # where the fits' relative ridge biases it by up to 5 %: the exact fit is checked on the rank-3 bodies there
    model = RobotModel.for_robot("panda")
    sigma = np.array(PANDA.sim.tau_noise)
    localiser = SurfaceLocaliser(spacing=0.05, generators=5, mu=mu).reset(model, PANDA)
    localiser.prepare(np.array(PANDA.poses["4"]), sigma)
    rows = np.arange(0, len(localiser.surface_), 7)
    rows = rows[np.isin(localiser.surface_.body[rows], list(bodies))]
    A = np.ascontiguousarray(np.transpose(localiser._MT[rows], (0, 2, 1)) @ localiser._edges[rows])  # (k, n, G)
    index, sizes = subsets(5)
    inverse = np.zeros((len(rows), len(sizes), 3, 3))
    prepare(A, index, sizes, 1e-12, inverse)
    reference, coefficients = np.empty(len(rows)), np.empty((len(rows), 5))
    rng = np.random.default_rng(3)
    for _ in range(5):
        b = rng.normal(size=7) * 10
        misfit(A, inverse, index, sizes, b, reference, coefficients)
        localiser.start()
        pyramid_fit(localiser._MT, localiser._gram_inverse, localiser._edges, localiser._faces, localiser._single,
                    localiser._pair, b, localiser._error, localiser._force, localiser._total, localiser._starts,
                    localiser._best, localiser._best_index)
        # equal up to the relative ridge's bias, largest (0.1 %) where J_c^T is near rank 2 (links 1-3)
        assert np.allclose(localiser._error[rows], reference, rtol=3e-3, atol=1e-5 * (b @ b))


@settings(max_examples=15, deadline=None)
@given(name=st.sampled_from(["mu", "generators", "spacing", "margin", "radius", "refine", "choice", "resolution",
                             "push", "max_points", "seeds", "rule", "noise"]),
       value=st.sampled_from([-1.0, 0.0, 1.5, 2, 100, 3000, "x", None, "line", "margin", "noise", "uniform",
                              "refined", "joints", "running", "training"]))
def test_bad_localiser_settings_are_refused_at_the_boundary(name, value):
    from contactbench.compare import registry
    from contactbench.data.errors import DetectorError

    localiser = SurfaceLocaliser()
    problem = localiser._constraints[name](value)
    if problem is None:
        registry.make("momentum-isolation", **{f"localiser__{name}": value})
    else:
        with pytest.raises(DetectorError, match=name):
            registry.make("momentum-isolation", **{f"localiser__{name}": value})
    with pytest.raises(DetectorError, match="method"):
        registry.make("momentum-isolation", method="mesh")


def test_the_line_fit_is_the_best_single_push_direction_inside_the_cone():
    model = RobotModel.for_robot("panda")
    sigma = np.array(PANDA.sim.tau_noise)
    localiser = SurfaceLocaliser(spacing=0.05).reset(model, PANDA)
    localiser.prepare(np.array(PANDA.poses["4"]), sigma)
    K = len(localiser.surface_)
    rng = np.random.default_rng(5)
    samples = rng.normal(size=(12, 7)) * 20
    scatter, total = np.zeros((K, 6)), np.zeros((K, 3))
    best, index = np.empty((len(localiser._starts), 3)), np.empty((len(localiser._starts), 3), np.int64)
    for t, b in enumerate(samples):
        line_fit(localiser._MT, localiser._whiten, localiser._unwhiten, localiser._normal, localiser._cos_cone,
                 np.ascontiguousarray(b), scatter, total, float(np.sum(samples[:t + 1] ** 2)), localiser._starts, best,
                 index)
    # the same from the stacked residuals: the top generalised eigenpair of (M^T S M, M^T M) per candidate
    energy, S = float(np.sum(samples**2)), samples.T @ samples
    expected = np.full(K, energy)
    for k in range(K):
        M = localiser._MT[k].T
        gram = np.linalg.inv(localiser._gram_inverse[k])  # M^T M with the fits' ridge
        values, vectors = np.linalg.eig(np.linalg.solve(gram, M.T @ S @ M))
        top = int(np.argmax(values.real))
        d = vectors[:, top].real
        d *= np.sign(d @ (M.T @ samples.sum(axis=0)))  # a push along the summed residual
        if d @ localiser._normal[k] > localiser._cos_cone * np.linalg.norm(d):
            expected[k] = energy - values.real[top]
    starts = np.r_[localiser._starts, K]
    for body in range(len(best)):  # each body's three least errors, ascending
        assert best[body] == pytest.approx(np.sort(expected[starts[body]:starts[body + 1]])[:3], rel=1e-9, abs=1e-6)
    assert np.all(expected[index] == pytest.approx(best, rel=1e-9, abs=1e-6))


def test_one_push_direction_per_event_names_link_3_where_a_force_per_sample_fits_the_noise():
    # a push on link 3 at pose 1 loads joints 1-3; with a free force per sample, link 4-7 also fit each
    # sample's noise on joints 4-7 and win at margin 0; one direction for the event has little to gain there
    model = RobotModel.for_robot("panda")
    q = np.array(PANDA.poses["1"])
    sigma = np.array(PANDA.sim.tau_noise)
    right = {}
    for choice in ("line", "margin"):
        localiser = SurfaceLocaliser(margin=0.0, choice=choice).reset(model, PANDA)
        surface = localiser.surface_
        rows = np.flatnonzero(surface.body == 3)
        right[choice] = 0
        for c in rows[::len(rows) // 8][:8]:
            localiser.start()
            _, J = model.point_jacobian(q, int(surface.joint[c]), surface.points[c])
            force = 10.0 * model._data.oMi[int(surface.joint[c])].rotation @ surface.normals[c]
            rng = np.random.default_rng(int(c))
            for level in np.r_[np.linspace(0.2, 1.0, 30), np.ones(70)]:
                named = localiser.update(q, J.T @ (level * force) + rng.normal(0.0, sigma), sigma)
            right[choice] += int(named == 3)
    assert right["line"] >= right["margin"] + 2, right


def _push(model, localiser, surface, k, q, force):
    """The torque (Nm, De Luca sign) of a push of ``force`` N along the inward normal at point k of ``surface``."""
    _, J = model.point_jacobians(q, int(surface.joint[k]), surface.points[k:k + 1], localiser._data)
    normal = surface.normals[k] @ localiser._data.oMi[int(surface.joint[k])].rotation.T
    return J[0].T @ (force * normal)


def test_the_refined_errors_are_the_line_errors_at_the_best_fine_points_near_each_bodys_seeds():
    model = RobotModel.for_robot("panda")
    sigma = np.array(PANDA.sim.tau_noise)
    q = np.array(PANDA.poses["4"])
    localiser = SurfaceLocaliser(choice="refined", spacing=0.05, margin=0.0, seeds=2).reset(model, PANDA)
    near = localiser._near
    assert np.all(near.surface.body[near.neighbours] == np.repeat(localiser.surface_.body, np.diff(near.start)))
    rng = np.random.default_rng(4)
    tau = _push(model, localiser, near.surface, int(np.flatnonzero(near.surface.body == 6)[17]), q, 8.0)
    samples = [tau * rng.uniform(0.5, 1.0) + rng.normal(size=7) * sigma for _ in range(8)]
    for b in samples:
        localiser.update(q, b, sigma)
    coarse = localiser._line_best[:, 0]
    B = np.array(samples) / sigma
    S, total, energy = B.T @ B, B.sum(axis=0), float(np.sum(B**2))
    for body in range(len(coarse)):
        expected = coarse[body]
        for seed in localiser._line_index[body]:
            for j in near.neighbours[near.start[seed]:near.start[seed + 1]]:
                M = near.MT[j].T
                gram = np.linalg.inv(near.unwhiten[j] @ near.whiten[j])  # M^T M with the fits' ridge
                values, vectors = np.linalg.eig(np.linalg.solve(gram, M.T @ S @ M))
                top = int(np.argmax(values.real))
                d = vectors[:, top].real * np.sign(vectors[:, top].real @ (M.T @ total))
                if d @ near.normal[j] > localiser._cos_cone * np.linalg.norm(d):
                    expected = min(expected, energy - values.real[top])
        assert localiser.errors_[body] == pytest.approx(expected, rel=1e-9, abs=1e-6)
        assert localiser.errors_[body] <= coarse[body]


def test_refining_each_bodys_best_candidates_names_more_wrist_pushes_between_the_grid_points():
    model = RobotModel.for_robot("panda")
    sigma = np.array(PANDA.sim.tau_noise)
    q = np.array(PANDA.poses["4"])
    fine = robot_surface(PANDA, spacing=0.01)  # pushes off the 5 cm candidate grid
    right = {}
    for choice in ("line", "refined"):
        localiser = SurfaceLocaliser(choice=choice, spacing=0.05, margin=0.0).reset(model, PANDA)
        rng = np.random.default_rng(2)
        right[choice] = 0
        for body in (5, 6, 7, 8):
            rows = np.flatnonzero(fine.body == body)
            for k in rows[::len(rows) // 12][:12]:
                localiser.start()
                tau = _push(model, localiser, fine, int(k), q, 8.0)
                for _ in range(20):
                    named = localiser.update(q, tau + rng.normal(size=7) * sigma, sigma)
                right[choice] += named == body or {named, body} == {7, 8}
    assert right["refined"] >= right["line"] + 4 and right["refined"] >= 40, right


def test_the_joints_rule_asks_a_farther_body_to_beat_one_k_joints_nearer_by_k_margins():
    joints = np.array([1, 2, 3, 4, 5, 6, 7, 7])
    # link 4 beats link 2 by 30, link 3 ties link 2: at a margin of 40 both rules keep link 2; at 10 both name
    # link 4 (30 > 10, 30 > 2 x 10); at 20 the nearest rule names link 4 (30 > 20), the joints rule link 2
    # (30 < 2 x 20), and link 2 over link 3 (a tie, one joint nearer)
    errors = np.array([[900.0, 100.0, 100.0, 70.0, 400.0, 400.0, 400.0, 400.0]])
    for margin, nearest, per_joint in ((40.0, 1, 1), (10.0, 3, 3), (20.0, 3, 1)):
        assert choose(errors, np.ones(1), joints, margin)[0] == nearest
        assert choose(errors, np.ones(1), joints, margin, "joints")[0] == per_joint
        assert _choose_one(errors[0], 1, joints, margin, "joints") == per_joint
    # link 7 and the hand share joint 7: the better fit of the two, at any margin
    both = np.array([[900.0, 800.0, 700.0, 600.0, 500.0, 400.0, 60.0, 50.0]])
    assert choose(both, np.ones(1), joints, 1000.0, "joints")[0] == 0
    assert choose(both, np.ones(1), joints, 10.0, "joints")[0] == 7


def _touches(body: int, gap: float, count: int) -> list:
    """``count`` synthetic training touches on link ``body`` of two (joints 1, 2), under the joints rule: link 1's
    error over link 2's is ``gap`` noise variances at two of three samples (named link 2 where the margin is under
    it) and -``gap`` at the third, the vote's minority."""
    errors = np.array([[gap, 0.0], [gap, 0.0], [0.0, gap]])
    return [(errors, np.ones(3), body, -1) for _ in range(count)]


def test_the_margin_is_the_middle_of_those_within_one_standard_error_of_the_best():
    joints = bodies = np.array([1, 2])
    grid = (0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
    # five link-1 touches need a margin of 1, one needs 16; five link-2 touches lose at 32. Right: 5 at 0, 10 at
    # 1-8, 11 at 16, 5 at 32: 16 names one touch more than 1-8 (within one standard error, sqrt(1)), six more
    # than 0 (over sqrt(6)), so the touches bound the range to 1-16 and its geometric middle is 4
    tracks = _touches(1, 0.5, 5) + _touches(1, 12.0, 1) + _touches(2, 20.0, 5)
    assert MARGIN_TIES == "middle"
    assert fit_margin(tracks, joints, bodies, grid, "joints", ties="largest") == 16.0  # the top of the plateau
    assert fit_margin(tracks, joints, bodies, grid, "joints") == pytest.approx(4.0)
    # a second touch needing 16 makes 16 better than 1-8 by two, over sqrt(2): nothing ties, 16 is kept
    assert fit_margin(tracks + _touches(1, 12.0, 1), joints, bodies, grid, "joints") == pytest.approx(16.0)
    # link-2 touches only: margin 0 is among the best, nothing bounds the range below, the largest is kept
    far = _touches(2, 20.0, 5)
    assert fit_margin(far, joints, bodies, grid, "joints") == fit_margin(far, joints, bodies, grid, "joints",
                                                                        ties="largest") == 16.0
    with pytest.raises(ValueError, match="ties must be"):
        fit_margin(far, joints, bodies, grid, "joints", ties="smallest")


def test_the_margin_middle_keeps_to_the_run_of_tied_margins_around_the_best():
    joints = bodies = np.array([1, 2])
    grid = (0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
    # right: 4 at 0, 9 at 1-2, 10 at 4-8, 12 at 16, 9 at 32. Against 16, 4 names 3 fewer and 1 more (2 <= sqrt(4):
    # ties), 8 two fewer, none more (2 > sqrt(2): does not), 32 three fewer (over sqrt(3)): the middle of 4 and
    # 16 would be 8, a margin the rule calls worse than the best; the run around 16 is 16 alone
    tracks = (_touches(1, 0.5, 5) + _touches(1, 3.0, 1) + _touches(1, 12.0, 2) + _touches(1, 6.0, 1)
              + _touches(2, 5.0, 1) + _touches(2, 20.0, 3))
    assert fit_margin(tracks, joints, bodies, grid, "joints") == 16.0
    # one margin, or touches every margin names alike (no disagreement at all): that margin, the largest
    assert fit_margin(tracks, joints, bodies, (4.0,), "joints") == 4.0
    assert fit_margin(_touches(2, 1e9, 3), joints, bodies, grid, "joints") == 32.0
    for bad in ((), (0.0, 4.0, 2.0), (-1.0, 4.0), (0.0, np.inf)):
        with pytest.raises(ValueError, match="grid must be finite margins >= 0 in ascending order"):
            fit_margin(tracks, joints, bodies, bad, "joints")


def test_the_neighbour_mean_stays_finite_when_the_named_candidate_is_not_the_best_per_sample_fit():
    # the refined choice names a body by its one-line error; the per-sample fits' best candidate may be another
    model = RobotModel.for_robot("panda")
    q = np.array(PANDA.poses["1"])
    sigma = np.array(PANDA.sim.tau_noise)
    localiser = SurfaceLocaliser(margin=0.0, refine="neighbours").reset(model, PANDA)
    surface = localiser.surface_
    rng = np.random.default_rng(2)
    for c in np.flatnonzero(surface.body == 6)[::40][:4]:
        localiser.start()
        _, J = model.point_jacobian(q, int(surface.joint[c]), surface.points[c])
        force = 10.0 * model._data.oMi[int(surface.joint[c])].rotation @ surface.normals[c]
        for _ in range(60):
            localiser.update(q, J.T @ force + rng.normal(0.0, sigma), sigma)
        assert np.all(np.isfinite(localiser.point_))


def test_the_localisation_benchmark_refuses_an_unknown_method_before_it_simulates():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "localisation.py"
    result = subprocess.run([sys.executable, str(script), "--methods", "surfac;rings"], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2 and "--methods: no method 'surfac'" in result.stderr
    assert "simulated" not in result.stdout and "Traceback" not in result.stderr
    result = subprocess.run([sys.executable, str(script), "--train-touches", "0"], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2 and "--train-touches must be 1 or more" in result.stderr
    assert "simulated" not in result.stdout and "Traceback" not in result.stderr


@pytest.mark.parametrize("body", [5, 7])
def test_the_line_error_at_the_true_point_is_the_noise_and_grows_away_from_it(body):
    model = RobotModel.for_robot("panda")
    q = np.array(PANDA.poses["4"])
    sigma = np.array(PANDA.sim.tau_noise)
    localiser = SurfaceLocaliser(margin=0.0).reset(model, PANDA)
    fine = robot_surface(PANDA, spacing=0.005)
    rows = np.flatnonzero(fine.body == body)
    c = rows[len(rows) // 2]
    assert np.isnan(localiser.line_error(fine.points[c], body))  # no sample yet
    torque = _push(model, localiser, fine, c, q, 10.0)
    rng = np.random.default_rng(body)
    samples = 80
    for level in np.linspace(0.3, 1.0, samples):  # one push direction, its magnitude rising
        localiser.update(q, level * torque + rng.normal(0.0, sigma), sigma)
    at_truth = localiser.line_error(fine.points[c], body)
    # the noise of n joints less the one magnitude fitted per sample: about (n - 1) variances a sample
    assert 0.5 * (len(sigma) - 1) * samples < at_truth < 1.5 * (len(sigma) - 1) * samples
    away = rows[np.linalg.norm(fine.points[rows] - fine.points[c], axis=1) > 0.05][::25]
    assert np.median([localiser.line_error(fine.points[k], body) for k in away]) > 3 * at_truth


@pytest.mark.parametrize(("point", "body", "message"), [(np.zeros(2), 5, "3 finite"), (np.full(3, np.nan), 5, "finite"),
                                                        (np.zeros(3), 42, "no candidates")])
def test_a_bad_line_error_query_is_refused_in_one_line(point, body, message):
    localiser = SurfaceLocaliser().reset(RobotModel.for_robot("panda"), PANDA)
    with pytest.raises(ValueError, match=message):
        localiser.line_error(point, body)


@pytest.mark.parametrize("body", [7, 8])
def test_the_point_on_a_body_of_seven_joints_is_where_the_wrenchs_line_enters_it(body):
    # seven torques fix the six-coordinate wrench, so the line of action too; a point search a centimetre apart
    # straddles it (median 6-8 mm off on these pushes)
    model = RobotModel.for_robot("panda")
    q = np.array(PANDA.poses["1"])
    sigma = np.array(PANDA.sim.tau_noise)
    fine = robot_surface(PANDA, spacing=0.005)
    rows = np.flatnonzero(fine.body == body)
    misses = []
    for c in rows[:: len(rows) // 6][:6]:
        localiser = SurfaceLocaliser(margin=0.0).reset(model, PANDA)
        torque = _push(model, localiser, fine, c, q, 10.0)
        rng = np.random.default_rng(c)
        for level in np.linspace(0.3, 1.0, 80):
            localiser.update(q, level * torque + rng.normal(0.0, sigma), sigma)
        if localiser.body_ == body:
            misses.append(np.linalg.norm(localiser.point_ - fine.points[c]))
    assert len(misses) >= 4 and np.median(misses) < 0.003, misses


@pytest.fixture(scope="module")
def signal_bench():
    """The localisation benchmark's module, a surface detector fitted on its seed-101 pushes and its seed-1 pushes."""
    import importlib.util
    from pathlib import Path

    from contactbench.compare import registry

    spec = importlib.util.spec_from_file_location("localisation_benchmark", Path(__file__).resolve().parents[1]
                                                  / "benchmarks" / "localisation.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    train, test = bench.dataset(101, 3, gestures=("P",)), bench.dataset(1, 3, gestures=("P",))
    return bench, registry.make("momentum-isolation").fit(train), test


def _limits_counts(line: str) -> tuple[int, int]:
    """(allowed, total) from `signal_limits`' line."""
    allowed, total = (int(x) for x in line.split("on ")[1].split(" touches")[0].split(" of "))
    return allowed, total


def test_the_signal_limits_name_right_every_touch_the_true_point_explains_best(signal_bench, capsys):
    bench, detector, test = signal_bench
    bench.signal_limits(detector, test)
    line = capsys.readouterr().out
    allowed, total = _limits_counts(line)
    assert 0 < allowed <= total <= sum(len(bench._runs(r.contact)) for r in test)
    assert "100.0 % of them named right" in line  # where the true contact fits best, the localiser names it


def test_the_signal_limits_score_every_touch_an_event_overlaps_on_its_own_run(signal_bench, capsys):
    import dataclasses

    bench, detector, test = signal_bench
    rec = test[0]
    events = bench._runs(detector.contact_.process(rec).contact)  # the truth does not move them
    # each true touch cut to end 3 samples into the detector's event: the event is then mostly rest (link 0)
    contact, link, gesture = rec.contact.copy(), rec.truth.link.copy(), rec.gesture.copy()
    for a, b in bench._runs(rec.contact):
        for s, e in events:
            if min(e, b) > max(s, a) and e - s > 10:
                contact[s + 3:b], link[s + 3:b], gesture[s + 3:b] = 0, 0, 0
    cut = dataclasses.replace(rec, contact=contact, gesture=gesture, truth=dataclasses.replace(rec.truth, link=link))
    overlapped = sum(any(min(e, b) > max(s, a) for s, e in events) for a, b in bench._runs(contact))
    bench.signal_limits(detector, [cut])
    assert _limits_counts(capsys.readouterr().out)[1] == overlapped > 0
    # a recording whose metadata holds no touches has no true points to score
    bare = dataclasses.replace(rec, meta=dataclasses.replace(rec.meta, extra={}))
    bench.signal_limits(detector, [bare])
    assert _limits_counts(capsys.readouterr().out) == (0, 0)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.002, 0.05))
def test_the_compiled_entry_is_the_first_point_facing_the_push_near_its_line(seed, reach):
    from contactbench.observers._cone import first_entry

    rng = np.random.default_rng(seed)
    points, normals = rng.normal(0.0, 0.05, (300, 3)), rng.normal(size=(300, 3))
    through, along = rng.normal(0.0, 0.02, 3), rng.normal(size=3)
    along /= np.linalg.norm(along)
    relative = points - through
    at = relative @ along
    apart = np.linalg.norm(relative - at[:, None] * along, axis=1)
    entry = (normals @ along > 0) & (apart <= reach)
    expected = int(np.argmin(np.where(entry, at, np.inf))) if entry.any() else -1
    assert first_entry(points, normals, through, along, reach) == expected
