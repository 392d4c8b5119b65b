"""The project's plants and controllers, each declared once, with everything the tools need to use it.

    PlantSpec("rom", fmu="rom_plant", slave="flexsat.fmus.rom_plant_fmu", summary="...")
    ControllerSpec("narx", fmu="narx_controller", slave="flexsat.fmus.narx_fmu", summary="...",
                   design="flexsat.controllers.narx.design:design_files",
                   resources=("narx_model.pt", "narx_nnd.pt"), validation_options={"adaptation": True})

A declaration is read by every tool that offers the plant or controller, so adding one is adding one
declaration (`register(spec)`, or an entry in the list at the end of this module) and its FMU slave script; docs/extending.md:

    name                 the short name: `flexsat modes --plant`, `controllers = [...]` of `flexsat validate`
    fmu                  the FMU's name: `flexsat build-fmus --only`, `fmu = "pd_controller"` in a system file
    slave                the module of its pythonfmu slave script (a `flexsat.fmus.adapter.BlockSlave`)
    design               optional: "module:function", (params, out_dir, seed) -> {resource file: path},
                         the design step that must run on the design model before the FMU can be built
                         (e.g. training); the FMU is built with those files as resources
    resources            the file names the design step produces (build_fmu refuses to build without them)
    validation_options   controllers only: the FMU options `flexsat validate` runs it with: a dict, or
                         "module:attribute" naming one (e.g. the PD gains of its documented sweep)
    paper_figure         controllers only, optional: PaperFigure(plant, label, title), the paper's figure pair
                         (modal coefficients, PZT modal force) `flexsat validate` draws of it against the PD
    frequencies          plants only, optional: "module:function", (params, clamped, **options) -> natural
                         frequencies [Hz]: the plant is a choice of `flexsat modes --plant`
    configurations       plants only: the values of the plant's `configuration` option (`flexsat modes
                         --truth-config`), () if it has one only

References are "module:attribute" strings imported on first use (`load`), so reading the registry imports
neither torch nor Exudyn and `flexsat --help` stays fast. This module sits in the fmus layer because a
declaration names an FMU slave; the application layer (validation, CLI) and the master's FMU resolver
(cosim/resolve.py) read it from above.
"""
from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping


class RegistryError(KeyError):
    """An unknown or duplicate name; the message names it and lists the known ones."""

    def __str__(self) -> str:          # KeyError would quote the whole message
        return str(self.args[0])


def load(reference: str) -> Any:
    """The object named by "package.module:attribute" (imported now)."""
    module, _, attribute = reference.partition(":")
    if not attribute:
        raise RegistryError(f"reference {reference!r}: expected 'module:attribute'")
    return getattr(importlib.import_module(module), attribute)


@dataclass(frozen=True)
class Spec:
    """What plants and controllers share: the names and the FMU slave script (whose `make_block` builds the
    plant or controller class; the FMU's ports are that block's ports)."""
    name: str
    fmu: str
    slave: str
    summary: str
    design: str | None = None
    resources: tuple[str, ...] = ()

    def design_step(self) -> Callable[..., dict[str, Path]] | None:
        return load(self.design) if self.design else None

    def slave_file(self) -> Path:
        """The slave script's source file (found without importing it)."""
        spec = importlib.util.find_spec(self.slave)
        if spec is None or spec.origin is None:
            raise RegistryError(f"{self.fmu}: slave module {self.slave!r} not found")
        return Path(spec.origin)


@dataclass(frozen=True)
class PlantSpec(Spec):
    frequencies: str | None = None
    configurations: tuple[str, ...] = ()

    def natural_frequencies(self, params, clamped: bool = False, configuration: str | None = None) -> list[float]:
        """Natural frequencies [Hz] of this plant for `params` (RegistryError if it declares no `frequencies`)."""
        if self.frequencies is None:
            raise RegistryError(f"plant {self.name!r} declares no natural frequencies")
        options = {"configuration": configuration} if self.configurations and configuration else {}
        return [float(f) for f in load(self.frequencies)(params, clamped=clamped, **options)]


@dataclass(frozen=True)
class PaperFigure:
    """The paper's figure pair of a controller against the PD (the Pareto PD, `pd_pareto`, when the validation runs
    it, else the swept-best `pd`; app/validation.py PD_BASELINES): on `plant` (a closed-loop plant of `flexsat
    validate`: "rom", "truth", "truth_perturbed"), captioned `label` (e.g. "Fig. 5 / 6") and `title`."""
    plant: str
    label: str
    title: str


@dataclass(frozen=True)
class ControllerSpec(Spec):
    validation_options: Mapping[str, Any] | str = field(default_factory=dict)
    paper_figure: PaperFigure | None = None

    def options_for_validation(self) -> dict[str, Any]:
        options = self.validation_options
        return dict(load(options) if isinstance(options, str) else options)


_PLANTS: dict[str, PlantSpec] = {}
_CONTROLLERS: dict[str, ControllerSpec] = {}


def register(spec: PlantSpec | ControllerSpec) -> PlantSpec | ControllerSpec:
    """Add a plant or controller; its name and its FMU name must be new."""
    table = _PLANTS if isinstance(spec, PlantSpec) else _CONTROLLERS
    if spec.name in table:
        raise RegistryError(f"{type(spec).__name__} {spec.name!r} is already registered")
    if spec.fmu in fmu_specs():
        raise RegistryError(f"FMU name {spec.fmu!r} is already registered")
    if bool(spec.design) != bool(spec.resources):
        raise RegistryError(f"{spec.name!r}: a design step and the resource files it writes go together")
    table[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Remove plant or controller `name` (tests, plugins that are switched off)."""
    for table in (_PLANTS, _CONTROLLERS):
        if table.pop(name, None) is not None:
            return
    raise RegistryError(f"{name!r} is not registered")


def plants() -> Mapping[str, PlantSpec]:
    return MappingProxyType(_PLANTS)


def controllers() -> Mapping[str, ControllerSpec]:
    return MappingProxyType(_CONTROLLERS)


def fmu_specs() -> dict[str, PlantSpec | ControllerSpec]:
    """Every FMU of the project by FMU name: the plants' and the controllers'."""
    return {s.fmu: s for s in (*_PLANTS.values(), *_CONTROLLERS.values())}


def fmu_names(with_design: bool = False) -> list[str]:
    """FMU names: those buildable from a parameter set alone, or (with_design) also those whose design step
    (e.g. training) must run first."""
    return [name for name, spec in fmu_specs().items() if with_design or not spec.design]


def _lookup(table: Mapping[str, Spec], name: str, what: str) -> Spec:
    if name not in table:
        raise RegistryError(f"unknown {what} {name!r}; known: {', '.join(table)}")
    return table[name]


def plant(name: str) -> PlantSpec:
    return _lookup(_PLANTS, name, "plant")


def controller(name: str) -> ControllerSpec:
    return _lookup(_CONTROLLERS, name, "controller")


def fmu(name: str) -> PlantSpec | ControllerSpec:
    return _lookup(fmu_specs(), name, "FMU")


for _spec in (
    PlantSpec("rom", fmu="rom_plant", slave="flexsat.fmus.rom_plant_fmu",
              summary="coupled reduced-order model: free-floating hub and cantilever modes",
              frequencies="flexsat.plant.rom:natural_frequencies"),
    PlantSpec("truth", fmu="truth_plant", slave="flexsat.fmus.truth_plant_fmu",
              summary="Exudyn truth plant: geometrically nonlinear beams on a rigid hub (needs exudyn)",
              frequencies="flexsat.plant.truth:truth_frequencies", configurations=("planar", "3d")),
    ControllerSpec("pd", fmu="pd_controller", slave="flexsat.fmus.pd_fmu",
                   summary="PD baseline: collocated PD on each PZT, attitude PD on the wheels",
                   validation_options="flexsat.controllers.tuning:SWEPT_BEST_PD_OPTIONS"),
    ControllerSpec("nmpc", fmu="nmpc_controller", slave="flexsat.fmus.nmpc_fmu",
                   summary="LTV-MPC (the paper's NMPC) with a Kalman filter, designed on the ROM",
                   paper_figure=PaperFigure("truth", "Fig. 5 / 6", "NMPC vs PD, nominal truth plant")),
    ControllerSpec("narx", fmu="narx_controller", slave="flexsat.fmus.narx_fmu",
                   summary="NARX-NND: a NARX network trained on the ROM, inverse control, online adaptation",
                   design="flexsat.controllers.narx.design:design_files",
                   resources=("narx_model.pt", "narx_nnd.pt"),
                   # adaptation on: the family adaptation (docs/narx.md), first evaluated after 2 s
                   validation_options={"adaptation": True},
                   paper_figure=PaperFigure("truth_perturbed", "Fig. 7 / 8",
                                            "NARX-NND vs PD, perturbed truth plant (model uncertainty)")),
    ControllerSpec("pd_pareto", fmu="pd_pareto_controller", slave="flexsat.fmus.pd_pareto_fmu",
                   summary="PD tuned on its effort: lowest RMS tip on the RMS tip / RMS voltage Pareto front with at "
                           "most 10 % of samples at a voltage bound",
                   validation_options="flexsat.controllers.tuning:PARETO_PD_OPTIONS"),
    ControllerSpec("ppf", fmu="ppf_controller", slave="flexsat.fmus.ppf_fmu",
                   summary="positive position feedback per PZT patch, tuned to the ROM's first two modes"),
    ControllerSpec("lqg", fmu="lqg_controller", slave="flexsat.fmus.lqg_fmu",
                   summary="LQG: steady-state Kalman filter + LQR on the ROM (the NMPC's unconstrained limit)"),
    ControllerSpec("adaptive_nmpc", fmu="adaptive_nmpc_controller", slave="flexsat.fmus.adaptive_nmpc_fmu",
                   summary="NMPC on the most likely of a bank of beam-stiffness candidates (multiple-model adaptive "
                           "estimation, design-time checked)",
                   design="flexsat.controllers.adaptive_nmpc:design_files",
                   resources=("adaptive_nmpc_design.json",)),
):
    register(_spec)
