"""CSV lines of float64 rows, every number exactly as Python's repr() writes it, formatted in bulk.

    format_rows(block) == "".join(",".join(map(repr, row)) + "\\n" for row in block.tolist())

repr() gives the shortest decimal that reads back as the same double (David Gay's dtoa, mode 0); called per
number it costs about 0.3-0.8 us, most of a recorded row's cost (bench/master_overhead.py). orjson (Rust, the Ryu
algorithm: also the shortest round-trip digits, the closest to the double among them) writes a whole array in
one call, about 10x faster. Its digits are those of repr(); only the layout of some numbers differs, and that is
mended by fixed byte replacements (no per-number Python code) in three classes of |x|:

    |x| in [1e-5, 1e-4)   orjson 0.0000123      repr 1.23e-05   (orjson writes these positionally)
    |x| in [1e-9, 1e-5)   orjson 1.5e-7         repr 1.5e-07    (repr pads the exponent to two digits)
    |x| >= 1e16           orjson 1e16           repr 1e+16      (repr signs positive exponents; orjson from
                                                                   3.9 on does too)

NaN and +-Inf (orjson writes null) are formatted by repr() itself. Everything else (0, [1e-4, 1e16), below 1e-9)
is written alike by both. At first use the bulk path is checked against repr() on numbers at every class
boundary and on random doubles; if orjson is missing or any number differs (another orjson version), every row
is formatted by repr(), as before. tests/test_float_text.py compares the two on random bit patterns.
"""
from __future__ import annotations

import numpy as np

try:
    import orjson
except ImportError:         # the per-number path below does the same work, slower
    orjson = None

_SMALL, _TINY, _LARGE, _HUGE = 1e-4, 1e-5, 1e-9, 1e16


def format_rows_repr(block: np.ndarray) -> str:
    """The reference: repr() of each number, comma-separated, one line per row."""
    return "".join(",".join(map(repr, row)) + "\n" for row in block.tolist())


def _dumps(values: np.ndarray) -> bytes:
    return orjson.dumps(np.ascontiguousarray(values), option=orjson.OPT_SERIALIZE_NUMPY)


def _objects(items: list) -> np.ndarray:
    out = np.empty(len(items), dtype=object)
    out[:] = items
    return out


def _special_tokens(values: np.ndarray) -> list[bytes]:
    """repr() text of the numbers that orjson lays out differently (the module doc's classes), in order."""
    tokens = np.empty(values.size, dtype=object)
    size = np.abs(values)
    finite = np.isfinite(values)
    huge = finite & (size >= _HUGE)                       # 1e16 -> 1e+16
    if huge.any():
        text = _dumps(values[huge])[1:-1].replace(b"e+", b"e")   # orjson >= 3.9 signs the exponent, 3.8 not
        tokens[huge] = _objects(text.replace(b"e", b"e+").split(b","))
    positional = finite & (size >= _TINY) & (size < _SMALL)   # [1e-5, 1e-4): 0.0000ddd -> d.dde-05
    if positional.any():
        text = _dumps(values[positional])[1:-1]           # 0.0000123,-0.00004,...
        text = text.replace(b"0.0000", b"\x00").replace(b",", b"e-05,") + b"e-05"
        for d in b"123456789":                            # the leading digit, then the point
            text = text.replace(bytes((0, d)), bytes((d, 46)))
        tokens[positional] = _objects(text.replace(b".e", b"e").split(b","))
    short = finite & (size < _TINY)                       # [1e-9, 1e-5): e-6 -> e-06
    if short.any():
        tokens[short] = _objects(_dumps(values[short])[1:-1].replace(b"e-", b"e-0").split(b","))
    if not finite.all():
        tokens[~finite] = _objects([repr(v).encode() for v in values[~finite].tolist()])
    return tokens.tolist()


def format_rows_bulk(block: np.ndarray) -> str:
    """format_rows by orjson and byte replacements (module doc); `block` 2-D float64, at least one column."""
    size = np.abs(block)
    special = ~np.isfinite(block) | ((size >= _LARGE) & (size < _SMALL)) | (size >= _HUGE)
    if special.any():
        values = block[special]
        block = block.copy()
        block[special] = np.nan                             # written as null: the places to fill
    else:
        values = None
    text = _dumps(block)
    text = text[2:-2].replace(b"],[", b"\n") + b"\n"
    if values is not None:
        parts = text.split(b"null")
        joined = [b""] * (2 * len(parts) - 1)
        joined[0::2] = parts
        joined[1::2] = _special_tokens(values)
        text = b"".join(joined)
    return text.decode("ascii")


def _check_bulk() -> bool:
    """True if format_rows_bulk equals format_rows_repr on class boundaries, their neighbours and random doubles."""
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
        return format_rows_bulk(block) == format_rows_repr(block)
    except Exception:  # noqa: BLE001 - any failure of the fast path: use the reference
        return False


_BULK: bool | None = None


def format_rows(block: np.ndarray) -> str:
    """CSV text of the rows of 2-D float64 `block`, each number as repr() writes it (module doc)."""
    global _BULK
    if _BULK is None:
        _BULK = _check_bulk()
    if not block.size:
        return "\n" * block.shape[0] if block.ndim == 2 and not block.shape[1] else ""
    return format_rows_bulk(block) if _BULK else format_rows_repr(block)
