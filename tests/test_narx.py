"""NARX-NND controller (controllers/narx, docs/narx.md): data, Levenberg-Marquardt, model file, inverse
control, discriminator-driven adaptation, closed loop against PD."""
import dataclasses
import json

import numpy as np
import pytest
import torch
from torch.func import jacrev, vmap

from flexsat.controllers.closed_loop import simulate
from flexsat.controllers.narx.controller import NARXController
from flexsat.controllers.closed_loop import closed_loop_tips as paper_closed_loop_tips
from flexsat.controllers.narx.design import CLOSED_LOOP_INVERSE
from flexsat.controllers.narx.family import FamilyAdapter, FamilySettings, ModelFamily
from flexsat.controllers.narx.data import CollectSettings, collect, lagged, load_dataset, save_dataset, split
from flexsat.controllers.narx.inverse import InverseSettings, NARXInverse
from flexsat.controllers.narx.lm import FlatParameters, LMSettings, train_lm
from flexsat.controllers.narx.model import DTYPE, NARXConfig, NARXModel, NARXNet, build
from flexsat.controllers.narx.nnd import NNDSettings, OnlineAdapter, train_discriminator
from flexsat.controllers.narx.output_rls import OutputLayerRLS, OutputRLSSettings
from flexsat.controllers.narx.rls import RecursiveLeastSquares
from flexsat.controllers.narx.training import TrainSettings, train
from flexsat.controllers.pd import PDController, PDGains
from flexsat.controllers.tuning import PARETO_PD, SWEPT_BEST_PD
from flexsat.core import metrics
from flexsat.app.cli import main
from flexsat.plant.disturbances import DisturbanceSet, Impulse
from flexsat.core.params import default_params
from flexsat.plant.rom_plant import ROMPlant
from tests.conftest import REDUCED

torch.set_num_threads(1)


def stiffness(params, scale):
    return params.with_beam_stiffness(scale)


def record(params, duration, seed, driven=True):
    return collect(params, CollectSettings(duration=duration, seed=seed, impulse_rate=0.0, driven=driven))


@pytest.fixture(scope="module")
def nominal():
    return record(default_params(), 80.0, seed=3)


@pytest.fixture(scope="module")
def trained(nominal):
    tr, va, te = split(nominal)
    model = train(tr, va, NARXConfig(), TrainSettings(one_step_epochs=60, multistep_horizon=30, multistep_epochs=25))
    return model, (tr, va, te)


def copy_model(model):
    m = NARXModel(model.config, model.norm, history=model.history)
    m.net.load_state_dict(model.net.state_dict())
    return m


# --- Levenberg-Marquardt -------------------------------------------------------------------------------------
def test_lm_reaches_teacher_network_far_faster_than_gradient_descent():
    """A 1-6-1 tanh student fits a teacher of the same shape (zero loss reachable). LM gets to MSE < 1e-10 in
    at most 30 epochs (measured: 14 epochs, 9.5e-11); plain gradient descent with the best of four step sizes
    is still 1000 times worse after 3000 iterations (measured 1.2e-6): the curvature LM uses is the point."""
    torch.manual_seed(1)
    x = torch.linspace(-2, 2, 80, dtype=DTYPE).reshape(-1, 1)
    teacher = NARXNet(1, 6, 1, "tanh")
    with torch.no_grad():
        t = teacher(x)
    torch.manual_seed(2)
    student = NARXNet(1, 6, 1, "tanh")
    start = FlatParameters(student).get()
    hist = train_lm(student, x, t, settings=LMSettings(epochs=150, goal=1e-10, min_grad=0.0))
    assert hist.train_mse[-1] < 1e-10 or hist.stop_reason == "goal"
    assert len(hist.train_mse) <= 150

    best = np.inf
    for lr in (0.3, 0.1, 0.03, 0.01):
        gd = NARXNet(1, 6, 1, "tanh")
        FlatParameters(gd).set(start)
        opt = torch.optim.SGD(gd.parameters(), lr=lr)
        for _ in range(3000):
            opt.zero_grad()
            loss = ((gd(x) - t) ** 2).mean()
            loss.backward()
            opt.step()
        best = min(best, float(loss.detach()))
    print("LM epochs", len(hist.train_mse), "MSE", hist.train_mse[-1], "GD best MSE", best)
    assert len(hist.train_mse) <= 30
    assert best > 1e3 * max(hist.train_mse[-1], 1e-14)


def test_rollout_jacobian_equals_torch_func(nominal):
    """Forward sensitivity propagation (model.Rollout) against torch.func's jacrev of the whole rollout."""
    model = build(nominal.slice(0, 500), NARXConfig(output_lags=2, input_lags=3, hidden=5))
    r = model.rollout(6)
    x, _ = model.segment_pairs(nominal.slice(0, 500), 6, stride=40)
    flat = FlatParameters(r)
    theta = flat.get()
    out, J = r.value_and_jacobian(theta, x)
    ref = vmap(jacrev(lambda th, xi: flat.output(th, xi[None])[0]), in_dims=(None, 0))(theta, x)
    assert torch.allclose(J, ref, atol=1e-10) and torch.allclose(out, r(x), atol=1e-12)


# --- data ----------------------------------------------------------------------------------------------------
def test_dataset_file_split_and_excitation(tmp_path, params):
    s = CollectSettings(duration=2.0, seed=5, hold_min=0.05, hold_max=0.1, max_step=0.01)
    data = collect(params, s)
    path = save_dataset(data, tmp_path / "d.npz")
    back = load_dataset(path)
    assert np.array_equal(back.outputs, data.outputs) and back.settings["seed"] == 5
    assert back.output_names[0] == "beam1.pzt1.sensor" and len(back.input_names) == params.n_patches
    v_min, v_max = params.voltage_bounds()
    assert np.all(data.inputs >= v_min) and np.all(data.inputs <= v_max)
    # multi-level: piecewise constant with holds of 5-10 samples
    changes = np.flatnonzero(np.any(np.diff(data.inputs, axis=0) != 0, axis=1))
    assert len(changes) > 10
    tr, va, te = split(data)
    assert len(tr) + len(va) + len(te) == len(data) and tr.time[-1] < va.time[0] < te.time[0]
    assert np.array_equal(collect(params, s).outputs, data.outputs)            # seeded
    with pytest.raises(FileNotFoundError, match="no such dataset"):
        load_dataset(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="hold_max"):
        collect(params, CollectSettings(duration=1, hold_min=0.2, hold_max=0.1))


def test_data_integrator_step_is_accurate(params):
    """max_step 0.01 (one ETDRK4 step per sample, the plant default, used for data) against a finer 2e-3:
    noise-free outputs agree to 1e-3 of their range, far below the 0.05 V sensor noise."""
    a = collect(params, CollectSettings(duration=3.0, seed=9, max_step=0.01, sensor_noise=False, driven=False))
    b = collect(params, CollectSettings(duration=3.0, seed=9, max_step=2e-3, sensor_noise=False, driven=False))
    assert np.max(np.abs(a.outputs - b.outputs)) < 1e-3 * np.ptp(b.outputs)


def test_lagged_regressors_order():
    y = np.arange(10.0).reshape(-1, 1)
    s = 100 + np.arange(10.0).reshape(-1, 1)
    phi, target = lagged(y, s, output_lags=2, input_lags=3)
    assert phi[0].tolist() == [2, 1, 102, 101, 100] and target[0, 0] == 3


# --- training ------------------------------------------------------------------------------------------------
def test_training_reaches_stated_accuracy_and_free_runs(trained):
    """Stated accuracy on a short record (80 s of ROM data: PZT multi-level excitation, sensor noise, tip random
    vibration off as in every training record, 70/15/15 split; docs/narx.md). Default configuration (lags 2/3:
    the sensors' feedthrough needs the third input lag). Measured: series-parallel validation MSE (normalised)
    0.0012 (bound 0.005); after multi-step refinement free-run NRMSE on the test split against the driven outputs
    0.68 / 0.74 root, 0.26 / 0.29 mid, 0.015 / 0.010 tip (bounds 0.85, 0.35, 0.05) on the ROM with the patches in
    its structure (stepped-beam modes, docs/model.md; on the bare-beam ROM it was 0.26 / 0.27, 0.11 / 0.12,
    0.008). The paper's training alone (lags 2/2, series-parallel only) free-runs with 1.10 / 0.84 on the root
    sensors: more than 1.2 times the refined model's error (physics.md's warning, measured; more than twice on the
    bare-beam ROM's data)."""
    model, (tr, va, te) = trained
    h = model.history
    assert min(h["one_step"]["val_mse"]) < 0.005
    assert h["multi_step"]["stop_reason"] in ("validation", "epochs")
    result = model.evaluate(te)
    free = np.array(result["free_run_nrmse"])
    assert np.all(free[[0, 3]] < 0.85) and np.all(free[[1, 4]] < 0.35) and np.all(free[[2, 5]] < 0.05), free
    assert result["one_step_mse_normalised"] < 0.005

    paper_only = train(tr, va, NARXConfig(output_lags=2, input_lags=2, hidden=10),
                       TrainSettings(one_step_epochs=60, multistep_horizon=0))
    with np.errstate(all="ignore"):
        free_paper = np.array(paper_only.evaluate(te)["free_run_nrmse"])
    assert not np.mean(free_paper[[0, 3]]) < 1.2 * np.mean(free[[0, 3]]), (free_paper, free)


@pytest.fixture(scope="module")
def trained_long():
    data = record(default_params(), 100.0 if REDUCED else 200.0, seed=7)
    tr, va, te = split(data)
    model = train(tr, va, NARXConfig(), TrainSettings(one_step_epochs=100, multistep_horizon=30, multistep_epochs=60))
    return model, (tr, va, te)


@pytest.mark.validation
def test_training_on_long_record_free_runs(trained_long):
    """200 s disturbance-free record (default configuration: lags 2/3, 10 ReLU): free-run NRMSE root < 0.55,
    mid < 0.35 (measured once on the stepped-beam ROM, patches in the structure, 8.5 min wall on the shared
    machine: 0.462 / 0.445 root, 0.269 / 0.280 mid, 0.010 / 0.008 tip, beams 1 / 2; the bound 0.45 of the
    bare-beam ROM, 0.29 / 0.28 root, 0.17 / 0.18 mid, 0.005 tip, failed on root 1). Reduced (100 s record):
    root < 0.9, mid < 0.45 (measured on the stepped-beam ROM: 0.75 / 0.80 root, 0.37 / 0.39 mid, 0.012 / 0.014
    tip; 0.46 / 0.53 root and 0.22 / 0.23 mid on the bare-beam ROM). The training is seeded (deterministic); the
    margins (~20 %) are the reduced form's. The paper's lags 1-2 on the shorter record free-run near 1
    (test_training_reaches_stated_accuracy_and_free_runs)."""
    model, (_, _, te) = trained_long
    free = np.array(model.evaluate(te)["free_run_nrmse"])
    print("free-run NRMSE", free.round(3))
    if REDUCED:
        assert np.all(free[[1, 4]] < 0.45) and np.all(free[[0, 3]] < 0.9), free
    else:
        assert np.all(free[[1, 4]] < 0.35) and np.all(free[[0, 3]] < 0.55), free


def test_model_file_round_trip(trained, tmp_path):
    model, (_, _, te) = trained
    path = model.save(tmp_path / "m.pt")
    back = NARXModel.load(path)
    assert np.allclose(back.one_step(te), model.one_step(te), atol=0, rtol=0)
    assert back.config == model.config and back.history["one_step"]["val_mse"] == model.history["one_step"]["val_mse"]
    (tmp_path / "bad.pt").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="not a flexsat NARX model"):
        NARXModel.load(tmp_path / "bad.pt")


# --- inverse control -----------------------------------------------------------------------------------------
def test_inverse_respects_limits_and_lowers_predicted_vibration(trained, params):
    model, (_, _, te) = trained
    v_min, v_max = params.voltage_bounds()
    inv = NARXInverse(model, v_min, v_max, InverseSettings(horizon=20, effort_weight=1.0))
    k = 400
    y_lags = te.outputs[k - 1::-1][:2]
    s_past = te.inputs[k - 2::-1][: model.config.input_lags - 1]
    S = inv.command(y_lags, s_past)
    assert np.all(S >= v_min - 1e-9) and np.all(S <= v_max + 1e-9)
    def cost(c):
        return float(np.sum(inv.predict(y_lags, s_past, c) ** 2) + np.sum((c / 100) ** 2))
    assert cost(S) < cost(np.zeros(6))
    for trial in np.random.default_rng(0).normal(0, 2.0, (20, 6)):          # a local optimum inside the box
        assert cost(S) <= cost(np.clip(S + trial, v_min, v_max)) + 1e-6


def test_compiled_inverse_equals_the_numpy_reference(trained, params):
    """The compiled inverse (narx_network.c, the C FMU's code, the default) and the numpy / SciPy reference give
    the same command to 1e-9 V on 20 states of the test record, for two settings (with and without the move
    weight), with bounds active in some of them, and after the network's weights change in place (adaptation)."""
    model, (_, _, te) = trained
    model = copy_model(model)
    v_min, v_max = params.voltage_bounds()
    c = model.config
    saturated = 0
    for settings in (InverseSettings(horizon=20, effort_weight=1.0),
                     InverseSettings(horizon=5, effort_weight=0.1, move_weight=2.0, iterations=2)):
        fast = NARXInverse(model, v_min, v_max, settings)
        reference = NARXInverse(model, v_min, v_max, settings, compiled=False)
        assert fast.compiled and not reference.compiled
        for k in range(100, 1100, 50):
            y_lags = te.outputs[k - 1::-1][:c.output_lags]
            s_past = te.inputs[k - 2::-1][:c.input_lags - 1]
            S = fast.command(y_lags, s_past, previous=te.inputs[k - 1])
            np.testing.assert_allclose(S, reference.command(y_lags, s_past, previous=te.inputs[k - 1]),
                                       rtol=0, atol=1e-9)
            saturated += int(np.sum((S <= v_min + 1e-9) | (S >= v_max - 1e-9)))
        with torch.no_grad():
            model.net.out.weight.mul_(1.2)
        y_lags, s_past = te.outputs[399::-1][:c.output_lags], te.inputs[398::-1][:c.input_lags - 1]
        np.testing.assert_allclose(fast.command(y_lags, s_past), reference.command(y_lags, s_past), rtol=0, atol=1e-9)
    assert saturated > 0


def test_without_a_compiler_the_inverse_runs_on_numpy_and_says_so(trained, params, monkeypatch, tmp_path):
    from flexsat.core import casadi_c
    model, (_, _, te) = trained
    v_min, v_max = params.voltage_bounds()
    monkeypatch.setenv("FLEXSAT_CACHE", str(tmp_path))
    monkeypatch.setattr(casadi_c.shutil, "which", lambda name: None)
    with pytest.warns(RuntimeWarning, match="gcc not found: the NARX inverse runs on numpy"):
        inverse = NARXInverse(model, v_min, v_max)
    assert not inverse.compiled
    S = inverse.command(te.outputs[99::-1][:2], te.inputs[98::-1][:model.config.input_lags - 1])
    assert np.all(S >= v_min) and np.all(S <= v_max) and np.any(S != 0)


def test_controller_block_state_round_trip(trained, params):
    model, _ = trained
    ctrl = NARXController(params, model, InverseSettings(horizon=10))
    assert ctrl.output_names[-1] == "hub.wheel_torque_z" and ctrl.input_names[0] == "beam1.pzt1.sensor"
    plant = ROMPlant(params, max_step=0.01, seed=2)
    dist = DisturbanceSet([Impulse("beam1.force1", 10.0, start=0.0)])
    tr = simulate(plant, ctrl, 0.3, 0.01, dist)
    assert np.all(np.abs(tr.commands[:, :6]) <= 100.0 + 1e-9) and np.any(np.abs(tr.commands[:, :6]) > 1.0)
    state = ctrl.get_state()
    y = plant.outputs()[: len(ctrl.input_names)]
    first = [ctrl.step(0.3 + 0.01 * k, 0.01, y).copy() for k in range(3)]
    ctrl.set_state(state)
    again = [ctrl.step(0.3 + 0.01 * k, 0.01, y).copy() for k in range(3)]
    assert np.allclose(first, again, atol=1e-12)
    with pytest.raises(ValueError, match="do not match"):
        NARXController(dataclasses.replace(params, beams=params.beams[:1]), model)


# --- NND adaptation ------------------------------------------------------------------------------------------
def multistep_error(model, data, horizon=30):
    x, t = model.segment_pairs(data, horizon, horizon // 2)
    with torch.no_grad():
        return float(((model.rollout(horizon)(x) - t) ** 2).mean())


@pytest.fixture(scope="module")
def discriminator(trained):
    model, (_, va, _) = trained
    params = default_params()
    mismatch = [record(stiffness(params, a), 30.0, seed=31 + k, driven=False) for k, a in enumerate((0.85, 1.15))]
    return train_discriminator(model, va, mismatch)


def test_nnd_detects_plant_change_and_adaptation_lowers_prediction_error(trained, discriminator, params):
    """Discriminator trained on the nominal validation split (label 0) and on plants with beam stiffness x0.85
    and x1.15 (label 1). The plant then changes to stiffness x1.2 (not a training case); driven by the same
    kind of excitation, the adapter updates online. Checked: the discriminator flags the changed plant
    (mean p > 0.5) and not the nominal one (mean p < 0.5, no update); after adaptation the multi-step
    prediction error on a later, unseen stretch of the changed plant is lower than the unadapted model's."""
    model, _ = trained
    disc, mean, std, accuracy = discriminator
    assert accuracy > 0.9

    changed = record(stiffness(params, 1.2), 50.0, seed=21, driven=False)
    adapt_part, later = changed.slice(0, 4000), changed.slice(4000, 5000)
    work = NARXModel(model.config, model.norm, history={})
    work.net.load_state_dict(model.net.state_dict())
    adapter = OnlineAdapter(work, disc, mean, std, NNDSettings())
    ps = []
    for k in range(len(adapt_part)):
        adapter.observe_pair(adapt_part.outputs[k], adapt_part.inputs[k - 1] if k else np.zeros(6))
        ps.append(adapter.probability)
    before, after = multistep_error(model, later), multistep_error(work, later)
    assert np.mean(ps[200:1000]) > 0.5 and adapter.updates >= 3
    assert after < 0.95 * before, (before, after)

    quiet = OnlineAdapter(NARXModel(model.config, model.norm, net=None), disc, mean, std)
    quiet.model.net.load_state_dict(model.net.state_dict())
    nominal_part = record(params, 12.0, seed=22, driven=False)
    qs = []
    for k in range(len(nominal_part)):
        quiet.observe_pair(nominal_part.outputs[k], nominal_part.inputs[k - 1] if k else np.zeros(6))
        qs.append(quiet.probability)
    assert np.mean(qs[200:]) < 0.5


# --- adaptation mechanisms: their math ------------------------------------------------------------------------
def test_rls_is_the_regularised_least_squares_solution_and_forgets():
    """rls.RecursiveLeastSquares on a known linear problem y = Theta^T phi + noise (3 outputs, 5 regressors):
    with lambda = 1 it equals the closed form (delta I + sum phi phi^T)^-1 (delta Theta_0 + sum phi y^T) to
    1e-10 after every sample; with lambda < 1 it equals the exponentially weighted solution, and after the true
    Theta changes it tracks the new one (the old data forgotten) while lambda = 1 stays between the two."""
    rng = np.random.default_rng(4)
    n, m, N, delta = 5, 3, 400, 2.0
    true = rng.normal(size=(n, m))
    theta0 = rng.normal(size=(n, m))
    phi = rng.normal(size=(N, n))
    y = phi @ true + 0.01 * rng.normal(size=(N, m))
    rls = RecursiveLeastSquares(theta0, delta=delta)
    for k in range(N):
        rls.update(phi[k], y[k])
        if k in (0, 3, 50, N - 1):
            A = delta * np.eye(n) + phi[:k + 1].T @ phi[:k + 1]
            exact = np.linalg.solve(A, delta * theta0 + phi[:k + 1].T @ y[:k + 1])
            np.testing.assert_allclose(rls.theta, exact, rtol=0, atol=1e-10)
    assert np.max(np.abs(rls.theta - true)) < 0.03           # prior bias delta |Theta_0 - Theta| / N ~ 0.01

    lam = 0.95
    forgetting = RecursiveLeastSquares(theta0, delta=delta, forgetting=lam)
    for k in range(60):
        forgetting.update(phi[k], y[k])
    w = lam ** np.arange(59, -1, -1.0)
    A = delta * lam**60 * np.eye(n) + (phi[:60] * w[:, None]).T @ phi[:60]
    exact = np.linalg.solve(A, delta * lam**60 * theta0 + (phi[:60] * w[:, None]).T @ y[:60])
    np.testing.assert_allclose(forgetting.theta, exact, rtol=0, atol=1e-9)

    changed = true + 1.0
    for k in range(60, N):
        y_new = phi[k] @ changed
        forgetting.update(phi[k], y_new)
        rls.update(phi[k], y_new)
    assert np.max(np.abs(forgetting.theta - changed)) < 1e-6
    assert np.max(np.abs(rls.theta - changed)) > 0.1
    with pytest.raises(ValueError, match="forgetting factor"):
        RecursiveLeastSquares(theta0, forgetting=1.5)


def test_model_family_passes_through_its_three_models_and_the_adapter_finds_the_generating_member(trained):
    """family.ModelFamily: theta(-1), theta(0), theta(1) are the three weight vectors exactly and theta is
    quadratic in alpha. FamilyAdapter (ungated): on data generated by the family member alpha = 0.4 itself (the
    trained network with those weights free-running on a record's inputs: J(0.4) = 0), the online estimate
    starts at 0 and ends within 0.02 of 0.4; on data of alpha = 0 it stays within 0.02 of 0."""
    model, (_, _, te) = trained
    theta = FlatParameters(model.net).get()
    gen = torch.Generator().manual_seed(3)
    step = 0.02 * theta.abs().mean() * torch.randn(theta.shape, generator=gen, dtype=theta.dtype)
    bend = 0.01 * theta.abs().mean() * torch.randn(theta.shape, generator=gen, dtype=theta.dtype)
    family = ModelFamily(theta - step + bend, theta, theta + step + bend)
    assert torch.equal(family.theta(0.0), theta)
    assert torch.allclose(family.theta(-1.0), theta - step + bend, atol=1e-15)
    assert torch.allclose(family.theta(1.0), theta + step + bend, atol=1e-15)
    assert torch.allclose(family.theta(0.5), theta + 0.5 * step + 0.25 * bend, atol=1e-15)

    for alpha_true in (0.4, 0.0):
        work = copy_model(model)
        FlatParameters(work.net).set(family.theta(alpha_true))
        m = work.config.max_lag
        y = np.vstack([te.driven_outputs[:m], work.free_run(te.driven_outputs[:m], te.inputs)])
        FlatParameters(work.net).set(theta)
        adapter = FamilyAdapter(work, family, settings=FamilySettings(gated=False))
        for k in range(len(y)):
            adapter.observe_pair(y[k], te.inputs[k - 1] if k else np.zeros(work.n_s))
        print("alpha true", alpha_true, "estimated", adapter.alpha, "updates", adapter.updates)
        assert adapter.updates >= 10 and abs(adapter.alpha - alpha_true) < 0.02, adapter.alpha
        assert torch.allclose(FlatParameters(work.net).get(), family.theta(adapter.alpha))


def test_output_layer_rls_recovers_the_output_layer_that_generated_the_data(trained):
    """output_rls.OutputLayerRLS (ungated, lambda = 1, weak prior): on data generated by the trained network with
    another output layer (W_o, b_o perturbed), the one-step problem is exactly linear in the output layer, so the
    adapter ends at the generating output layer (to 1e-6) and writes it into the network."""
    model, (_, _, te) = trained
    truth = copy_model(model)
    gen = torch.Generator().manual_seed(5)
    with torch.no_grad():
        truth.net.out.weight.mul_(1 + 0.05 * torch.randn(truth.net.out.weight.shape, generator=gen, dtype=DTYPE))
        truth.net.out.bias.add_(0.05 * torch.randn(truth.net.out.bias.shape, generator=gen, dtype=DTYPE))
    m, n = truth.config.max_lag, 400
    y = np.vstack([te.driven_outputs[:m], truth.free_run(te.driven_outputs[:m], te.inputs[:n])])
    work = copy_model(model)
    adapter = OutputLayerRLS(work, settings=OutputRLSSettings(gated=False, forgetting=1.0, delta=1e-8, max_trace=None))
    for k in range(n):
        adapter.observe_pair(y[k], te.inputs[k - 1] if k else np.zeros(work.n_s))
    assert adapter.updates == n - m
    np.testing.assert_allclose(work.net.out.weight.detach().numpy(), truth.net.out.weight.detach().numpy(), atol=1e-6)
    np.testing.assert_allclose(work.net.out.bias.detach().numpy(), truth.net.out.bias.detach().numpy(), atol=1e-6)
    assert torch.equal(work.net.hidden.weight, model.net.hidden.weight)


def test_pair_window_and_every_adapter_state_round_trips(trained, discriminator):
    """window.PairWindow: after sample t the newest row holds y(t) with S unknown (0) and the row before it
    (y(t-1), S(t-1)); `complete` gives the rows with known S. Each adapter (windowed LM, model family, output-layer
    RLS) keeps its pairs in one PairWindow and restores it with its state: after set_state the same pairs give the
    same window, counters and adapted weights (to round-off) as the run that was not interrupted."""
    from flexsat.controllers.narx.window import PairWindow

    w = PairWindow(4, 2, 1)
    for k in range(1, 4):
        w.push(np.array([k, -k]), np.array([10.0 * (k - 1)]))
    assert w.count == 3 and not w.full
    np.testing.assert_array_equal(w.y[-3:], [[1, -1], [2, -2], [3, -3]])
    np.testing.assert_array_equal(w.s[-3:, 0], [10.0, 20.0, 0.0])
    yc, sc = w.complete()
    np.testing.assert_array_equal(yc, [[1, -1], [2, -2]])
    np.testing.assert_array_equal(sc[:, 0], [10.0, 20.0])
    with pytest.raises(ValueError, match="pair window state"):
        PairWindow(5, 2, 1).set_state(w.get_state())

    model, (_, _, te) = trained
    disc, mean, std, _ = discriminator
    theta = FlatParameters(model.net).get()
    family = ModelFamily(0.98 * theta, theta, 1.02 * theta)

    def adapters():
        yield "nnd", lambda m: OnlineAdapter(m, disc, mean, std, NNDSettings(window=120, update_interval=20,
                                                                                   threshold=0.0))
        yield "family", lambda m: FamilyAdapter(m, family, settings=FamilySettings(window=120, min_samples=60,
                                                                                   update_interval=20, gated=False))
        yield "rls", lambda m: OutputLayerRLS(m, settings=OutputRLSSettings(gated=False))

    pairs = [(te.outputs[k], te.inputs[k - 1] if k else np.zeros(model.n_s)) for k in range(260)]
    for name, make in adapters():
        a, b = make(copy_model(model)), make(copy_model(model))
        assert isinstance(a.window, PairWindow), name
        for y, s in pairs[:150]:
            a.observe_pair(y, s)
        state = a.get_state()
        b.set_state(state)
        for y, s in pairs[150:]:
            a.observe_pair(y, s)
            b.observe_pair(y, s)
        assert a.updates == b.updates, (name, a.updates, b.updates)
        assert (a.mu != a.settings.mu and a.mu == b.mu) if name == "nnd" else a.updates >= 1, name   # it updated
        assert a.window.count == b.window.count == 260, name
        np.testing.assert_array_equal(a.window.y, b.window.y)
        np.testing.assert_array_equal(a.window.s, b.window.s)
        # equal to round-off: a restored copy of an array may take other SIMD paths in BLAS (measured 4e-16)
        assert torch.allclose(FlatParameters(a.model.net).get(), FlatParameters(b.model.net).get(), rtol=0,
                              atol=1e-12), name


# --- closed loop ---------------------------------------------------------------------------------------------
def closed_loop_tips(plant_params, controller, duration):
    """Tip deflections (samples x beams) [m] of a closed loop on the ROM under the paper's disturbances
    (closed_loop.paper_disturbances: 10 N and -15 N tip impulses at 0.1 s and half time, random vibration std 0.1 N /
    5 Hz at both tips, seeds 11 / 12) with sensor noise (seed 1); not the seeds of the design's own check."""
    return paper_closed_loop_tips(plant_params, controller, duration)


def closed_loop_rms(plant_params, controller, duration):
    """The headline RMS tip (core.metrics.tip_rms: worst beam) [m] of closed_loop_tips."""
    return metrics.tip_rms(closed_loop_tips(plant_params, controller, duration))


@pytest.mark.validation
def test_closed_loop_nominal_narx_beats_pd(trained_long, params):
    """Nominal plant: the NARX inverse (no adaptation) damps better than the swept-best PD (SWEPT_BEST_PD).
    Measured (30 s, 200 s training record): RMS tip 5.24 / 5.11 mm (beam 1 / 2) against PD 5.55 / 5.43 mm
    (ratio 0.944, bound 0.97), open loop 13.4 mm. Reduced (10 s, 100 s training record) the advantage is not
    there: NARX 9.45 mm against PD 7.81 mm (mean of both beams); the reduced form checks only that the NARX
    damps against open loop (measured 9.45 / 13.36 mm = 0.71, bound 0.85)."""
    model, _ = trained_long
    duration = 10.0 if REDUCED else 30.0
    pd = closed_loop_rms(params, PDController(params, SWEPT_BEST_PD), duration)
    narx = closed_loop_rms(params, NARXController(params, copy_model(model), CLOSED_LOOP_INVERSE), duration)
    if REDUCED:
        open_loop = closed_loop_rms(params, PDController(params, PDGains(0.0, 0.0, SWEPT_BEST_PD.attitude_kp,
                                                                          SWEPT_BEST_PD.attitude_kd)), duration)
        print(json.dumps({"open_rms_tip_m": open_loop, "pd_rms_tip_m": pd, "narx_fixed_rms_tip_m": narx}))
        assert narx < 0.85 * open_loop, (narx, open_loop)
    else:
        print(json.dumps({"pd_rms_tip_m": pd, "narx_fixed_rms_tip_m": narx}))
        assert narx < 0.97 * pd, (narx, pd)


def late_rms(plant_params, controller, duration):
    """(RMS tip over the whole run, over its second half: after the adaptation period) [m], worst beam, of
    closed_loop_tips (the -15 N impulse at half time falls into the second half)."""
    tips = closed_loop_tips(plant_params, controller, duration)
    return metrics.tip_rms(tips), metrics.tip_rms(tips[len(tips) // 2:])


@pytest.fixture(scope="module")
def uncertainty_runs(tmp_path_factory):
    """The shipped default design (design.design_controller, seed 1: the validation's) on the ROM with beam
    stiffness x0.8 (model uncertainty, outside the design's training plants x0.75 / x1 / x1.25 for the NARX
    and its family): frozen, family-adaptive (the FMU's default), the swept-best PD and the Pareto PD, same
    disturbances and seed; the adaptive controller also on the nominal plant."""
    from flexsat.controllers.narx.design import design_controller
    from flexsat.controllers.narx.family import load_family
    from flexsat.controllers.narx.nnd import load_discriminator

    params = default_params()
    design = design_controller(params, tmp_path_factory.mktemp("narx_design"), seed=1)
    disc, mean, std, _ = load_discriminator(design.discriminator_file)
    family = load_family(design.discriminator_file)
    duration = 30.0              # also reduced: in 20 s the family's gain is not there yet (docs/narx.md)
    perturbed = stiffness(params, 0.8)

    def adaptive():
        model = NARXModel.load(design.model_file)
        return NARXController(params, model, CLOSED_LOOP_INVERSE, adapter=FamilyAdapter(model, family, disc, mean, std))

    runs = {"frozen": late_rms(perturbed, NARXController(params, NARXModel.load(design.model_file),
                                                         CLOSED_LOOP_INVERSE), duration),
            "pd": late_rms(perturbed, PDController(params, SWEPT_BEST_PD), duration),
            "pd_pareto": late_rms(perturbed, PDController(params, PARETO_PD), duration)}
    on_perturbed, on_nominal = adaptive(), adaptive()
    runs["adaptive"] = late_rms(perturbed, on_perturbed, duration)
    runs["nominal_adaptive"] = late_rms(params, on_nominal, duration)
    runs["alpha"], runs["moves"] = on_perturbed.adapter.alpha, on_perturbed.adapter.moves
    runs["nominal_moves"] = on_nominal.adapter.moves
    print(json.dumps(runs))
    return runs


ADAPTATION_MARGIN = 0.02      # the adaptive RMS tip after adaptation must be at least 2 % below the frozen one


@pytest.mark.validation
def test_family_adaptation_identifies_the_softer_plant_and_holds_on_the_nominal_one(uncertainty_runs):
    """Stiffness x0.8 plant, the shipped design (seed 1), 30 s: the family adaptation (family.py) moves alpha
    towards the softer end of its family (alpha < -0.3; measured -0.71, and -0.68 to -0.74 over four disturbance
    realisations, docs/narx.md), and on the nominal plant the closed-loop evidence stays below the margin, so alpha
    never moves there (the adaptive controller is the frozen one)."""
    r = uncertainty_runs
    assert r["moves"] >= 1 and r["alpha"] < -0.3, r
    assert r["nominal_moves"] == 0, r


@pytest.mark.validation
@pytest.mark.xfail(strict=True, reason="the NARX inverse's own family adaptation identifies the softer plant but "
                   "damps it 4.2 % worse than frozen on the shipped design (docs/narx.md, 'Why, measured on the "
                   "shipped design'); the adaptation that earns its name is the adaptive NMPC's "
                   "(tests/test_adaptive_nmpc.py)")
def test_adaptive_narx_damps_the_perturbed_rom_better_than_frozen(uncertainty_runs):
    """Issue 16's requirement applied to the NARX inverse's own adaptation: over the second half of the run (after
    its adaptation period) on the stiffness x0.8 plant, the RMS tip of the adaptive controller at least
    ADAPTATION_MARGIN below that of the same design frozen, same run and seed. (The requirement is met by the
    adaptive NMPC, with the likelihood and with this design's family as its identifier:
    tests/test_adaptive_nmpc.py.) It does not hold on the shipped design (the closed-loop check's record 1, init 1):
    frozen 8.74 mm, adaptive 9.11 mm (+4.2 %), alpha -0.71. Measured why (docs/narx.md, "Why, measured on the
    shipped design"): no fixed family member but a narrow band around alpha -0.3 damps this run better than
    frozen; over four disturbance realisations the adaptation's late ratio is 0.98-1.04, mean 1.015; the frozen
    design's late RMS moves by -2.5 % to +1.0 % when its weights are perturbed by 1e-6 relative; the design-time
    check of the members on their bound plants accepts them as they are. Strict: the day it passes, this
    docstring and docs/narx.md must change. (On the earlier design, which did not damp the
    nominal ROM in 30 s runs, the same test passed: frozen 9.24 mm, adaptive 8.91 mm.)"""
    r = uncertainty_runs
    assert r["adaptive"][1] < (1 - ADAPTATION_MARGIN) * r["frozen"][1], (r["adaptive"][1], r["frozen"][1])


@pytest.mark.validation
def test_paper_claim_adaptive_narx_beats_pd_under_uncertainty_does_not_hold(uncertainty_runs):
    """The paper's claim, tested as stated: plant with beam stiffness x0.8, the paper's disturbances, 30 s; the
    adaptive NARX-NND's RMS tip (whole run) below the PD's. It does not hold, against either PD, and the test
    asserts the measured ordering rather than an expected failure: a strict xfail passes for any way the claim
    fails, this fails when the ordering changes, and then docs/narx.md must change with it. The adaptation having
    acted is asserted too, so a run in which adaptive and frozen cannot differ fails. Measured (docs/narx.md, the
    shipped seed-1 design): swept-best PD 6.18 mm < Pareto PD 6.75 mm < NARX frozen 7.07 mm, adaptive 7.33 mm
    (alpha -0.71, one move)."""
    r = uncertainty_runs
    assert r["moves"] >= 1 and r["adaptive"] != r["frozen"], "the adaptation did not act"
    assert r["pd"][0] < r["pd_pareto"][0] < r["adaptive"][0], r        # the claim does not hold (measured)
    assert r["pd_pareto"][0] < r["frozen"][0], r


# --- FMU ---------------------------------------------------------------------------------------------------
def test_narx_fmu_matches_the_block_and_rolls_back(trained, discriminator, params, tmp_path):
    """The narx_controller FMU (model, discriminator and model family in its resources) under fmpy: the same
    commands as the in-process family-adaptive controller for the same measurements, and get/set FMU state
    restores lag buffers and the adaptation state (identical commands after a rollback)."""
    from flexsat.fmus.build import build_fmu
    from flexsat.controllers.narx.nnd import save_discriminator
    from tests.test_fmus import Instance

    model, (_, _, te) = trained
    disc, mean, std, _ = discriminator
    theta = FlatParameters(model.net).get()
    family = ModelFamily(0.99 * theta, theta, 1.01 * theta)
    files = {"narx_model.pt": model.save(tmp_path / "m.pt"),
             "narx_nnd.pt": save_discriminator(tmp_path / "d.pt", disc, mean, std, NNDSettings(), family.as_tensors())}
    fmu = build_fmu("narx_controller", tmp_path / "fmu", params, resources=files)
    from fmpy import read_model_description          # a fixed-step block: the master must not halve its steps
    assert read_model_description(str(fmu)).coSimulation.canHandleVariableCommunicationStepSize is False
    inst = Instance(fmu, "narx", tmp=tmp_path / "x")
    ref_model = copy_model(model)
    ref = NARXController(params, ref_model, CLOSED_LOOP_INVERSE,
                         adapter=FamilyAdapter(ref_model, family, disc, mean, std))
    meas = np.zeros((40, len(inst.inputs)))
    meas[:, :6] = te.outputs[:40]
    meas[:, 6] = 1.0
    rows = []
    for k in range(40):
        inst.set(ref.input_names, meas[k])
        inst.slave.doStep(k * 0.01, 0.01)
        rows.append(inst.get(ref.output_names))
    expected = [ref.step(k * 0.01, 0.01, meas[k]).copy() for k in range(40)]
    np.testing.assert_allclose(rows, expected, rtol=0, atol=1e-9)
    assert np.any(np.abs(np.array(rows)[:, :6]) > 1.0)

    saved = inst.slave.getFMUstate()
    def run():
        out = []
        for k in range(40, 45):
            inst.set(ref.input_names, meas[k - 40] * 0.5)
            inst.slave.doStep(k * 0.01, 0.01)
            out.append(inst.get(ref.output_names))
        return np.array(out)
    first = run()
    inst.slave.setFMUstate(saved)
    np.testing.assert_array_equal(run(), first)
    inst.slave.freeFMUstate(saved)
    inst.close()


# --- CLI -----------------------------------------------------------------------------------------------------
def test_cli_collect_train_evaluate(tmp_path, capsys):
    data, model = tmp_path / "d.npz", tmp_path / "m.pt"
    assert main(["narx", "collect", "--out", str(data), "--duration", "6", "--seed", "4"]) == 0
    assert main(["narx", "train", "--data", str(data), "--out", str(model), "--epochs", "3", "--horizon", "5"]) == 0
    capsys.readouterr()
    assert main(["narx", "evaluate", "--model", str(model), "--data", str(data), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["free_run_nrmse"]) == 6 and out["one_step_mse"] > 0
    assert main(["narx", "train", "--data", str(tmp_path / "none.npz"), "--out", str(model)]) == 2
    assert "no such dataset" in capsys.readouterr().err


# --- default design ------------------------------------------------------------------------------------------
def test_default_design_is_deterministic_and_writes_the_fmu_resources(params, tmp_path):
    """design.design_controller (the validation's NARX) on a tiny budget, twice with one seed: identical
    weights and discriminator; another seed gives other weights; the files load as model and discriminator."""
    from flexsat.controllers.narx.design import DesignSettings, closed_loop_check, design_controller
    from flexsat.controllers.narx.family import load_family
    from flexsat.controllers.narx.nnd import load_discriminator

    tiny = DesignSettings(duration=6.0, one_step_epochs=3, multistep_horizon=5, multistep_epochs=2,
                          mismatch_duration=4.0, family_horizon=5, family_epochs=1, check_duration=1.0,
                          check_realizations=2)
    runs = [design_controller(params, tmp_path / name, seed, tiny) for name, seed in (("a", 4), ("b", 4), ("c", 5))]
    nets = [NARXModel.load(r.model_file).net.state_dict() for r in runs]
    discs = [load_discriminator(r.discriminator_file)[0].state_dict() for r in runs]
    assert all(torch.equal(nets[0][k], nets[1][k]) for k in nets[0])
    assert all(torch.equal(discs[0][k], discs[1][k]) for k in discs[0])
    assert not all(torch.equal(nets[0][k], nets[2][k]) for k in nets[0])
    assert len(runs[0].metrics["free_run_nrmse"]) == 6
    written = json.loads((tmp_path / "a" / "narx_design.json").read_text())
    assert written["seed"] == 4
    # selection among candidates on their own records and initialisations by the closed-loop check (design.py)
    cands = written["candidates"]
    assert len(cands) == tiny.candidates == 2 and [(c["record_seed"], c["init_seed"]) for c in cands] == [(4, 4),
                                                                                                      (1004, 1004)]
    checks = [c["closed_loop_check_rms_tip_m"] for c in cands]
    assert written["selected_init_seed"] == cands[int(np.nanargmin(checks))]["init_seed"]
    assert written["selected_record_seed"] == cands[int(np.nanargmin(checks))]["record_seed"]
    assert NARXModel.load(runs[0].model_file).config.seed == written["selected_init_seed"]
    # the check is the frozen design's RMS tip on the nominal ROM under the paper's disturbances, seeds of the design
    chosen = NARXModel.load(runs[0].model_file)
    # (the worst of two realisations; realisation j uses the seeds of realisation 0 of the design seed + 10 j)
    one, two = closed_loop_check(params, chosen, 1.0, 4, 1), closed_loop_check(params, chosen, 1.0, 14, 1)
    assert max(one, two) == min(checks) > 0 and one != two
    assert np.isfinite(checks).all() and checks[0] != checks[1]
    family = load_family(runs[0].discriminator_file)
    assert torch.equal(family.theta(0.0), FlatParameters(NARXModel.load(runs[0].model_file).net).get())
    with pytest.raises(ValueError, match="mismatch_stiffness"):
        design_controller(params, tmp_path / "d", 4, dataclasses.replace(tiny, mismatch_stiffness=[0.9]))
