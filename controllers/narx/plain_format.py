"""The trained NARX network and its discriminator in a plain binary format that C reads (fmus/c/narx_*.c).

    write_model(model, path)                              narx_model.bin: network, normalisation, lags
    model_bytes(model), discriminator_bytes(...)          the same files' bytes
    write_discriminator(path, disc, mean, std, settings)  narx_nnd.bin: discriminator, feature scaling, check timing
    read_arrays(path) -> (kind, {name: ndarray})          the reader (tests, round trips)

File layout (docs/narx.md, "Plain weight format"), every number little-endian:

    magic      8 bytes  "FLXNET1\\n"
    kind       uint32 length + ASCII bytes ("narx" or "nnd")
    count      uint32 number of arrays
    per array  uint32 name length + ASCII name, uint32 dtype (1 = int32, 2 = float64), uint32 ndim,
               uint32 dims[ndim], then prod(dims) numbers in row-major (C) order
    nothing after the last array

Float64 values are stored exactly, so a C reader gets the very weights torch uses. A retrained model is a new
file: the C FMU reads it from its resources/ folder at instantiation, without recompilation.
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from .model import NARXModel

MAGIC = b"FLXNET1\n"
INT32, FLOAT64 = 1, 2
ACTIVATIONS = ("relu", "tanh")          # stored as the index: 0 = relu, 1 = tanh
MODEL_KIND, NND_KIND = "narx", "nnd"


def _pack(kind: str, arrays: dict[str, np.ndarray]) -> bytes:
    out = [MAGIC, struct.pack("<I", len(kind)), kind.encode("ascii"), struct.pack("<I", len(arrays))]
    for name, value in arrays.items():
        a = np.asarray(value)
        code, dtype = (INT32, "<i4") if np.issubdtype(a.dtype, np.integer) else (FLOAT64, "<f8")
        out += [struct.pack("<I", len(name)), name.encode("ascii"), struct.pack("<II", code, a.ndim),
                struct.pack(f"<{a.ndim}I", *a.shape), np.ascontiguousarray(a, dtype=dtype).tobytes()]
    return b"".join(out)


def _write(path, kind: str, arrays: dict[str, np.ndarray]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(_pack(kind, arrays))
    return path


def model_arrays(model: NARXModel) -> dict[str, np.ndarray]:
    """The arrays of narx_model.bin: lags, activation, normalisation, and the network's state_dict
    (hidden.weight (hidden, n_in) with n_in = output_lags n_y + input_lags n_s, regressors newest first:
    [z_y(t), ..., z_y(t-dy+1), z_S(t), ..., z_S(t-ds+1)]; hidden.bias; out.weight (n_y, hidden); out.bias)."""
    c, n = model.config, model.norm
    arrays = {"output_lags": np.array([c.output_lags], np.int32), "input_lags": np.array([c.input_lags], np.int32),
              "activation": np.array([ACTIVATIONS.index(c.activation)], np.int32),
              "y_mean": n.y_mean, "y_std": n.y_std, "s_mean": n.s_mean, "s_std": n.s_std}
    arrays.update({k: v.detach().numpy() for k, v in model.net.state_dict().items()})
    return arrays


def model_bytes(model: NARXModel) -> bytes:
    return _pack(MODEL_KIND, model_arrays(model))


def write_model(model: NARXModel, path) -> Path:
    return _write(path, MODEL_KIND, model_arrays(model))


def discriminator_arrays(discriminator, feature_mean, feature_std, settings) -> dict[str, np.ndarray]:
    """The arrays of narx_nnd.bin: the discriminator D (hidden.weight (h, 2 n_y), hidden.bias, out.weight (1, h),
    out.bias), its feature normalisation and the check timing of NNDSettings (check_horizon, check_interval,
    threshold)."""
    arrays = {"check_horizon": np.array([settings.check_horizon], np.int32),
              "check_interval": np.array([settings.check_interval], np.int32),
              "threshold": np.array([settings.threshold], float),
              "feature_mean": np.asarray(feature_mean, float), "feature_std": np.asarray(feature_std, float)}
    arrays.update({k: v.detach().numpy() for k, v in discriminator.state_dict().items()})
    return arrays


def discriminator_bytes(discriminator, feature_mean, feature_std, settings) -> bytes:
    return _pack(NND_KIND, discriminator_arrays(discriminator, feature_mean, feature_std, settings))


def write_discriminator(path, discriminator, feature_mean, feature_std, settings) -> Path:
    return _write(path, NND_KIND, discriminator_arrays(discriminator, feature_mean, feature_std, settings))


def read_arrays(path) -> tuple[str, dict[str, np.ndarray]]:
    """(kind, arrays) of a file in this format; ValueError naming the file and the fault."""
    path = Path(path)
    data = path.read_bytes()
    pos = 0

    def take(n: int) -> bytes:
        nonlocal pos
        if pos + n > len(data):
            raise ValueError(f"{path}: truncated at byte {pos} (needs {n} more)")
        pos += n
        return data[pos - n:pos]

    def u32() -> int:
        return struct.unpack("<I", take(4))[0]

    if take(len(MAGIC)) != MAGIC:
        raise ValueError(f"{path}: not a flexsat plain weight file (bad magic)")
    kind = take(u32()).decode("ascii")
    arrays = {}
    for _ in range(u32()):
        name = take(u32()).decode("ascii")
        code, ndim = u32(), u32()
        if code not in (INT32, FLOAT64):
            raise ValueError(f"{path}: array {name!r}: unknown dtype code {code}")
        shape = tuple(u32() for _ in range(ndim))
        dtype = "<i4" if code == INT32 else "<f8"
        count = int(np.prod(shape, dtype=np.int64))
        arrays[name] = np.frombuffer(take(count * np.dtype(dtype).itemsize), dtype=dtype).reshape(shape).copy()
    if pos != len(data):
        raise ValueError(f"{path}: {len(data) - pos} bytes after the last array")
    return kind, arrays
