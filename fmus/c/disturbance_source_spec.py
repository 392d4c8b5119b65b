"""The scenario's disturbance sources on one input port as a C FMU (fmus/c/disturbance_source.c, built by
fmus/c/build.py), so that an exported system (cosim/ssp/write.py) carries its disturbance to any importer.

    build_disturbance_source(sources, out_dir, output="beam1.force1", unit="N", stop_time=10.0) -> Path

`sources` are plant/disturbances.py objects (all on the port the FMU drives); the FMU's one output, named
`output` (the input it drives, so that `from = "src"`, `to = "plant"` connects it by name), is their sum. Each
source k appears as `source{k}.FIELD` variables: the fields a user may change without a rebuild are parameters
(impulse: amplitude, start, duration; sine: amplitude, frequency, start; random: std, start), start values the
scenario's; the rest are constants. The waveform has one definition, the Python one: impulse and sine are
evaluated in C with the same operations in the same order (bit-identical on the same libm). A random source's
samples are linear in its std, x[n] = (std / taps_norm) u[n] (plant/disturbances.py RandomVibration): the
filtered unit noise u[n] of `RandomVibration.unit_samples` is generated at build time and compiled into the
FMU, for t up to `stop_time` [s], with taps_norm, and the C model forms std / taps_norm and the product as
Python does (bit for bit). The band, the sample time and the seed stay constants: the FIR design depends on
band and sample time, and the white noise is numpy's generator stream of the seed; neither is linear, and
neither is reproduced in C.
`KIND_CODES` lists the kinds the C model evaluates; tests/test_disturbance_fmu.py requires one for every kind
of `plant.disturbances.KINDS`.
"""
from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

from flexsat.plant.disturbances import TIME_EPS, Impulse, RandomVibration, Sinusoid

from .build import ModelSpec, Variable, _c_number, build_c_fmu

KIND_CODES = {Impulse.kind: 1, Sinusoid.kind: 2, RandomVibration.kind: 3}   # enum SourceKind
SETTABLE = {Impulse.kind: ("amplitude", "start", "duration"), Sinusoid.kind: ("amplitude", "frequency", "start"),
            RandomVibration.kind: ("std", "start")}
FIELD_UNITS = {"start": "s", "duration": "s", "frequency": "Hz", "bandwidth": "Hz", "sample_time": "s"}
MINIMA = {"frequency": 0.0, "duration": 0.0, "std": 0.0}
STATIC_SOURCES = ("flexsat_fmi2.c", "flexsat_fmi2.h", "disturbance_source.c", "disturbance_source.h")


class DisturbanceFMUError(ValueError):
    """Sources that the C FMU cannot represent; the message names the source."""


def sample_count(source: RandomVibration, stop_time: float) -> int:
    """How many samples x[0..] a random source needs to cover t <= stop_time [s] (at least one)."""
    last = math.floor((stop_time - source.start) / source.sample_time + TIME_EPS)
    if source.duration is not None:
        last = min(last, math.floor(source.duration / source.sample_time + TIME_EPS))
    return max(1, int(last) + 1)


def disturbance_source_spec(sources: list, output: str, unit: str | None, stop_time: float) -> ModelSpec:
    """The ModelSpec of the FMU summing `sources` into the output `output` [unit], random samples to
    `stop_time` [s]."""
    if not sources:
        raise DisturbanceFMUError("a disturbance source FMU needs at least one source")
    variables = [Variable(output, "Real", "output", 0.0, "the sum of the disturbance sources "
                          f"({', '.join(s.kind for s in sources)}) on {output}", unit, discrete=True)]
    entries, table = [], []
    for k, source in enumerate(sources, start=1):
        if source.kind not in KIND_CODES:
            raise DisturbanceFMUError(f"source {k} on {source.port}: kind {source.kind!r} has no C evaluation "
                                      f"(fmus/c/disturbance_source.c evaluates {sorted(KIND_CODES)})")
        refs = []
        for name in _fields(source):
            value = getattr(source, name)
            if value is None:
                continue
            settable = name in SETTABLE[source.kind]
            what = f"{source.kind} source {k}: {name}" + ("" if settable else " (fixed at build time)")
            if isinstance(value, int) and not isinstance(value, bool):
                variables.append(Variable(f"source{k}.{name}", "Integer", "constant", value, what))
                continue
            field_unit = unit if name in ("amplitude", "std") else FIELD_UNITS.get(name)
            if settable:
                refs.append(len([v for v in variables if v.type == "Real"]))
            variables.append(Variable(f"source{k}.{name}", "Real", "parameter" if settable else "constant",
                                      float(value), what, field_unit, minimum=MINIMA.get(name) if settable else None))
        entry = {"kind": KIND_CODES[source.kind], "vr": refs + [0] * (3 - len(refs)), "bounded": 0,
                 "sample_time": 0.0, "duration": 0.0, "taps_norm": 1.0, "first": 0, "count": 0}
        if isinstance(source, RandomVibration):
            samples = source.unit_samples(sample_count(source, stop_time))
            entry.update(bounded=int(source.duration is not None), sample_time=source.sample_time,
                         duration=source.duration or 0.0, taps_norm=source.taps_norm, first=len(table),
                         count=len(samples))
            table += [float(x) for x in samples]
            variables.append(Variable(f"source{k}.samples", "Integer", "constant", len(samples),
                                      f"random source {k}: samples tabulated (to t = {stop_time:g} s)"))
        entries.append(entry)
    return ModelSpec(
        identifier="disturbance_source",
        description=f"flexsat disturbance sources on {output} (plant/disturbances.py), C",
        sources=STATIC_SOURCES, generated={"disturbance_data.c": _data_source(entries, table)},
        variables=variables, defines=dict(N_SOURCES=len(sources), N_TABLE=max(1, len(table)), VR_OUTPUT=0),
        model_header="disturbance_source.h")


def _fields(source) -> list[str]:
    """The source's scenario fields after `port`, in declaration order."""
    return [f.name for f in fields(source) if f.name != "port"]


def _data_source(entries: list[dict], table: list[float]) -> str:
    lines = ["/* Generated by flexsat (fmus/c/disturbance_source_spec.py): the sources and the random sources' unit "
             "samples u[n]. */",
             '#include "flexsat_fmi2.h"', "", "const SourceSpec SOURCES[N_SOURCES] = {"]
    for e in entries:
        lines.append(f"    {{{e['kind']}, {{{', '.join(map(str, e['vr']))}}}, {e['bounded']}, "
                     f"{_c_number(e['sample_time'])}, {_c_number(e['duration'])}, {_c_number(e['taps_norm'])}, "
                     f"{e['first']}ul, {e['count']}ul}},")
    lines.append("};")
    values = [_c_number(x) for x in table] or ["0.0"]
    lines.append("const double TABLE[N_TABLE] = {")
    lines += ["    " + ", ".join(values[k:k + 4]) + "," for k in range(0, len(values), 4)]
    lines += ["};", ""]
    return "\n".join(lines)


def build_disturbance_source(sources: list, out_dir, output: str, unit: str | None, stop_time: float,
                             **options) -> Path:
    """Build the FMU of `sources` (see the module doc) into out_dir/disturbance_source.fmu."""
    return build_c_fmu(disturbance_source_spec(sources, output, unit, stop_time), out_dir, **options)
