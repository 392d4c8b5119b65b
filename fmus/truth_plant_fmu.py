"""FMU slave script: the Exudyn truth plant (plant/truth.py) with the ports of core/ports.py.

Same inputs and outputs as the ROM plant FMU; whole-state get/set restores the Exudyn solver state
(coordinates, velocities, accelerations, generalized-alpha algorithmic accelerations). Needs exudyn on the
importing machine. The module name is unique among the FMU scripts (pythonfmu#228).
"""
from flexsat.fmus import adapter
from flexsat.plant.truth import DEFAULT_TIME_STEP, TruthPlant
from flexsat.plant.truth_build3d import DEFAULT_ELEMENTS_3D
from flexsat.plant.truth_mesh import DEFAULT_ELEMENTS


class FlexsatTruthPlant(adapter.BlockSlave):
    description = ("flexsat Exudyn truth plant: planar ANCF cable beams (or, with three_d, geometrically exact "
                   "beams and a 3D hub) clamped to a rigid hub, PZT moment pairs")
    options = {
        "three_d": adapter.Option(False, description="3D configuration (full inertia tensor, 3-axis attitude)"),
        "elements_per_beam": adapter.Option(0, description="elements per beam (mesh target); 0: the "
                                            f"configuration's default ({DEFAULT_ELEMENTS} planar, "
                                            f"{DEFAULT_ELEMENTS_3D} 3D)"),
        "time_step": adapter.Option(DEFAULT_TIME_STEP, "s", "generalized-alpha step"),
        "noise": adapter.Option(True, description="add sensor noise of the parameter set to the measurements"),
        "seed": adapter.Option(0, description="seed of the sensor-noise generator"),
    }

    @staticmethod
    def make_block(params, options):
        return TruthPlant(params, elements_per_beam=options["elements_per_beam"] or None,
                          time_step=options["time_step"], noise=options["noise"], seed=options["seed"],
                          configuration="3d" if options["three_d"] else "planar")
