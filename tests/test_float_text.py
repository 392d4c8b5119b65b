"""The bulk CSV formatter (cosim/float_text.py) writes every number as the shortest decimal that reads back as
the same double (repr()'s digits), on random bit patterns of every exponent."""
import numpy as np
import pytest

from flexsat.cosim import float_text
from flexsat.cosim.recorder import Recorder


def _blocks():
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**64 - 1, 30_000, dtype=np.uint64, endpoint=True)
    yield bits.view(np.float64).reshape(-1, 30)                               # every exponent, NaN and Inf
    yield (rng.standard_normal(30_000) * 10.0 ** rng.integers(-12, 18, 30_000)).reshape(-1, 30)
    yield np.round(rng.standard_normal(30_000) * 10.0 ** rng.integers(-6, 6, 30_000), 3).reshape(-1, 30)
    edges = np.array([0.0, -0.0, 1e-10, 1e-9, 1e-6, 1e-5, 2e-5, 1e-4, 1.0, 1e15, 1e16, 1e300, 5e-324])
    yield np.concatenate([edges, np.nextafter(edges, 1.0), np.nextafter(edges, -1.0)]).reshape(-1, 1)


@pytest.mark.skipif(float_text.orjson is None, reason="orjson is not installed: the bulk path is not used")
def test_the_bulk_path_is_used_and_reads_back_bit_for_bit_with_reprs_digits():
    assert float_text._check_bulk()
    for block in _blocks():
        text = float_text.format_rows_bulk(block)
        assert float_text.reads_back(text, block)
        assert text.count("\n") == block.shape[0] and text.endswith("\n")
        assert float_text.reads_back(float_text.format_rows_repr(block), block)


def test_reads_back_rejects_a_changed_bit_or_longer_digits():
    block = np.array([[0.1, 1.5e-7, -2.0]])
    assert float_text.reads_back("0.1,1.5e-7,-2.0\n", block)
    assert not float_text.reads_back("0.1,1.5e-7,-2.0000000000000004\n", block)       # another double
    assert not float_text.reads_back("0.10000000000000000555,1.5e-7,-2.0\n", block)     # same double, more digits
    assert not float_text.reads_back("0.1,1.5e-7\n", block)


def test_without_orjson_every_row_is_formatted_by_repr(monkeypatch):
    block = next(_blocks())[:5, :4]
    monkeypatch.setattr(float_text, "orjson", None)
    monkeypatch.setattr(float_text, "_BULK", None)
    assert float_text.format_rows(block) == float_text.format_rows_repr(block)


def test_the_csv_reads_back_each_number_and_is_on_disk_at_each_flush(tmp_path, monkeypatch):
    block = next(_blocks())[:20, :5]
    rec = Recorder(tmp_path, [f"a.x{k}" for k in range(4)], [""] * 4, 40, {}, flush_interval=3600.0)
    for row in block[:10]:
        rec.write(row[0], row[1:])
    assert (tmp_path / "results.csv").read_text() == "time,a.x0,a.x1,a.x2,a.x3\n"      # not yet flushed
    rec.flush_interval = 0.0
    for row in block[10:]:
        rec.write(row[0], row[1:])
    text = (tmp_path / "results.csv").read_text()                                  # before close
    assert text.startswith("time,a.x0,a.x1,a.x2,a.x3\n")
    assert float_text.reads_back(text.split("\n", 1)[1], block)
    rec.close({"status": "completed"})
    assert (tmp_path / "results.csv").read_text() == text


def test_rows_reach_the_csv_when_close_is_never_called(tmp_path):
    rec = Recorder(tmp_path, ["a.x"], [""], 5, {}, flush_interval=3600.0)
    rec.write(0.0, np.array([1e-5]))
    rec.write(0.1, np.array([np.nan]))
    del rec
    assert (tmp_path / "results.csv").read_text() == "time,a.x\n0.0,0.00001\n0.1,nan\n"
