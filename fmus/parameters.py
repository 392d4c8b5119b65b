"""The parameter set (plant/params.py) as a flat list of FMI Real parameters, and back.

Every real number of the TOML parameter file becomes one FMI parameter named by its key path, with list
indices counted from 1 (as beam and patch numbers in plant/ports.py):

    params.hub.mass                       [hub] mass
    params.hub.inertia[1,2]               [hub] inertia[0][1]
    params.beams[1].patches[2].d31        [[beams]] 1st, [[beams.patches]] 2nd, d31

Integers and strings (number of modes, beam names, rigidity model) change the structure of the model (its
ports) and stay fixed at build time. The `disturbances` section holds scenario defaults for the master, not
properties of a block, so it is not exposed.
"""
from __future__ import annotations

from dataclasses import dataclass

from flexsat.core import params as parameters

PREFIX = "params"
EXCLUDED_SECTIONS = ("disturbances",)


@dataclass(frozen=True)
class FlatParameter:
    name: str                  # FMI variable name
    path: tuple                # keys / 0-based indices into SatelliteParams.to_dict()
    start: float


def _name(path: tuple) -> str:
    text = PREFIX
    for key in path:
        if isinstance(key, tuple):       # a row-column index of a nested list
            text += "[" + ",".join(str(k + 1) for k in key) + "]"
        elif isinstance(key, int):
            text += f"[{key + 1}]"
        else:
            text += f".{key}"
    return text


def toml_key(path: tuple) -> str:
    """The 0-based key path in the parameter file, e.g. beams[0].patches[1].d31 or hub.inertia[0][1]."""
    text = ""
    for key in path:
        if isinstance(key, tuple):
            text += "".join(f"[{k}]" for k in key)
        elif isinstance(key, int):
            text += f"[{key}]"
        else:
            text += f".{key}" if text else key
    return text


def _walk(value, path: tuple):
    if isinstance(value, bool):
        return
    if isinstance(value, float):
        yield path, value
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _walk(item, path + (key,))
    elif isinstance(value, list):
        for k, item in enumerate(value):
            if isinstance(item, list):               # matrix row: one [i,j] index
                for j, entry in enumerate(item):
                    if isinstance(entry, float):
                        yield path + ((k, j),), entry
            else:
                yield from _walk(item, path + (k,))


def flatten(p: parameters.SatelliteParams) -> list[FlatParameter]:
    """Every real parameter of `p` (outside EXCLUDED_SECTIONS) in TOML order."""
    data = {k: v for k, v in p.to_dict().items() if k not in EXCLUDED_SECTIONS}
    return [FlatParameter(_name(path), path, value) for path, value in _walk(data, ())]


def apply(p: parameters.SatelliteParams, values: dict[str, float]) -> parameters.SatelliteParams:
    """A new, validated parameter set: `p` with the flat parameters `values` (name -> value) replaced.

    Raises ParameterError naming the FMI parameter for an unknown name or a value the parameter set rejects.
    """
    flat = {f.name: f for f in flatten(p)}
    unknown = sorted(set(values) - set(flat))
    if unknown:
        raise parameters.ParameterError(f"{unknown[0]}: unknown parameter")
    data = p.to_dict()
    for name, value in values.items():
        *head, last = flat[name].path
        node = data
        for key in head:
            node = node[key]
        if isinstance(last, tuple):
            node[last[0]][last[1]] = float(value)
        else:
            node[last] = float(value)
    try:
        return parameters.from_dict(data)
    except parameters.ParameterError as exc:
        changed = ", ".join(f"{n} = {v!r}" for n, v in values.items())
        raise parameters.ParameterError(f"after setting {changed}", exc.items) from None
