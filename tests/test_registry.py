"""One declaration per plant and controller (fmus/registry.py): a toy controller registered here is found by
`flexsat build-fmus`, `flexsat run` and `flexsat validate` with no other edit."""
from __future__ import annotations

import dataclasses
import json

import pytest

from flexsat.app.cli import main
from flexsat.app.validation_config import ConfigError, config_from_dict
from flexsat.cosim.resolve import cache_key, cached_fmu
from flexsat.fmus import registry
from flexsat.fmus.build import FMUBuildError, build_fmu

TOY = registry.ControllerSpec("toy", fmu="toy_controller", slave="tests.toy_controller_fmu",
                              summary="toy rate feedback", validation_options={"gain": 0.2})


@pytest.fixture
def toy():
    registry.register(TOY)
    yield TOY
    registry.unregister("toy")


@pytest.fixture
def fmu_cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("FLEXSAT_FMU_CACHE", str(folder))
    return folder


SYSTEM = """
[system]
name = "toy-rom-impulse"
step = 0.01
stop_time = 2.0
sequence = ["ctrl", "plant"]
[fmus.plant]
fmu = "rom_plant"
[fmus.ctrl]
fmu = "toy_controller"
parameters = {{ gain = {gain} }}
[[connections]]
from = "plant"
to = "ctrl"
[[connections]]
from = "ctrl"
to = "plant"
[scenario]
[[scenario.sources]]
kind = "impulse"
to = "plant.beam1.force1"
amplitude = 10.0
"""


def test_the_shipped_declarations():
    assert list(registry.plants()) == ["rom", "truth"]
    assert {"pd", "nmpc", "narx"} <= set(registry.controllers())
    assert registry.fmu_names() == ["rom_plant", "truth_plant", "pd_controller", "nmpc_controller",
                                    "pd_pareto_controller", "ppf_controller", "lqg_controller"]
    assert set(registry.fmu_names(with_design=True)) - set(registry.fmu_names()) == {"narx_controller",
                                                                                   "adaptive_nmpc_controller"}
    for spec in registry.fmu_specs().values():
        assert spec.slave_file().is_file()
    assert registry.controller("pd").options_for_validation()["pzt_kd"] == 2.0     # the swept-best PD


def test_names_are_checked(toy):
    with pytest.raises(registry.RegistryError, match="already registered"):
        registry.register(TOY)
    with pytest.raises(registry.RegistryError, match="FMU name 'pd_controller'"):
        registry.register(registry.ControllerSpec("pd2", fmu="pd_controller", slave="x", summary=""))
    with pytest.raises(registry.RegistryError, match="design step and the resource files"):
        registry.register(registry.ControllerSpec("d", fmu="d", slave="x", summary="", design="m:f"))
    with pytest.raises(registry.RegistryError, match="unknown controller 'hinf'; known: pd, nmpc, narx, .*toy"):
        registry.controller("hinf")
    with pytest.raises(FMUBuildError, match="needs resource file"):
        build_fmu("narx_controller", "unused")


def test_a_toy_controller_is_found_by_build_fmus_run_and_validate(toy, tmp_path, fmu_cache, capsys):
    assert main(["build-fmus", "--out", str(tmp_path / "built"), "--only", "toy_controller"]) == 0
    assert (tmp_path / "built" / "toy_controller.fmu").is_file()

    system = tmp_path / "toy.toml"
    system.write_text(SYSTEM.format(gain=0.2))
    assert main(["run", str(system), "--out", str(tmp_path / "run")]) == 0
    closed = json.loads((tmp_path / "run" / "summary.json").read_text())
    system.write_text(SYSTEM.format(gain=0.0))
    assert main(["run", str(system), "--out", str(tmp_path / "run0")]) == 0
    opened = json.loads((tmp_path / "run0" / "summary.json").read_text())
    # Rate feedback damps: less RMS tip deflection of beam 1 than with the gain at 0.
    rms = lambda s: s["metrics"]["tip"]["plant.beam1.tip_deflection"]["rms_m"]  # noqa: E731
    assert rms(closed) < 0.95 * rms(opened)

    config = tmp_path / "toy_validation.toml"
    config.write_text("controllers = ['toy']\nopen_loop_duration = 0.5\nclosed_loop_duration = 1.0\n"
                      "validity_amplitudes = [5.0]\n[amplitudes]\nimpulse = [5.0, 20.0]\n")
    code = main(["validate", "--config", str(config), "--out", str(tmp_path / "validation")])
    assert code in (0, 1)
    metrics = json.loads((tmp_path / "validation" / "metrics.json").read_text())
    assert set(metrics["closed_loop"]) == {"toy"}
    assert metrics["closed_loop"]["toy"]["rom"]["reduction_percent"] > 0
    assert (tmp_path / "validation" / "fmus" / "toy" / "toy_controller.fmu").is_file()


def test_an_unregistered_controller_is_refused_by_name():
    with pytest.raises(ConfigError, match=r"controllers\[0\]: expected one of 'pd', .*found 'toy'"):
        config_from_dict({"controllers": ["toy"]})


def test_the_cache_is_keyed_by_parameters_and_seed_and_rebuilt_when_fresh(fmu_cache, params):
    first = cached_fmu("pd_controller", params)
    again = cached_fmu("pd_controller", params, seed=7)      # no design step: the seed is not part of the key
    assert not first.reused and again.reused and again.path == first.path and first.design_dir is None
    other = params.with_beam_stiffness(1.1)
    assert cache_key("pd_controller", other) != cache_key("pd_controller", params)
    assert cache_key("narx_controller", params, 0) != cache_key("narx_controller", params, 1)
    stamp = first.path.stat().st_mtime_ns
    fresh = cached_fmu("pd_controller", params, fresh=True)
    assert not fresh.reused and fresh.path.stat().st_mtime_ns != stamp


def test_validation_takes_its_fmus_from_the_cache_and_says_so(fmu_cache, tmp_path):
    """A second validation with the same sources, parameters and seed reuses every FMU and says so; `fresh`
    rebuilds them (the speed-up is measured in bench/demo_cache.py)."""
    from flexsat.app.validation import Validation
    from flexsat.app.validation_config import ValidationConfig

    config = ValidationConfig(controllers=["pd"])
    first = Validation(config, tmp_path / "a")
    first.build()
    assert first.reused == [] and first.cache_note() is None
    second = Validation(config, tmp_path / "b")
    second.build()
    assert second.reused == ["rom_plant", "truth_plant", "truth_plant (truth_perturbed)", "pd_controller"]
    assert str(fmu_cache) in second.cache_note() and "--fresh" in second.cache_note()
    assert (tmp_path / "b" / "fmus" / "pd" / "pd_controller.fmu").is_file()
    fresh = Validation(config, tmp_path / "c", fresh=True)
    fresh.build()
    assert fresh.reused == []
    other_seed = Validation(dataclasses.replace(config, seed=5), tmp_path / "d")
    other_seed.build()
    assert len(other_seed.reused) == 4        # no design step among these: the seed is a run-time option


def toy_frequencies(params, clamped: bool = False) -> list[float]:
    """A toy plant's natural frequencies [Hz]: twice as high clamped."""
    return [2.0, 5.0] if clamped else [1.0, 2.5]


def test_a_toy_plant_with_frequencies_is_a_choice_of_modes(capsys):
    toy_plant = registry.PlantSpec("toyplant", fmu="toy_plant", slave="tests.toy_controller_fmu", summary="toy",
                                   frequencies="tests.test_registry:toy_frequencies")
    registry.register(toy_plant)
    try:
        assert main(["modes", "--plant", "toyplant", "--clamped", "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["frequencies_hz"] == [2.0, 5.0]
    finally:
        registry.unregister("toyplant")
    with pytest.raises(SystemExit):
        main(["modes", "--plant", "toyplant"])               # gone with its declaration
    assert "invalid choice: 'toyplant'" in capsys.readouterr().err


def test_modes_and_the_paper_figures_come_from_the_declarations(params):
    from flexsat.plant.rom import CoupledROM

    assert registry.plant("rom").natural_frequencies(params) == list(CoupledROM(params).natural_frequencies())
    assert registry.plant("truth").configurations == ("planar", "3d")
    figures = {n: s.paper_figure for n, s in registry.controllers().items() if s.paper_figure}
    assert {n: f.plant for n, f in figures.items()} == {"nmpc": "truth", "narx": "truth_perturbed"}
    with pytest.raises(registry.RegistryError, match="no natural frequencies"):
        registry.PlantSpec("x", fmu="x", slave="x", summary="").natural_frequencies(params)
