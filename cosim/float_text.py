"""CSV lines of float64 rows, every number the shortest decimal that reads back as the same double, in bulk.

    format_rows(block) -> "x00,x01,...\\nx10,x11,...\\n"      float(text) == x, bit for bit

Each number has the digits of Python's repr() (the shortest round-trip digits, the closest to the double among
them: David Gay's dtoa mode 0, or Ryu); repr() called per number costs about 0.3-0.8 us, most of a recorded row's
cost (bench/master_overhead.py). orjson (Rust, Ryu) writes a whole array with those digits in one call, about
40 ns a number; its layout differs from repr's for some magnitudes, and the CSV keeps orjson's:

    |x| in [1e-5, 1e-4)   0.0000123   (repr: 1.23e-05)
    |x| in (0, 1e-5)      1.5e-7      (repr: 1.5e-07)
    |x| >= 1e16           1e16, or 1e+16 from orjson 3.9 on    (repr: 1e+16)

Every CSV reader (Python float, numpy, pandas, MATLAB readmatrix, a C strtod) reads both the same. orjson
writes the block as one flat list, "[a,b,c,d]"; every n-th comma (n columns) becomes a newline in place, found
with numpy (no per-number Python code). NaN and +-Inf, which orjson writes as null, are written as repr()
writes them (nan, inf, -inf). At first use the bulk path is checked on numbers at every layout boundary and on
random doubles: each must read back bit for bit with repr()'s digits; if orjson is missing or fails the check,
every row is formatted by repr(). tests/test_float_text.py checks both on random bit patterns of every exponent.
"""
from __future__ import annotations

import numpy as np

try:
    import orjson
except ImportError:         # the per-number path below does the same work, slower
    orjson = None

_COMMA, _NEWLINE = ord(","), ord("\n")


def format_rows_repr(block: np.ndarray) -> str:
    """The reference: repr() of each number, comma-separated, one line per row."""
    return "".join(",".join(map(repr, row)) + "\n" for row in block.tolist())


def _dumps(values: np.ndarray) -> bytes:
    return orjson.dumps(np.ascontiguousarray(values), option=orjson.OPT_SERIALIZE_NUMPY)


def _lines(block: np.ndarray) -> memoryview:
    """The rows of 2-D `block` as b"a,b\\nc,d\\n": orjson's flat "[a,b,c,d]" with every n-th comma and the closing
    bracket made newlines (n columns), without the opening bracket."""
    text = bytearray(_dumps(block.ravel()))
    chars = np.frombuffer(text, dtype=np.uint8)
    commas = np.flatnonzero(chars == _COMMA)
    columns = block.shape[1]
    if commas.size != block.size - 1:
        raise ValueError(f"orjson wrote {commas.size + 1} numbers for {block.size}")
    chars[commas[columns - 1::columns]] = _NEWLINE
    chars[-1] = _NEWLINE
    return memoryview(text)[1:]


def format_rows_bulk(block: np.ndarray) -> str:
    """format_rows by orjson (module doc); `block` 2-D float64, at least one row and one column."""
    finite = np.isfinite(block)
    special = None if finite.all() else block[~finite]
    if special is not None:
        block = np.where(finite, block, np.nan)                     # orjson writes null: the places to fill
    text = _lines(block)
    if special is not None:
        parts = bytes(text).split(b"null")
        joined = [b""] * (2 * len(parts) - 1)
        joined[0::2] = parts
        joined[1::2] = [repr(v).encode() for v in special.tolist()]
        text = b"".join(joined)
    return str(text, "ascii")


def reads_back(text: str, block: np.ndarray) -> bool:
    """True if CSV `text` holds exactly the doubles of `block` (NaN for NaN), each with repr()'s digits."""
    cells = [line.split(",") for line in text.splitlines()]
    if len(cells) != block.shape[0] or any(len(row) != block.shape[1] for row in cells):
        return False
    flat = [c for row in cells for c in row]
    values = np.array([float(c) for c in flat]).reshape(block.shape)
    same = (values.view(np.uint64) == block.view(np.uint64)) | (np.isnan(values) & np.isnan(block))
    return bool(same.all()) and all(_digits(c) == _digits(repr(v)) for c, v in zip(flat, block.ravel().tolist()))


def _digits(text: str) -> str:
    """The significant digits of a decimal number's text ("-1.50e-07" -> "15")."""
    mantissa = text.lower().split("e")[0].lstrip("+-").replace(".", "")
    return mantissa.strip("0")


def _check_bulk() -> bool:
    """True if format_rows_bulk's text of numbers at every layout boundary, their neighbours and random doubles
    reads back bit for bit with repr()'s digits."""
    if orjson is None:
        return False
    edges = np.array([0.0, 1e-10, 1e-9, 1e-6, 1e-5, 1e-4, 1e-3, 1.0, 1e15, 1e16, 1e17, 1e100, 1e300, 5e-324,
                      2.0**-60, 2.0**53, 0.1, 0.30000000000000004, 1 / 3, 12345.678])
    near = np.concatenate([edges, np.nextafter(edges, np.inf), np.nextafter(edges, -np.inf)])
    rng = np.random.default_rng(0)
    random = rng.standard_normal(600) * 10.0 ** rng.integers(-12, 18, 600)
    values = np.concatenate([near, -near, random, [np.nan, np.inf, -np.inf, -0.0]])
    block = values[: values.size // 6 * 6].reshape(-1, 6)
    try:
        return reads_back(format_rows_bulk(block), block)
    except Exception:  # noqa: BLE001 - any failure of the fast path: use the reference
        return False


_BULK: bool | None = None


def format_rows(block: np.ndarray) -> str:
    """CSV text of the rows of 2-D float64 `block`, each number the shortest decimal that reads back as the
    same double (module doc)."""
    global _BULK
    if _BULK is None:
        _BULK = _check_bulk()
    if not block.size:
        return "\n" * block.shape[0] if block.ndim == 2 and not block.shape[1] else ""
    return format_rows_bulk(block) if _BULK else format_rows_repr(block)
