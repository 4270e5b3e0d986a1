"""Dynamics identification (observers.identification) and the identified-dynamics file (data.identified)."""

import json

import numpy as np
import pytest

from contactbench.data.identified import (
    DynamicsFileError,
    FrictionLaw,
    IdentifiedDynamics,
    _digest,
    feasibility_problem,
)
from contactbench.data.recording import Recording, RecordingMeta
from contactbench.data.regressor import base_parameters, link_parameters, regressor
from contactbench.data.robot import RobotModel
from contactbench.observers.identification import (
    IdentificationError,
    base_spread,
    identifiable,
    identify,
)

POSE1 = np.array([0.062, 0.688, -0.079, -1.621, 0.028, 2.288, 0.847])


@pytest.fixture(scope="module")
def panda():
    return RobotModel.for_robot("panda")


def exciting(duration=12.0, fs=200.0, seed=0):
    """A smooth multi-sine joint trajectory around pose 1: t, q, dq, ddq (analytic)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / fs)
    freqs = np.array([0.15, 0.3, 0.45]) * 2 * np.pi
    amps = rng.uniform(0.1, 0.35, (3, 7))
    phases = rng.uniform(0, 2 * np.pi, (3, 7))
    arg = freqs[:, None, None] * t[None, :, None] + phases[:, None, :]
    q = POSE1 + np.sum(amps[:, None, :] * np.sin(arg), axis=0)
    dq = np.sum(amps[:, None, :] * freqs[:, None, None] * np.cos(arg), axis=0)
    ddq = -np.sum(amps[:, None, :] * freqs[:, None, None] ** 2 * np.sin(arg), axis=0)
    return t, q, dq, ddq


def synthetic(plant, seed=0):
    t, q, dq, ddq = exciting(seed=seed)
    data = plant.create_data()
    tau = np.array([plant.inverse_dynamics(a, b, c, data) for a, b, c in zip(q, dq, ddq)]) + plant.friction_torque(dq)
    meta = RecordingMeta(name=f"synthetic-{seed}", robot="panda", hand=True, fs=200.0)
    return Recording(t=t, q=q, dq=dq, tau_J=tau, contact=np.zeros(len(t), np.uint8), meta=meta)


@pytest.fixture(scope="module")
def identified(panda):
    plant = panda.perturbed(np.random.default_rng(3))
    return plant, identify([synthetic(plant)], validate=0.3, max_samples=800)


def test_regressor_times_the_urdf_parameters_is_rnea(panda):
    rng = np.random.default_rng(0)
    q = POSE1 + rng.uniform(-0.5, 0.5, (4, 7))
    dq, ddq = rng.normal(0, 1, (4, 7)), rng.normal(0, 3, (4, 7))
    W = regressor(panda, q, dq, ddq)
    rnea = np.array([panda.inverse_dynamics(*state) for state in zip(q, dq, ddq)])
    np.testing.assert_allclose((W @ link_parameters(panda).reshape(-1)).reshape(4, 7), rnea, atol=1e-9)


def test_identification_recovers_a_perturbed_plant(identified):
    """Noise-free data of a perturbed plant: the identified model predicts unseen motion far better than nominal."""
    _, result = identified
    nominal, full = np.array(result.table["nominal"]), np.array(result.table["identified"])
    assert result.figures["rank"] < 70 and np.isfinite(result.figures["condition_number"])
    assert np.all(full < 0.5 * nominal) and np.linalg.norm(full) < 0.15 * np.linalg.norm(nominal), (nominal, full)



@pytest.fixture(scope="module")
def by_basis(panda):
    """A plant with Gaz sigmoid friction (the table's shape, perturbed levels), fitted with each friction basis."""
    plant = panda.perturbed(np.random.default_rng(3))
    recording = synthetic(plant)
    return plant, {basis: identify([recording], validate=0.0, max_samples=800, friction_basis=basis)
                   for basis in ("coulomb-viscous", "sigmoid")}


def test_a_sigmoid_friction_plant_is_recovered_only_with_the_sigmoid_basis(panda, by_basis):
    """Coulomb + viscous cannot take a sigmoid: its misfit biases the base parameters; the sigmoid basis does not."""
    plant, results = by_basis
    structure = base_parameters(panda)
    B = structure.matrix(70)
    truth, nominal = B @ link_parameters(plant).reshape(-1), B @ link_parameters(panda).reshape(-1)
    perturbation = np.abs(nominal - truth)
    # identifiable as the benchmark decides it, without the truth: the sigmoid fit's standard errors
    chosen = (perturbation > 1e-3 * perturbation.max()) & identifiable(
        results["sigmoid"].figures["base_standard_errors"], base_spread(panda, structure))
    assert chosen.sum() >= 8
    within = {basis: np.mean(np.abs(np.array(r.figures["base_parameters"]) - truth)[chosen]
                             < perturbation[chosen] / 3.0) for basis, r in results.items()}
    assert within["sigmoid"] >= 0.75 and within["coulomb-viscous"] <= 0.5, within
    assert results["sigmoid"].figures["friction_basis"] == ["sigmoid"] * 7


def test_the_friction_basis_follows_the_fitting_parts_selection_error(panda):
    """auto picks per joint the basis of lower error on the fitting part's last fifth; the held-back part (here
    made nonsense) does not move the choice."""
    plant = panda.perturbed(np.random.default_rng(5))
    recording = synthetic(plant, seed=1)
    result = identify([recording], validate=0.3, max_samples=800)
    selection = result.figures["friction_basis_selection_rms_nm"]
    expected = ["sigmoid" if s < c else "coulomb-viscous"
                for s, c in zip(selection["sigmoid"], selection["coulomb-viscous"])]
    assert result.figures["friction_basis"] == expected and "sigmoid" in expected
    tau = recording.tau_J.copy()
    cut = int(round(len(tau) * 0.7))
    tau[cut:] = np.random.default_rng(0).normal(0.0, 5.0, tau[cut:].shape)
    spoiled = identify([Recording(t=recording.t, q=recording.q, dq=recording.dq, tau_J=tau,
                                  contact=recording.contact, meta=recording.meta)], validate=0.3, max_samples=800)
    assert spoiled.figures["friction_basis"] == expected
    np.testing.assert_allclose(spoiled.figures["friction_basis_selection_rms_nm"]["sigmoid"], selection["sigmoid"])
    assert np.all(np.array(spoiled.table["identified"]) > 2.0 * np.array(result.table["identified"]))


def test_friction_basis_choices_are_checked(panda):
    recording = synthetic(panda)
    with pytest.raises(IdentificationError, match="friction basis 'tanh' is not one of auto, coulomb-viscous"):
        identify([recording], friction_basis="tanh")
    bare = panda.without_friction()
    with pytest.raises(IdentificationError, match=r"no friction sigmoid for joints \[1, 2, 3, 4, 5, 6, 7\]"):
        identify([recording], nominal=bare, friction_basis="sigmoid", max_samples=300)
    fallback = identify([recording], nominal=bare, max_samples=300)
    assert fallback.figures["friction_basis"] == ["coulomb-viscous"] * 7
    assert fallback.figures["friction_basis_selection_rms_nm"] == {}


def test_identified_parameters_are_feasible(identified):
    _, result = identified
    for body in result.dynamics.inertias:
        assert feasibility_problem(body) is None
        assert body[0] > 0


def test_file_round_trips_and_refuses_tampering(identified, tmp_path, panda):
    _, result = identified
    path = result.dynamics.save(tmp_path / "panda.json")
    loaded = IdentifiedDynamics.load(path)
    np.testing.assert_array_equal(loaded.inertias, result.dynamics.inertias)
    np.testing.assert_array_equal(loaded.friction.viscous, result.dynamics.friction.viscous)
    assert loaded.sha256 == result.dynamics.sha256 and loaded.sources == ("synthetic-0",)
    model = panda.with_dynamics(loaded)
    np.testing.assert_allclose(link_parameters(model), loaded.inertias, atol=1e-12)
    assert loaded.validation["friction_basis"] == result.figures["friction_basis"]
    assert loaded.validation["friction_basis_selection_rms_nm"] == result.figures["friction_basis_selection_rms_nm"]

    content = json.loads(path.read_text())
    content["inertias"][2][0] *= 1.01
    tampered = tmp_path / "tampered.json"
    tampered.write_text(json.dumps(content))
    with pytest.raises(DynamicsFileError, match="SHA-256"):
        IdentifiedDynamics.load(tampered)

    bad = np.array(result.dynamics.inertias)
    bad[1, 0] = -1.0
    infeasible = IdentifiedDynamics("panda", True, bad, result.dynamics.friction)
    with pytest.raises(DynamicsFileError, match="infeasible.json: not written: body 2 is not physical"):
        infeasible.save(tmp_path / "infeasible.json")
    assert not (tmp_path / "infeasible.json").exists()
    content_bad = dict(content, inertias=bad.tolist())
    (tmp_path / "infeasible.json").write_text(_resealed(content_bad))
    with pytest.raises(DynamicsFileError, match="body 2 is not physical"):
        IdentifiedDynamics.load(tmp_path / "infeasible.json")
    short = dict(content, inertias=content["inertias"][:6])
    short["sha256"] = _digest({k: v for k, v in short.items() if k != "sha256"})
    (tmp_path / "short.json").write_text(json.dumps(short))
    with pytest.raises(DynamicsFileError, match="shape"):
        IdentifiedDynamics.load(tmp_path / "short.json")


def test_a_file_from_before_the_friction_basis_still_loads(identified, tmp_path, panda):
    """Files written before the fit's friction basis was kept (no friction_basis figures) load and predict alike."""
    _, result = identified
    content = json.loads(result.dynamics.save(tmp_path / "panda.json").read_text())
    old = {key: value for key, value in content["validation"].items() if not key.startswith("friction_basis")}
    assert len(old) == len(content["validation"]) - 3
    (tmp_path / "old.json").write_text(_resealed(dict(content, validation=old)))
    loaded = IdentifiedDynamics.load(tmp_path / "old.json")
    assert "friction_basis" not in loaded.validation
    dq = np.linspace(-1.0, 1.0, 21)[:, None] * np.ones(7)
    np.testing.assert_array_equal(panda.with_dynamics(loaded).friction_torque(dq),
                                  panda.with_dynamics(result.dynamics).friction_torque(dq))


def test_viscous_friction_streams_as_batch(panda, real_trials):
    """An identified law with a viscous term: the momentum observer's stream equals its batch run."""
    from contactbench.observers.residuals import MomentumObserver

    law = FrictionLaw.coulomb_viscous(np.full(7, 0.3), np.full(7, 0.2), np.full(7, 0.05))
    model = panda.with_dynamics(IdentifiedDynamics("panda", True, link_parameters(panda), law))
    recording = real_trials["a4"].slice(0, 200)
    batch = MomentumObserver().run(model, recording)
    stream = MomentumObserver()
    out = [stream.reset(model, recording.t[0], recording.q[0], recording.dq[0], recording.tau_J[0])]
    for k in range(1, recording.n_samples):
        out.append(stream.update(recording.t[k], recording.q[k], recording.dq[k], recording.tau_J[k]))
    np.testing.assert_array_equal(np.array(out), batch)
    assert not np.array_equal(batch, MomentumObserver().run(panda, recording))


def test_a_detector_runs_on_an_identified_file(identified, tmp_path, real_trials):
    from contactbench.compare import registry

    _, result = identified
    path = result.dynamics.save(tmp_path / "panda.json")
    train, test = real_trials["a4"].slice(0, 900), real_trials["c2"].slice(0, 500)
    detector = registry.make("momentum", dynamics=str(path)).fit([train])
    assert "identified" in detector.model_for(test.meta).name
    assert detector.clone().get_params()["dynamics"] == str(path)
    detector.process(test)
    with pytest.raises(DynamicsFileError):
        registry.make("momentum", dynamics=str(tmp_path / "missing.json")).fit([train])


def test_compare_identify_on_a_slice_of_the_gaz_log(free_motion, real_trials, tmp_path):
    from typer.testing import CliRunner

    from contactbench.compare.cli import app
    from contactbench.data.mcap_io import write_mcap

    runner = CliRunner()
    log = tmp_path / "gaz-slice.mcap"
    write_mcap(free_motion.slice(0, 6000), log)
    out, figures = tmp_path / "panda-id.json", tmp_path / "figures.json"
    result = runner.invoke(app, ["identify", str(log), "--out", str(out), "--max-samples", "600",
                                 "--json", str(figures)])
    assert result.exit_code == 0, result.output
    assert "full identification" in result.output and "condition number" in result.output
    loaded = IdentifiedDynamics.load(out)
    assert loaded.sources == (free_motion.name,) and not loaded.hand
    assert json.loads(figures.read_text())["rank"] == loaded.validation["rank"]
    again = runner.invoke(app, ["identify", str(log), "--out", str(out)])
    assert again.exit_code == 2 and "already exists" in again.output
    bogus = runner.invoke(app, ["identify", str(log), "--out", str(out), "--force", "--friction-basis", "tanh"])
    assert bogus.exit_code == 2 and len(bogus.output.strip().splitlines()) == 1, bogus.output
    assert "--friction-basis must be one of 'auto', 'coulomb-viscous', 'sigmoid'" in bogus.output
    before = out.read_bytes()
    same = runner.invoke(app, ["identify", str(log), "--out", str(out), "--json", str(out), "--force"])
    assert same.exit_code == 2 and "--json" in same.output and "the same file as --out" in same.output
    assert out.read_bytes() == before  # refused before the fit, the kept file untouched
    assert "fit's friction basis" in result.output and len(loaded.validation["friction_basis"]) == 7

    train = tmp_path / "a4.mcap"
    write_mcap(real_trials["a4"].slice(0, 900), train)
    content = json.loads(out.read_text())
    content["friction"]["p1"][0] += 0.1
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(content))
    refused = runner.invoke(app, ["fit", "momentum", "--train", str(train), "--out", str(tmp_path / "m.json"),
                                  "--dynamics", str(bad)])
    assert refused.exit_code == 2 and "SHA-256" in refused.output and len(refused.output.strip().splitlines()) == 1
    kept = runner.invoke(app, ["fit", "momentum", "--train", str(train), "--out", str(tmp_path / "m.json"),
                               "--dynamics", str(out)])
    assert kept.exit_code == 0, kept.output
    from contactbench.compare.models import load_model

    assert load_model(tmp_path / "m.json")[1].dynamics == str(out)


# ------------------------------------------------------------- hostile files
def _resealed(content: dict) -> str:
    """A file's JSON with its SHA-256 recomputed (an edit the digest cannot catch)."""
    body = {k: v for k, v in content.items() if k != "sha256"}
    return json.dumps({**body, "sha256": _digest(body)})


def _set(content: dict, path: tuple, value) -> dict:
    import copy

    content = copy.deepcopy(content)
    parent = content
    for key in path[:-1]:
        parent = parent[key]
    parent[path[-1]] = value
    return content


@pytest.fixture(scope="module")
def kept_file(identified, tmp_path_factory):
    _, result = identified
    path = result.dynamics.save(tmp_path_factory.mktemp("kept-dynamics") / "panda.json")
    return json.loads(path.read_text())


@pytest.mark.parametrize("path, value, match", [
    (("hand",), "yes", "hand must be true or false"),
    (("robot",), ["panda"], "not in the robot table"),
    (("version",), True, "version"),
    (("inertias", 2, 0), "1.5", "expected numbers"),
    (("inertias", 2, 0), True, "expected numbers"),
    (("inertias", 2, 0), 10**400, "too large"),
    (("inertias", 0, 0), 500.0, "beyond 100 kg"),
    (("inertias", 6), [1.0, 3.0, 0, 0, 10, 0, 10, 0, 0, 10], "CoM"),
    (("inertias", 3, 4), -5.0, "not physical"),
    (("friction", "viscous", 1), -0.2, "viscous .* negative"),
    (("friction", "p1", 0), -1.0, "p1 .* negative"),
    (("friction", "p2", 3), 0.0, "p2"),
    (("friction", "p3", 3), 9.0, "velocity limit"),
    (("friction", "offset", 5), 40.0, "torque limit 12 Nm"),
    (("friction", "kinds"), ["gaz"], "friction kinds"),
    (("friction", "kinds"), 3, "friction kinds"),
    (("friction", "extra"), 1, "friction must be an object"),
    (("sources",), "synthetic-0", "sources"),
    (("payload",), "heavy", "payload"),
    (("payload", "kg"), 1e9, "payload kg"),
    (("validation",), [1, 2], "validation must be an object"),
    (("tool",), "x", "unknown fields"),
])
def test_a_resealed_file_is_checked_field_by_field(kept_file, tmp_path, path, value, match):
    """Edits with a recomputed SHA-256: each refused with one line naming the file and the field."""
    target = tmp_path / "edited.json"
    target.write_text(_resealed(_set(kept_file, path, value)))
    with pytest.raises(DynamicsFileError, match=match) as raised:
        IdentifiedDynamics.load(target)
    assert str(target) in str(raised.value) and "\n" not in str(raised.value)


def test_deep_or_huge_json_is_one_clean_error(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(DynamicsFileError, match="not a readable dynamics file"):
        IdentifiedDynamics.load(deep)


def _hostile_values():
    from hypothesis import strategies as st

    return st.one_of(
        st.sampled_from([None, True, False, 0, -1, 1, 7, 2**63, 10**30, 0.0, -0.0, 1e-300, 1e308, -1e308,
                         "", "a", "1.0", [], {}, [1, 2], [[1]], {"p1": [1]}]),
        st.integers(-2**70, 2**70), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
        st.lists(st.floats(-1e3, 1e3), max_size=11))


def _paths(value, prefix=()):
    if isinstance(value, dict):
        for key, inner in value.items():
            yield (*prefix, key)
            yield from _paths(inner, (*prefix, key))
    elif isinstance(value, list):
        for index, inner in enumerate(value):
            yield (*prefix, index)
            yield from _paths(inner, (*prefix, index))


def _physical(loaded: IdentifiedDynamics, panda: RobotModel) -> None:
    """What an accepted file must give, checked independently of the loader's own checks."""
    from contactbench.data.robots import ROBOTS

    spec = ROBOTS[loaded.robot]
    assert loaded.inertias.shape == (spec.n_joints, 10) and np.all(np.isfinite(loaded.inertias))
    for body in loaded.inertias:
        mass, com = body[0], body[1:4] / body[0]
        assert 0 < mass <= 100 and np.linalg.norm(com) <= 1.0
        ixx, ixy, iyy, ixz, iyz, izz = body[4:]
        about_com = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) - mass * (
            com @ com * np.eye(3) - np.outer(com, com))
        moments = np.linalg.eigvalsh(about_com)
        assert moments[0] > 0 and moments[2] <= moments[0] + moments[1] + 1e-9
    speeds = np.linspace(-1.0, 1.0, 41)[:, None] * np.asarray(spec.velocity_limit)
    torque = loaded.friction(speeds)
    assert np.all(np.isfinite(torque)) and np.all(np.abs(torque) <= np.asarray(spec.torque_limit) + 1e-9)
    assert np.all(np.diff(torque, axis=0) >= -1e-12)  # friction grows with speed
    model = panda.with_dynamics(loaded)
    rng = np.random.default_rng(0)
    tau = model.inverse_dynamics(POSE1, rng.normal(0, 1, 7), rng.normal(0, 3, 7)) + model.friction_torque(
        rng.normal(0, 1, (1, 7)))
    assert np.all(np.isfinite(tau))


def test_property_any_resealed_edit_is_refused_cleanly_or_physical(kept_file, tmp_path_factory, panda):
    """Hypothesis: one value of a valid file replaced by a hostile one (or deleted, or a list shortened or grown),
    the SHA-256 recomputed: loading either refuses with one line naming the file, or gives dynamics that are
    physical and run."""
    import copy

    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    folder = tmp_path_factory.mktemp("dynamics-fuzz")
    paths = list(_paths(kept_file))
    outcomes = {"refused": 0, "accepted": 0}

    @settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
    @given(path=st.sampled_from(paths), action=st.sampled_from(["replace", "replace", "delete", "shorten", "grow",
                                                                "scale"]),
           value=_hostile_values(), factor=st.floats(-1e3, 1e3))
    def check(path, action, value, factor):
        content = copy.deepcopy(kept_file)
        parent = content
        for key in path[:-1]:
            parent = parent[key]
        key = path[-1]
        current = parent[key]
        if action == "delete" and isinstance(parent, dict):
            del parent[key]
        elif action in ("shorten", "grow") and isinstance(current, list) and current:
            parent[key] = current[:-1] if action == "shorten" else [*current, current[-1]]
        elif action == "scale" and isinstance(current, float):
            parent[key] = current * factor
        else:
            parent[key] = value
        target = folder / "edited.json"
        target.write_text(_resealed(content))
        try:
            loaded = IdentifiedDynamics.load(target)
        except DynamicsFileError as exc:
            assert "\n" not in str(exc) and str(target) in str(exc), str(exc)
            outcomes["refused"] += 1
            return
        _physical(loaded, panda)
        outcomes["accepted"] += 1

    check()
    assert outcomes["refused"] > 0 and outcomes["accepted"] > 0, outcomes
