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
from contactbench.data.robot import RobotModel
from contactbench.observers.identification import identify, link_parameters, regressor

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

    content = json.loads(path.read_text())
    content["inertias"][2][0] *= 1.01
    tampered = tmp_path / "tampered.json"
    tampered.write_text(json.dumps(content))
    with pytest.raises(DynamicsFileError, match="SHA-256"):
        IdentifiedDynamics.load(tampered)

    bad = np.array(result.dynamics.inertias)
    bad[1, 0] = -1.0
    infeasible = IdentifiedDynamics("panda", True, bad, result.dynamics.friction)
    with pytest.raises(DynamicsFileError, match="body 2 is not physical"):
        IdentifiedDynamics.load(infeasible.save(tmp_path / "infeasible.json"))
    short = dict(content, inertias=content["inertias"][:6])
    short["sha256"] = _digest({k: v for k, v in short.items() if k != "sha256"})
    (tmp_path / "short.json").write_text(json.dumps(short))
    with pytest.raises(DynamicsFileError, match="shape"):
        IdentifiedDynamics.load(tmp_path / "short.json")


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
