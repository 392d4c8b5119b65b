"""FMU slave script: the coupled ROM plant (plant/rom_plant.py) with the ports of core/ports.py.

Inputs: PZT voltages, wheel torques, external forces and torques; outputs: noisy measurements and exact
validation outputs (tip deflections, modal coordinates). The module name is unique among the FMU scripts
(pythonfmu#228: two FMUs from scripts of the same module name cannot be instantiated in one process).
"""
from flexsat.fmus import adapter
from flexsat.plant.rom_plant import DEFAULT_MAX_STEP, ROMPlant


class FlexsatRomPlant(adapter.BlockSlave):
    description = "flexsat coupled reduced-order model: free-floating hub + cantilever modes, PZT in/out"
    options = {
        "max_step": adapter.Option(DEFAULT_MAX_STEP, "s", "integrator step bound (ETDRK4)"),
        "noise": adapter.Option(True, description="add sensor noise of the parameter set to the measurements"),
        "seed": adapter.Option(0, description="seed of the sensor-noise generator"),
    }

    @staticmethod
    def make_block(params, options):
        return ROMPlant(params, max_step=options["max_step"], noise=options["noise"], seed=options["seed"])
