"""The disturbance source C FMU (fmus/c/disturbance_source.c): every kind of plant/disturbances.py, bit for bit
the Python definition at every communication point (the waveform has one definition), a valid and portable FMU,
bad values refused by name, random call sequences clean under ASan and UBSan."""
from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from flexsat.fmus.c.disturbance_source_spec import KIND_CODES, build_disturbance_source, sample_count
from flexsat.plant.disturbances import KINDS, DisturbanceSet, Impulse, RandomVibration, Sinusoid

from tests.c_hosts import fuzz_under_sanitizers

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="gcc is not installed: the C FMUs cannot be built (apt-get install gcc)")

PORT = "plant.beam1.force1"
CASES = {
    "impulse": [Impulse(PORT, amplitude=10.0, start=0.1, duration=0.01)],
    "impulse_off_grid": [Impulse(PORT, amplitude=-7.5, start=0.0333, duration=0.0517)],
    "sine": [Sinusoid(PORT, amplitude=0.5, frequency=1.0)],
    "sine_delayed": [Sinusoid(PORT, amplitude=0.8, frequency=1.7, start=0.25)],
    "random": [RandomVibration(PORT, std=0.1, bandwidth=5.0, sample_time=0.01, seed=7)],
    "random_bounded": [RandomVibration(PORT, std=0.3, bandwidth=2.0, sample_time=0.005, seed=3, start=0.2,
                                       duration=0.6)],
    "sum": [Impulse(PORT, amplitude=5.0, start=0.3, duration=0.1), Sinusoid(PORT, amplitude=0.2, frequency=2.0),
            RandomVibration(PORT, std=0.1, bandwidth=5.0, sample_time=0.01, seed=1)],
}
STOP = 1.5


def build(tmp_path, sources, stop_time=STOP):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)       # no mingw: linux64 only
        return build_disturbance_source(sources, tmp_path, output="beam1.force1", unit="N", stop_time=stop_time)


class Source:
    """The FMU under fmpy, its output after initialisation and after each step."""

    def __init__(self, path, parameters=None):
        md = read_model_description(str(path))
        self.variables = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="src")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in (parameters or {}).items():
            self.fmu.setReal([self.variables[name].valueReference], [value])
        self.fmu.exitInitializationMode()
        self.vr = [self.variables["beam1.force1"].valueReference]

    def output(self) -> float:
        return self.fmu.getReal(self.vr)[0]

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def run(path, steps, parameters=None):
    """(times, outputs): the output at 0 and after each step of `steps` [s], accumulated t += h as a master."""
    src = Source(path, parameters)
    try:
        t, times, values = 0.0, [0.0], [src.output()]
        for h in steps:
            src.fmu.doStep(t, h)
            t += h
            times.append(t)
            values.append(src.output())
        return times, values
    finally:
        src.close()


def test_every_kind_of_disturbance_has_a_c_evaluation():
    assert set(KIND_CODES) == set(KINDS)


@pytest.mark.parametrize("case", list(CASES))
def test_the_fmu_gives_the_python_sources_bit_for_bit(tmp_path, case):
    """On the 10 ms grid and on an irregular one (the master halves steps on rollback): exactly the value of
    plant.disturbances at every communication point, the sum in DisturbanceSet's order for several sources."""
    sources = CASES[case]
    path = build(tmp_path, sources)
    assert validate_fmu(str(path)) == []
    python = DisturbanceSet(sources)
    rng = np.random.default_rng(0)
    for steps in ([0.01] * 150, list(rng.choice([0.0025, 0.005, 0.01], size=200))):
        times, values = run(path, steps)
        expected = [python.vector(t, [PORT])[0] if len(sources) > 1 else sources[0].value(t) for t in times]
        assert values == expected, case
    assert any(v != 0.0 for v in values)


def test_settable_fields_change_the_waveform_like_the_python_source(tmp_path):
    path = build(tmp_path, CASES["sine"])
    times, values = run(path, [0.01] * 100, {"source1.amplitude": 2.0, "source1.frequency": 3.0,
                                             "source1.start": 0.05})
    assert values == [Sinusoid(PORT, amplitude=2.0, frequency=3.0, start=0.05).value(t) for t in times]
    md = read_model_description(str(build(tmp_path / "r", CASES["random"])))
    fixed = {v.name: v.variability for v in md.modelVariables if v.name.startswith("source1.")}
    assert fixed["source1.start"] == fixed["source1.std"] == "fixed"
    assert fixed["source1.seed"] == fixed["source1.bandwidth"] == fixed["source1.sample_time"] == "constant"
    assert int(next(v.start for v in md.modelVariables if v.name == "source1.samples")) == \
        sample_count(CASES["random"][0], STOP) == 151


@pytest.mark.parametrize("std", [0.25, 0.0, 1e-3 / 3])
def test_a_random_sources_std_is_a_parameter_scaled_in_c_like_the_python_source(tmp_path, std, capfd):
    """The samples are linear in std (x[n] = (std / taps_norm) u[n], plant/disturbances.py): the FMU built for
    the bounded random case (std 0.3 N), its std set without a rebuild, gives the Python source of that std bit
    for bit, on the 5 ms grid and after its duration; and it scales: twice the std, twice the samples. A
    negative std is refused by name."""
    built = CASES["random_bounded"][0]
    path = build(tmp_path, [built])
    times, values = run(path, [0.005] * 200, {"source1.std": std})
    other = RandomVibration(PORT, std=std, bandwidth=built.bandwidth, sample_time=built.sample_time,
                            seed=built.seed, start=built.start, duration=built.duration)
    assert values == [other.value(t) for t in times]
    doubled = RandomVibration(PORT, std=2 * std, bandwidth=built.bandwidth, sample_time=built.sample_time,
                              seed=built.seed, start=built.start, duration=built.duration)
    assert np.array_equal(doubled.samples(150), 2 * other.samples(150))          # linear, and 2x is exact
    assert (std == 0.0) == all(v == 0.0 for v in values)
    with pytest.raises(Exception, match="fmi2SetReal"):
        Source(path, {"source1.std": -0.1})
    assert "source1.std = -0.1 is out of its range" in capfd.readouterr().out


def test_beyond_its_samples_a_random_source_fails_the_step_by_name(tmp_path, capfd):
    src = Source(build(tmp_path, CASES["random"], stop_time=0.1))
    t = 0.0
    with pytest.raises(Exception, match="fmi2DoStep"):
        for _ in range(20):
            src.fmu.doStep(t, 0.01)
            t += 0.01
    assert abs(t - 0.1) < 1e-12                     # 11 samples: t = 0 .. 0.1 s
    assert "source1 (random): its 11 samples cover t < 0.11 s" in capfd.readouterr().out
    src.fmu.freeInstance()


def test_a_non_positive_impulse_duration_is_refused_by_name(tmp_path, capfd):
    path = build(tmp_path, CASES["impulse"])
    with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
        Source(path, {"source1.duration": 0.0})
    assert "source1.duration must be > 0" in capfd.readouterr().out
    with pytest.raises(Exception, match="fmi2SetReal"):
        Source(path, {"source1.duration": -1.0})            # below its declared minimum
    assert "source1.duration = -1 is out of its range" in capfd.readouterr().out


def test_random_call_sequences_under_asan_and_ubsan(tmp_path):
    path = build(tmp_path, CASES["sum"])
    steps = fuzz_under_sanitizers(path, tmp_path / "fmu", seeds=2)[0]
    assert steps > 20
