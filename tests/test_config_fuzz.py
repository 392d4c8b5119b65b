"""Property test: the shipped system, scenario, parameter and validation files, mutated (wrong types, missing
and unknown keys, out-of-range numbers, broken TOML), go through the loaders and the system check in process
(over 500 mutations per run) and through the command line (a few dozen): each is accepted, or rejected with
the typed error (exit code 2) whose message names the file and a field; never another exception."""
import copy
import dataclasses
import math
import re
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexsat.app import exit_codes
from flexsat.app.cli import main
from flexsat.app.validation_config import ConfigError, ValidationConfig, load_config
from flexsat.core import params as P
from flexsat.core.schema import parse_toml
from flexsat.cosim.system import SystemDescriptionError, check_system, load_system

ROOT = Path(__file__).resolve().parent.parent
SYSTEM_FILES = sorted((ROOT / "scenarios").glob("*.toml"))


def fuzz(n: int):
    """n mutations per run, no deadline (the machine is shared), nothing written to .hypothesis/; derandomized,
    so that every CI run draws the same mutations and a failure reproduces (widen the search locally with
    `--hypothesis-seed` and derandomize off)."""
    return settings(max_examples=n, deadline=None, database=None, derandomize=True,
                    suppress_health_check=list(HealthCheck))


def _drop_none(x):
    if isinstance(x, dict):
        return {k: _drop_none(v) for k, v in x.items() if v is not None}
    if isinstance(x, list):
        return [_drop_none(v) for v in x]
    return x


BASES = {
    "system": [parse_toml(f.read_text(), f) for f in SYSTEM_FILES],
    "params": [P.default_params().to_dict(), {"hub": {"mass": 30.0, "radius": 0.25}, "wheels": {"torque_max": 0.2}}],
    "validation": [_drop_none(dataclasses.asdict(ValidationConfig()))],
}

ODD_VALUES = st.one_of(
    st.text(max_size=6), st.booleans(), st.integers(-10**12, 10**12),
    st.floats(allow_nan=True, allow_infinity=True), st.lists(st.one_of(st.integers(-3, 3), st.text(max_size=2)),
                                                             max_size=4),
    st.dictionaries(st.text(min_size=1, max_size=4), st.integers(-3, 3), max_size=2))


def _nodes(tree, path=()):
    """Every (path, value) below the root of nested dicts and lists."""
    items = tree.items() if isinstance(tree, dict) else enumerate(tree) if isinstance(tree, list) else ()
    for key, value in items:
        yield path + (key,), value
        yield from _nodes(value, path + (key,))


def _parent(tree, path):
    for key in path[:-1]:
        tree = tree[key]
    return tree


@st.composite
def mutated(draw, kind: str):
    """A base file of `kind` with 1-3 mutations: delete a key, add an unknown one, change a value's type,
    scale a number out of range."""
    data = copy.deepcopy(draw(st.sampled_from(BASES[kind])))
    for _ in range(draw(st.integers(1, 3))):
        nodes = list(_nodes(data))
        if not nodes:
            break
        path, value = draw(st.sampled_from(nodes))
        parent, key = _parent(data, path), path[-1]
        op = draw(st.sampled_from(["delete", "unknown", "retype", "number"]))
        if op == "delete":
            del parent[key]
        elif op == "unknown" and isinstance(value, dict):
            value[draw(st.text(min_size=1, max_size=8))] = draw(ODD_VALUES)
        elif op == "number" and isinstance(value, (int, float)) and not isinstance(value, bool):
            if isinstance(value, float):
                parent[key] = value * draw(st.sampled_from([-1.0, 0.0, 1e-12, 1e9, -1e300, 0.5]))
            else:
                parent[key] = value * draw(st.sampled_from([-1, 0, 10**9, -10**18])) - 1
        else:
            parent[key] = draw(ODD_VALUES)
    return data


@st.composite
def broken_toml(draw, kind: str):
    """A base file as TOML text, cut short or with a stray character."""
    text = tomli_w.dumps(draw(st.sampled_from(BASES[kind])))
    k = draw(st.integers(0, len(text)))
    if draw(st.booleans()):
        return text[:k]
    return text[:k] + draw(st.sampled_from(list("[]={}\",'#\n") + ["= =", "[[", "\x00"])) + text[k:]


def _write(tmp_path: Path, data, name: str) -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else tomli_w.dumps(data))
    return path


FIELD = re.compile(r'^[\w"][^\s:]*( \(.*\))?: ')      # a problem that starts with its field path
PORT = re.compile(r"\w\.\w")                      # or one that names an FMU's port ("plant.beam1.tip")


def _assert_named(exc, path: Path) -> None:
    """The typed error names the file and, unless the whole file is unreadable, a field (or a port)."""
    text = str(exc)
    assert text.startswith(str(path)), text
    assert exc.items, text
    if "not valid TOML" not in text and "no such" not in text:
        assert all(p.path or FIELD.match(str(p)) or PORT.search(str(p)) for p in exc.items), text


def _load(kind: str, path: Path):
    loader = {"system": load_system, "params": P.load, "validation": load_config}[kind]
    error = {"system": SystemDescriptionError, "params": P.ParameterError, "validation": ConfigError}[kind]
    try:
        return loader(path)
    except error as exc:
        _assert_named(exc, path)
    except P.ParameterError as exc:        # a validation configuration names a parameter file
        assert kind == "validation" and str(exc)
    return None


@pytest.fixture(scope="module")
def checked_base(fmu_cache):
    """The shipped system files pass the checks (and our FMUs are built once, for the mutations)."""
    for f in SYSTEM_FILES:
        check_system(load_system(f), fmu_cache)
    return fmu_cache


@fuzz(200)
@given(data=st.one_of(mutated("system"), broken_toml("system")))
def test_mutated_system_files_are_accepted_or_named(tmp_path_factory, checked_base, data):
    folder = tmp_path_factory.mktemp("sys", numbered=True)
    for f in SYSTEM_FILES:                          # the open-loop twins the files name
        (folder / f.name).write_text(f.read_text())
    path = _write(folder, data, "mutated.toml")
    desc = _load("system", path)
    if desc is not None:
        try:
            check_system(desc, checked_base)
        except SystemDescriptionError as exc:
            _assert_named(exc, path)


@fuzz(220)
@given(data=st.one_of(mutated("params"), broken_toml("params")))
def test_mutated_parameter_files_are_accepted_or_named(tmp_path_factory, data):
    path = _write(tmp_path_factory.mktemp("par", numbered=True), data, "sat.toml")
    p = _load("params", path)
    if p is not None:
        assert math.isfinite(p.beams[0].bending_stiffness)


@fuzz(120)
@given(data=st.one_of(mutated("validation"), broken_toml("validation")))
def test_mutated_validation_configurations_are_accepted_or_named(tmp_path_factory, data):
    _load("validation", _write(tmp_path_factory.mktemp("val", numbered=True), data, "v.toml"))


@fuzz(12)
@given(data=st.one_of(mutated("params"), broken_toml("params")))
def test_cli_modes_with_mutated_parameter_files_exits_0_or_2(tmp_path_factory, capsys, data):
    path = _write(tmp_path_factory.mktemp("cli", numbered=True), data, "sat.toml")
    code = main(["modes", "--config", str(path), "--json"])
    err = capsys.readouterr().err
    assert code in (exit_codes.OK, exit_codes.USAGE) and "Traceback" not in err
    assert code == exit_codes.OK or str(path) in err


class _NoRun:
    """Stands in for the validation runs: the CLI path up to the first run is what is tested here."""

    def __init__(self, config, out, **options):
        raise SystemExit(exit_codes.OK)


@fuzz(12)
@given(data=st.one_of(mutated("validation"), broken_toml("validation")))
def test_cli_validate_with_mutated_configurations_exits_0_or_2(tmp_path_factory, capsys, monkeypatch, data):
    import flexsat.app.validation as validation
    monkeypatch.setattr(validation, "Validation", _NoRun)
    folder = tmp_path_factory.mktemp("cliv", numbered=True)
    path = _write(folder, data, "v.toml")
    try:
        code = main(["validate", "--config", str(path), "--out", str(folder / "out")])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code in (exit_codes.OK, exit_codes.USAGE) and "Traceback" not in err
    assert code == exit_codes.OK or "v.toml" in err or "sat.toml" in err or ".toml" in err


@fuzz(12)
@given(data=st.one_of(mutated("system"), broken_toml("system")))
def test_cli_run_with_mutated_system_files_exits_0_2_or_3(tmp_path_factory, checked_base, capsys, data):
    folder = tmp_path_factory.mktemp("clir", numbered=True)
    if isinstance(data, dict) and isinstance(data.get("system"), dict):
        data["system"]["stop_time"] = 0.05            # a valid mutation runs: keep it short
    for f in SYSTEM_FILES:
        (folder / f.name).write_text(f.read_text().replace("stop_time = 10.0", "stop_time = 0.05"))
    path = _write(folder, data, "mutated.toml")
    code = main(["run", str(path), "--out", str(folder / "out"), "--fmu-cache", str(checked_base)])
    err = capsys.readouterr().err
    assert code in (exit_codes.OK, exit_codes.USAGE, exit_codes.INCOMPLETE) and "Traceback" not in err
    assert code != exit_codes.USAGE or str(path) in err
