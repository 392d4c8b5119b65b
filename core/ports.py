"""Names, units and order of every signal a plant or controller exchanges.

One convention for the ROM, the truth plant, the controllers, their FMUs and the reports (docs/fmus.md tabulates them with their units and directions):

    beam{i}.pzt{j}.voltage      V     input   PZT actuator voltage (command)
    hub.wheel_torque_{x,y,z}    N m   input   reaction-wheel torque on the hub, body frame (command)
    beam{i}.force{k}            N     input   external transverse point force at beam i's k-th force station
    beam{i}.distributed_load    N/m   input   amplitude p of the external transverse load p s(y) on beam i
                                              (s from the beam's `load_profile`; default uniform)
    hub.disturbance_torque_{x,y,z} N m input  external torque on the hub, body frame
    beam{i}.pzt{j}.sensor       V     output  PZT sensor voltage (with noise)
    beam{i}.tip_deflection      m     output  tip deflection in the hub frame along the beam's deflection axis
    beam{i}.mode{s}             kg^0.5 m output modal coordinate W_is (truth: projection on the mode shapes)
    hub.q{0..3}                 1     output  attitude quaternion, scalar first, body -> inertial
    hub.rate_{x,y,z}            rad/s output  body angular rate (with noise)

Beam and patch indices count from 1, in the order of the parameter set.
"""
from __future__ import annotations

from dataclasses import dataclass

from .params import SatelliteParams

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Port:
    name: str
    unit: str
    description: str


def voltage(i: int, j: int) -> str:
    return f"beam{i}.pzt{j}.voltage"


def sensor(i: int, j: int) -> str:
    return f"beam{i}.pzt{j}.sensor"


def _beam_label(params: SatelliteParams, i: int) -> str:
    return params.beams[i].name


def command_ports(params: SatelliteParams) -> list[Port]:
    """Controller outputs = plant control inputs: PZT voltages, then wheel torques."""
    ports = [Port(voltage(i + 1, j + 1), "V", f"PZT {j + 1} voltage on {_beam_label(params, i)}")
             for i, j, _ in params.patches()]
    ports += [Port(f"hub.wheel_torque_{a}", "N.m", f"reaction-wheel torque about body {a}") for a in AXES]
    return ports


def disturbance_ports(params: SatelliteParams) -> list[Port]:
    """External loads: point forces at each beam's force stations, distributed loads, hub torques."""
    ports = []
    for i, b in enumerate(params.beams):
        ports += [Port(f"beam{i + 1}.force{k + 1}", "N", f"transverse force at y = {s} m on {b.name}")
                  for k, s in enumerate(b.force_stations)]
        ports.append(Port(f"beam{i + 1}.distributed_load", "N/m", f"transverse load amplitude on {b.name}"))
    ports += [Port(f"hub.disturbance_torque_{a}", "N.m", f"external torque about body {a}") for a in AXES]
    return ports


def measurement_ports(params: SatelliteParams) -> list[Port]:
    """What a satellite measures: PZT sensors, attitude quaternion, body rate (controller inputs)."""
    ports = [Port(sensor(i + 1, j + 1), "V", f"PZT {j + 1} sensor voltage on {_beam_label(params, i)}")
             for i, j, _ in params.patches()]
    ports += [Port(f"hub.q{k}", "1", f"attitude quaternion component {k} (scalar first)") for k in range(4)]
    ports += [Port(f"hub.rate_{a}", "rad/s", f"body angular rate about {a}") for a in AXES]
    return ports


def truth_only_ports(params: SatelliteParams) -> list[Port]:
    """Outputs for validation only (not measured on a satellite): tip deflections and modal coordinates."""
    ports = [Port(f"beam{i + 1}.tip_deflection", "m", f"tip deflection of {b.name}, hub frame")
             for i, b in enumerate(params.beams)]
    ports += [Port(f"beam{i + 1}.mode{s + 1}", "kg0.5.m", f"modal coordinate {s + 1} of {b.name}")
              for i, b in enumerate(params.beams) for s in range(b.n_modes)]
    return ports


def plant_input_ports(params: SatelliteParams) -> list[Port]:
    return command_ports(params) + disturbance_ports(params)


def plant_output_ports(params: SatelliteParams) -> list[Port]:
    return measurement_ports(params) + truth_only_ports(params)


def names(ports: list[Port]) -> list[str]:
    return [p.name for p in ports]
