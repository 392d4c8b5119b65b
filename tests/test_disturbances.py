"""The paper's disturbance sources."""
import numpy as np
import pytest
from scipy.signal import welch

from flexsat.plant.disturbances import DisturbanceSet, Impulse, RandomVibration, Sinusoid


def test_random_vibration_has_the_stated_std_and_bandwidth_and_is_reproducible():
    a = RandomVibration("beam1.force1", std=0.1, bandwidth=5.0, duration=200.0, seed=4)
    b = RandomVibration("beam1.force1", std=0.1, bandwidth=5.0, duration=200.0, seed=4)
    x = np.array([a.value(k * 0.01) for k in range(20000)])
    assert np.array_equal(x, [b.value(k * 0.01) for k in range(20000)])
    assert x.std() == pytest.approx(0.1, rel=0.02)
    f, psd = welch(x, fs=100.0, nperseg=1024)
    power_in_band = psd[f <= 5.0].sum() / psd.sum()
    assert power_in_band > 0.95 and psd[f > 10].max() < 1e-3 * psd[f < 4].mean()


def test_impulse_and_sine_values():
    imp = Impulse("beam1.force1", 20.0, start=0.1, duration=0.01)
    assert [imp.value(t) for t in (0.09, 0.1, 0.105, 0.11)] == [0.0, 20.0, 20.0, 0.0]
    s = Sinusoid("beam2.force1", 0.5, 2.0, start=0.0)
    assert s.value(0.125) == pytest.approx(0.5)


def test_unknown_port_is_named():
    with pytest.raises(KeyError, match="beam9.force1"):
        DisturbanceSet([Impulse("beam9.force1", 1.0)]).vector(0.1, ["beam1.force1"])


def test_bandwidth_above_nyquist_is_rejected():
    with pytest.raises(ValueError, match="Nyquist"):
        RandomVibration("beam1.force1", bandwidth=80.0, sample_time=0.01)


def test_random_vibration_blocks_join_and_any_block_can_be_made_alone():
    """Sequential and random access give the same samples, across a block boundary, and the band limit holds
    across it (no step at the join)."""
    a = RandomVibration("beam1.force1", std=0.1, bandwidth=5.0, seed=9)
    b = RandomVibration("beam1.force1", std=0.1, bandwidth=5.0, seed=9)
    n = a.block_size
    ks = range(n - 2000, n + 2000)
    x = np.array([a.value(k * 0.01) for k in ks])
    assert [b.value(k * 0.01) for k in reversed(ks)] == list(x[::-1])
    f, psd = welch(x, fs=100.0, nperseg=1024)
    assert psd[f > 6].max() < 1e-4 * psd[f < 4].mean()
    assert RandomVibration("p", seed=9, duration=1.0).value(1.5) == 0.0


def test_a_kind_is_declared_once_and_a_system_file_finds_it():
    """A toy kind registered here is a scenario kind with its schema, with no other edit."""
    from dataclasses import dataclass
    from typing import Annotated

    from flexsat.core.schema import POSITIVE
    from flexsat.cosim.system import SystemDescriptionError, parse_system
    from flexsat.plant import disturbances as D

    @D.register
    @dataclass
    class Ramp(D.Disturbance):
        kind = "ramp"
        slope: Annotated[float, POSITIVE] = 1.0            # [N/s]

        def value(self, t: float) -> float:
            return self.slope * t

    try:
        text = "[system]\nstep = 0.1\nstop_time = 1.0\n[fmus.a]\nfmu = 'x.fmu'\n[[scenario.sources]]\n" \
               "kind = 'ramp'\nto = 'a.u'\nslope = {}\n"
        (source,) = parse_system(text.format(2.0)).sources
        assert isinstance(source, Ramp) and source.port == "a.u" and source.value(0.5) == 1.0
        with pytest.raises(SystemDescriptionError, match=r"scenario\.sources\[0\]\.slope: expected a number > 0"):
            parse_system(text.format(-2.0))
        with pytest.raises(ValueError, match="declared twice"):
            D.register(Ramp)
    finally:
        del D.KINDS["ramp"]
