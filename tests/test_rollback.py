"""Every block of the project rolls back exactly: after set_state(get_state()) the outputs and every later step
are bit for bit those that followed the save (core/block.py), also through pickle (the FMUs serialise states)
and when one saved state is restored twice. A block that declares no state cannot be instantiated."""
import importlib
import inspect
import pickle
import pkgutil

import numpy as np
import pytest

import flexsat
from flexsat.core import ports
from flexsat.core.block import Block

DT = 0.01


def _concrete_blocks() -> set[type]:
    """Every concrete Block subclass defined in the package (all modules imported)."""
    for layer in flexsat.LAYERS[:3]:                       # core, plant, controllers: where blocks live
        package = importlib.import_module(f"flexsat.{layer}")
        for info in pkgutil.walk_packages(package.__path__, f"flexsat.{layer}."):
            importlib.import_module(info.name)
    found, todo = set(), [Block]
    while todo:
        cls = todo.pop()
        for sub in cls.__subclasses__():
            todo.append(sub)
            if not inspect.isabstract(sub) and sub.__module__.startswith("flexsat."):
                found.add(sub)
    return found


def _narx(params, adaptive: bool):
    """A NARX controller on an untrained network (its state is what matters here); adaptive: a discriminator
    that always flags a mismatch and a short window, so weight updates and dither happen within the test."""
    import torch

    from flexsat.controllers.narx.controller import NARXController
    from flexsat.controllers.narx.model import NARXConfig, NARXModel, Normalizer
    from flexsat.controllers.narx.nnd import Discriminator, NNDSettings, OnlineAdapter

    n = params.n_patches
    sensors = [ports.sensor(i + 1, j + 1) for i, j, _ in params.patches()]
    model = NARXModel(NARXConfig(output_names=sensors, input_names=[ports.voltage(i + 1, j + 1)
                                                                    for i, j, _ in params.patches()]),
                      Normalizer(np.zeros(n), np.full(n, 0.5), np.zeros(n), np.full(n, 50.0)))
    if not adaptive:
        return NARXController(params, model)
    torch.manual_seed(0)
    disc = Discriminator(2 * n, 4)
    with torch.no_grad():
        disc.out.bias.fill_(20.0)                          # p ~ 1: always "mismatch"
    nnd = NNDSettings(window=10, check_horizon=5, check_interval=2, update_interval=5, update_horizon=5,
                      update_stride=2, dither=5.0, dither_hold=2, ridge=0.0)
    return NARXController(params, model, adapter=OnlineAdapter(model, disc, np.zeros(2 * n), np.ones(2 * n), nnd))


def _narx_family(params, margin: float = 1.0):
    """A NARX controller adapting along a model family (controllers/narx/family.py) of perturbed untrained
    weights, ungated, with a short window, so that alpha moves within the test (margin: FamilySettings')."""
    import torch

    from flexsat.controllers.narx.controller import NARXController
    from flexsat.controllers.narx.family import FamilyAdapter, FamilySettings, ModelFamily
    from flexsat.controllers.narx.lm import FlatParameters

    model = _narx(params, adaptive=False).model
    theta = FlatParameters(model.net).get()
    step = 0.05 * torch.randn(theta.shape, generator=torch.Generator().manual_seed(1), dtype=theta.dtype)
    family = ModelFamily(theta - step, theta, theta + step)
    settings = FamilySettings(window=12, min_samples=8, horizon=3, stride=2, update_interval=3, gated=False,
                              margin=margin)
    return NARXController(params, model, adapter=FamilyAdapter(model, family, settings=settings))


def _adaptive_nmpc(params, narx_identifier: bool = False):
    """The adaptive NMPC on a bank of two candidates that switches within the test (acting first with the x0.5
    candidate, which these inputs do not favour; the likelihood with a short memory and a small margin from t = 0),
    or with an ungated NARX family of untrained weights, moving on any evidence, as its identifier."""
    from flexsat.controllers.adaptive_nmpc import AdaptationSettings, AdaptiveNMPC
    from flexsat.controllers.narx.identifier import NARXFamilyIdentifier

    settings = AdaptationSettings(candidates=(0.5, 1.0), nominal=0.5, accepted=(0.5, 1.0), memory=0.05,
                                  switch_margin=0.5, start_time=0.0)
    identifier = None
    if narx_identifier:
        def identifier(factors):
            return NARXFamilyIdentifier(_narx_family(params, margin=0.0).adapter, factors)
    return AdaptiveNMPC(params, adaptation=settings, identifier=identifier)


def _factories():
    from flexsat.controllers.adaptive_nmpc import AdaptiveNMPC
    from flexsat.controllers.narx.controller import NARXController
    from flexsat.controllers.nmpc import NMPCController
    from flexsat.controllers.lqg import LQGController
    from flexsat.controllers.pd import PDController
    from flexsat.controllers.ppf import PPFController
    from flexsat.plant.rom_plant import ROMPlant
    from flexsat.plant.truth import TruthPlant

    return {
        ROMPlant: [("rom", lambda p: ROMPlant(p, seed=4))],
        TruthPlant: [("truth planar", lambda p: TruthPlant(p, seed=4)),
                     ("truth 3d", lambda p: TruthPlant(p, elements_per_beam=4, seed=4, configuration="3d"))],
        PDController: [("pd", lambda p: PDController(p))],
        PPFController: [("ppf", lambda p: PPFController(p))],
        LQGController: [("lqg", lambda p: LQGController(p))],
        NMPCController: [("nmpc", lambda p: NMPCController(p))],
        AdaptiveNMPC: [("adaptive nmpc", _adaptive_nmpc),
                       ("adaptive nmpc, NARX identifier", lambda p: _adaptive_nmpc(p, narx_identifier=True))],
        NARXController: [("narx", lambda p: _narx(p, adaptive=False)), ("narx adaptive", lambda p: _narx(p, True)),
                         ("narx family-adaptive", _narx_family)],
    }


def test_every_block_of_the_project_has_a_rollback_case():
    assert _concrete_blocks() == set(_factories()), "a new Block needs a case in tests/test_rollback.py"


def _inputs(block, n, seed=0) -> np.ndarray:
    """n input vectors that move the block: plants get PZT voltages, wheel torques and forces; controllers
    measurements of a vibrating, slowly turning satellite (unit quaternion)."""
    rng = np.random.default_rng(seed)
    names = block.input_names
    u = np.zeros((n, len(names)))
    t = np.arange(n) * DT
    for k, name in enumerate(names):
        if name.endswith(".voltage"):
            u[:, k] = 60.0 * np.sin(2 * np.pi * (2.0 + k) * t) + rng.normal(0, 5.0, n)
        elif name.endswith(".sensor"):
            u[:, k] = 0.8 * np.sin(2 * np.pi * (1.7 + 0.3 * k) * t) + rng.normal(0, 0.05, n)
        elif "force" in name:
            u[:, k] = np.where((t > 0.02) & (t < 0.05), 8.0, 0.0) + rng.normal(0, 0.5, n)
        elif "torque" in name:
            u[:, k] = 0.02 * np.sin(2 * np.pi * t)
        elif name.startswith("hub.rate"):
            u[:, k] = 0.01 * np.cos(2 * np.pi * t) + rng.normal(0, 1e-4, n)
    q = [names.index(f"hub.q{i}") for i in range(4)] if "hub.q0" in names else []
    if q:
        angle = 0.02 * np.sin(np.pi * t)
        u[:, q[0]], u[:, q[3]] = np.cos(angle / 2), np.sin(angle / 2)
    return u


CASES = [(name, make) for cases in _factories().values() for name, make in cases]


@pytest.mark.parametrize("name, make", CASES, ids=[c[0] for c in CASES])
def test_block_rolls_back_bit_for_bit(name, make, params):
    block = make(params)
    n_before, n_after = 12, 8
    u = _inputs(block, n_before + n_after)
    for k in range(n_before):
        block.step(k * DT, DT, u[k])
    saved = block.get_state()
    outputs_at_save = block.outputs().copy()
    first = np.array([block.step(k * DT, DT, u[k]).copy() for k in range(n_before, n_before + n_after)])
    assert not np.array_equal(first[0], first[-1])                     # it really moves on after the save
    for restored in (saved, pickle.loads(pickle.dumps(saved)), saved):  # also after pickling and a second time
        block.set_state(restored)
        np.testing.assert_array_equal(block.outputs(), outputs_at_save)
        again = np.array([block.step(k * DT, DT, u[k]).copy() for k in range(n_before, n_before + n_after)])
        np.testing.assert_array_equal(again, first)


def test_a_fixed_step_block_refuses_other_steps(params):
    """NARX: a discrete-time network at its sample time (Block.fixed_step): a halved step is refused by name."""
    narx = _narx(params, adaptive=False)
    assert narx.fixed_step
    with pytest.raises(ValueError, match="dt = 0.005 s.*sample time 0.01"):
        narx.step(0.0, 0.005, _inputs(narx, 1)[0])


class _Stateful(Block):
    input_names = output_names = input_units = output_units = []

    def reset(self, seed=None):
        self.x = 0.0

    def step(self, t, dt, u):
        self.x += dt
        return np.zeros(0)

    def outputs(self):
        return np.zeros(0)


def test_a_block_must_declare_its_state():
    with pytest.raises(TypeError, match="_Stateful: a Block must declare its state"):
        _Stateful()

    class Declared(_Stateful):
        _state_attributes = ("x",)

    class Stateless(_Stateful):
        _state_attributes = ()

    class HalfOverride(Declared):
        def get_state(self):
            return {}

    b = Declared()
    b.reset()
    b.step(0, 0.5, None)
    s = b.get_state()
    b.step(0, 0.5, None)
    b.set_state(s)
    assert b.x == 0.5
    Stateless()
    with pytest.raises(TypeError, match="HalfOverride: overrides get_state without set_state"):
        HalfOverride()
