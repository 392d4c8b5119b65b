"""plant/rom_core.py: the compiled core and CasADi's evaluator run the same equations (plant/rom_equations.py)."""
import shutil

import numpy as np
import pytest

from flexsat.core.params import default_params
from flexsat.plant.rom import CoupledROM
from flexsat.plant.rom_core import RomCore


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed: no compiled core to compare")
def test_compiled_core_and_evaluator_agree():
    p = default_params()
    fast, slow = CoupledROM(p, compiled=True), CoupledROM(p, compiled=False)
    assert fast.core.compiled and not slow.core.compiled
    rng = np.random.default_rng(1)
    x = fast.initial_state(modal=0.01 * rng.standard_normal(fast.n_q), rate=0.1 * rng.standard_normal(3))
    x[fast.layout.modal_rate] = 0.2 * rng.standard_normal(fast.n_q)
    u, d = rng.standard_normal(fast.n_u), rng.standard_normal(fast.n_d)
    for a, b in zip(fast.linearize(x, u, d), slow.linearize(x, u, d)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())
    np.testing.assert_allclose(fast.outputs(x, u[:6]), slow.outputs(x, u[:6]), rtol=1e-13, atol=1e-15)
    xf, xs = fast.integrate(x, u, d, 0.5), slow.integrate(x, u, d, 0.5)
    np.testing.assert_allclose(xf, xs, rtol=1e-11, atol=1e-13)
    assert np.abs(xf - x).max() > 1e-3


def test_without_a_compiler_the_rom_runs_on_the_evaluator(monkeypatch):
    from flexsat.plant import rom_core
    monkeypatch.setattr(rom_core.shutil, "which", lambda name: None)
    rom = CoupledROM(default_params())
    assert not rom.core.compiled
    x = rom.integrate(rom.initial_state(modal=[0.01, 0, 0, 0, 0, 0]), np.zeros(rom.n_u), np.zeros(rom.n_d), 0.2)
    assert np.all(np.isfinite(x)) and abs(x[rom.layout.modal][0]) < 0.01
    with pytest.raises(rom_core.CoreBuildError, match="gcc"):
        RomCore(rom.dims, rom.core.p, compiled=True)


def test_step_without_operators_is_refused():
    rom = CoupledROM(default_params())
    with pytest.raises(RuntimeError, match="operators"):
        rom.core.step(rom.initial_state(), np.zeros(rom.n_u), np.zeros(rom.n_d))


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_an_unwritable_cache_keeps_the_rom_on_the_evaluator(monkeypatch, tmp_path):
    from flexsat.core import casadi_c
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    monkeypatch.setenv("FLEXSAT_CACHE", str(blocked))
    monkeypatch.setattr(RomCore, "HOT_CALLS", 0)
    rom = CoupledROM(default_params(n_modes=1))
    with pytest.warns(RuntimeWarning, match="evaluator"):
        x = rom.integrate(rom.initial_state(), np.ones(rom.n_u), np.zeros(rom.n_d), 0.05)
    assert np.all(np.isfinite(x)) and not rom.core.compiled
    assert casadi_c.cache_dir().parent == blocked


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_column_products_change_no_bit_of_the_step():
    """The generated step's matrix products walk the operators by columns (plant/rom_core.py): the pinned
    CasADi's row loop is replaced, and the step gives the same bits as CasADi's own loop."""
    from flexsat.core.casadi_c import NativeFunction, c_source, compile_source, load_library
    from flexsat.plant import rom_core
    rom = CoupledROM(default_params())
    f = rom_core.equations(rom.dims).step
    original, source = c_source([f]), rom_core.generate_source(rom.dims, ("rom_step",))
    assert rom_core._ROW_PRODUCT in original and rom_core._ROW_PRODUCT not in source
    assert rom_core._COLUMN_PRODUCT in source
    rng = np.random.default_rng(3)
    x = rom.initial_state(modal=0.01 * rng.standard_normal(rom.n_q), rate=0.1 * rng.standard_normal(3))
    x[rom.layout.modal_rate] = 0.2 * rng.standard_normal(rom.n_q)
    u, d = rng.standard_normal(rom.n_u), rng.standard_normal(rom.n_d)
    steps = []
    for text in (original, source):
        fn = NativeFunction(load_library(str(compile_source(text, "the ROM step"))), f)
        fn.bind(3, rom.core.p)
        fn.bind(4, rom.step_operators(0.01).stacked())
        steps.append(fn(x, u, d)[0])
    np.testing.assert_array_equal(steps[0], steps[1])
    assert np.abs(steps[0] - x).max() > 1e-4
