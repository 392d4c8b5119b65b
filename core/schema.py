"""One TOML loader and one error style for every configuration file: parameter sets (core/params.py), system
files (cosim/system_file.py), scenario sources (cosim/scenarios.py) and validation configurations
(app/validation_config.py).

A schema is a dataclass. `build(cls, data, source)` makes one from the plain data of a TOML table, with the
field types read from the annotations:

    bool, int, float, str              float takes an integer too and must be finite; int takes no float
    Literal["a", "b"]                  one of the listed values
    list[T], dict[str, T], T | None    a TOML array, a table with any keys, an optional field
    a dataclass                        a nested table, built by the same rules
    Any                                any value (checked later by the caller)

and constraints in `Annotated[T, ...]`: `Range(low, high)` (bounds, open or closed), `Choice(values)` (a
string from a fixed or a late-bound list), `Length(n)` / `Length(minimum=k)` (a list of n, or at least k,
items) and `Shape(rows, cols)` (a rectangular matrix). A field's TOML key is its name unless `field(metadata={"key": "from"})` says otherwise.
A dataclass that derives from `Checked` has its constraints checked on every construction (from TOML or from
Python) and may add rules between fields in `rules()`, yielding `Problem`s with paths relative to itself.

Every problem is a `Problem(path, expected, found)`: the field path (``beams[0].patches[1].thickness``),
what a valid value is and what the file holds. `build` collects all of them and raises one `ConfigError` (or
the subclass the caller names) whose message starts with the file:

    sat.toml: 2 problems in the parameter set:
      - hub.inertia: expected a 3x3 matrix of numbers, found rows of lengths [3, 2, 3]
      - beams[1].thickness: expected a number > 0, found -0.002

The command line maps ConfigError to exit code 2 (app/exit_codes.py), never a traceback.

Why not a schema library (pydantic, cattrs, jsonschema): the schema here is the dataclasses the code already
uses (no second model of the same fields), a problem carries the TOML field path, the file and both sides
of the mismatch in one line, and it adds no dependency to the FMUs, which bundle core/.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import tomllib
import types
import typing
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin, get_type_hints


# --- problems and the error -----------------------------------------------------------------------------
def describe(value, limit: int = 60) -> str:
    """A value as the file holds it, shortened: '-0.002', "'ten'", 'a table {...}'."""
    if isinstance(value, dict):
        text = "a table {" + ", ".join(list(map(str, value))[:6]) + (", ...}" if len(value) > 6 else "}")
    elif isinstance(value, bool):
        text = "true" if value else "false"
    else:
        text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


@dataclass(frozen=True)
class Problem:
    """One thing wrong in a configuration: where (a field path), what a valid value is, what was found."""
    path: str
    expected: str
    found: str = ""

    def __str__(self) -> str:
        where = f"{self.path}: " if self.path else ""
        return f"{where}expected {self.expected}, found {self.found}" if self.found else f"{where}{self.expected}"

    def under(self, prefix: str) -> "Problem":
        """The same problem with its path inside `prefix` (a field path or '')."""
        if not prefix:
            return self
        path = prefix + ("" if not self.path or self.path.startswith("[") else ".") + self.path
        return Problem(path, self.expected, self.found)


def problem(path: str, expected: str, value: Any = None, found: str | None = None) -> Problem:
    """A Problem whose `found` describes `value` (or is the text `found`)."""
    return Problem(path, expected, found if found is not None else describe(value))


class ConfigError(ValueError):
    """A configuration file is wrong. `source` names the file, `items` are the Problems, `problems` their text."""

    what = "configuration"

    def __init__(self, source: str | Path, problems: Iterable[Problem | str] | None = None):
        if problems is None:                 # ConfigError("text"): one problem raised from Python, no file
            source, problems = "", [str(source)]
        self.source = str(source)
        self.items = [p if isinstance(p, Problem) else Problem("", p) for p in problems]
        self.problems = [str(p) for p in self.items]
        if not self.source:
            text = "\n".join(self.problems)
        elif len(self.problems) == 1:
            text = f"{self.source}: {self.problems[0]}"
        else:
            lines = "\n".join(f"  - {p}" for p in self.problems)
            text = f"{self.source}: {len(self.problems)} problems in the {self.what}:\n{lines}"
        super().__init__(text)


# --- constraints ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Range:
    """low <= x <= high (`open_low` / `open_high`: strict); either bound may be None."""
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False

    def check(self, value) -> str | None:
        too_low = self.low is not None and (value <= self.low if self.open_low else value < self.low)
        too_high = self.high is not None and (value >= self.high if self.open_high else value > self.high)
        return self.text() if too_low or too_high else None

    def text(self) -> str:
        low = None if self.low is None else f"{'>' if self.open_low else '>='} {self.low:g}"
        high = None if self.high is None else f"{'<' if self.open_high else '<='} {self.high:g}"
        if low and high:
            return f"a number in {'(' if self.open_low else '['}{self.low:g}, {self.high:g}" \
                   f"{')' if self.open_high else ']'}"
        return f"a number {low or high}"


POSITIVE = Range(0.0, open_low=True)
NON_NEGATIVE = Range(0.0)


@dataclass(frozen=True)
class Choice:
    """A string out of `values` (a sequence, or a callable returning one, read when checked)."""
    values: Sequence[str] | Callable[[], Sequence[str]]

    def options(self) -> list[str]:
        return list(self.values() if callable(self.values) else self.values)

    def check(self, value) -> str | None:
        options = self.options()
        return None if value in options else one_of(options, value)


@dataclass(frozen=True)
class Length:
    """A list of exactly `n` items, or of at least `minimum`."""
    n: int | None = None
    minimum: int = 0

    def check(self, value) -> str | None:
        if self.n is not None and len(value) != self.n:
            return f"a list of {self.n} items"
        return f"a list of at least {self.minimum} item(s)" if len(value) < self.minimum else None


@dataclass(frozen=True)
class Shape:
    """A rows x cols matrix (a list of equally long lists)."""
    rows: int
    cols: int

    def check(self, value) -> str | None:
        ok = len(value) == self.rows and all(len(r) == self.cols for r in value)
        return None if ok else f"a {self.rows}x{self.cols} matrix of numbers"

    def found(self, value) -> str:
        return f"rows of lengths {[len(r) for r in value]}"


def one_of(options: Sequence, value=None) -> str:
    """'one of 'a', 'b'' plus a 'did you mean' for a near miss."""
    text = "one of " + ", ".join(repr(o) for o in options)
    if isinstance(value, str):
        close = difflib.get_close_matches(value, [str(o) for o in options], n=1)
        if close:
            text += f" (did you mean {close[0]!r}?)"
    return text


# --- types --------------------------------------------------------------------------------------------------
def _split(tp) -> tuple[Any, tuple]:
    """(the bare type, its Annotated constraints)."""
    if get_origin(tp) is Annotated:
        base, *extras = get_args(tp)
        return base, tuple(extras)
    return tp, ()


def _optional(tp) -> Any | None:
    """T for `T | None`, else None."""
    if get_origin(tp) in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(get_args(tp)) == 2:
            return args[0]
    return None


def type_text(tp) -> str:
    """What a value of type `tp` looks like in TOML, in words."""
    tp, extras = _split(tp)
    for c in extras:
        if isinstance(c, Range):
            return c.text().replace("a number", "an integer") if tp is int else c.text()
        if isinstance(c, Choice):
            return one_of(c.options())
        if isinstance(c, Shape):
            return c.check([]) or ""
    inner = _optional(tp)
    if inner is not None:
        return type_text(inner)
    origin = get_origin(tp)
    if origin is Literal:
        return one_of(get_args(tp))
    if origin is list:
        return f"a list of {_plural(get_args(tp)[0])}"
    if origin is dict:
        return "a table" if get_args(tp)[1] is Any else f"a table of {_plural(get_args(tp)[1])}"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return {bool: "true or false", int: "an integer", float: "a finite number", str: "a string",
            Any: "a value"}.get(tp, str(tp))


def _plural(tp) -> str:
    text = type_text(tp)
    for single, many in (("a finite number", "numbers"), ("an integer", "integers"), ("a string", "strings"),
                         ("a table", "tables"), ("a list of", "lists of"), ("a number", "numbers")):
        if text.startswith(single):
            return many + text[len(single):]
    return text


@functools.cache
def _fields(cls) -> list[tuple[str, str, Any, bool]]:
    """(attribute, TOML key, annotated type, required) of every init field of dataclass `cls`."""
    hints = get_type_hints(cls, include_extras=True)
    out = []
    for f in dataclasses.fields(cls):
        if f.init:
            required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            out.append((f.name, f.metadata.get("key", f.name), hints[f.name], required))
    return out


# --- conversion -------------------------------------------------------------------------------------------
_INVALID = object()


def convert(tp, value, path: str, problems: list[Problem]):
    """`value` as type `tp` (see the module doc), or _INVALID after appending what is wrong to `problems`."""
    base, extras = _split(tp)
    inner = _optional(base)
    if inner is not None:                    # T | None: None is what a field left out holds
        if value is None:
            return None
        base, more = _split(inner)
        extras += more
    result = _convert_base(base, value, path, problems, type_text(tp) if extras else None)
    if result is _INVALID:
        return result
    for c in extras:
        expected = c.check(result)
        if expected and base is int and isinstance(c, Range):
            expected = expected.replace("a number", "an integer")
        if expected:
            problems.append(problem(path, expected, found=c.found(result) if hasattr(c, "found")
                                    else describe(value)))
            return _INVALID
    return result


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


# The scalar types: (accepts the value, its converted form).
_SCALARS = {
    bool: (lambda v: isinstance(v, bool), lambda v: v),
    int: (lambda v: isinstance(v, int) and not isinstance(v, bool), lambda v: v),
    float: (_is_number, float),
    str: (lambda v: isinstance(v, str), lambda v: v),
}


def _convert_base(tp, value, path: str, problems: list[Problem], expected: str | None = None):
    """`value` as the bare (unannotated) type `tp`; `expected` words the type with its constraints."""
    if dataclasses.is_dataclass(tp):
        return value if isinstance(value, tp) else _build(tp, value, path, problems)   # built: checked there
    if tp is Any:
        return value
    origin = get_origin(tp)
    if origin is Literal:
        options = get_args(tp)
        if value in options and type(value) in {type(o) for o in options}:
            return value
        problems.append(problem(path, one_of(options, value), value))
        return _INVALID
    if origin in (list, dict):
        return _convert_container(tp, value, path, problems)
    if tp not in _SCALARS:
        raise TypeError(f"schema: unsupported field type {tp!r} at {path}")
    accepts, as_type = _SCALARS[tp]
    if accepts(value):
        return as_type(value)
    expected = expected or type_text(tp)
    if isinstance(value, float) and not math.isfinite(value) and expected.startswith("a number"):
        expected = "a finite number" + expected[len("a number"):]
    problems.append(problem(path, expected, value))
    return _INVALID


def _convert_container(tp, value, path: str, problems: list[Problem]):
    """A list[T] or dict[str, T], item by item (every bad item is reported)."""
    kind = get_origin(tp)
    if not isinstance(value, kind):
        problems.append(problem(path, type_text(tp), value))
        return _INVALID
    item = get_args(tp)[-1]
    if kind is list:
        items = [convert(item, v, f"{path}[{k}]", problems) for k, v in enumerate(value)]
        return _INVALID if any(i is _INVALID for i in items) else items
    items = {k: convert(item, v, _join(path, k), problems) for k, v in value.items()}
    return _INVALID if any(i is _INVALID for i in items.values()) else items


def _join(path: str, key: str) -> str:
    key = str(key)
    if not (key.isidentifier() or key.replace("_", "").isalnum()):
        key = f'"{key}"'
    return f"{path}.{key}" if path else key


def _build(cls, data, path: str, problems: list[Problem]):
    if not isinstance(data, dict):
        problems.append(problem(path, "a table", data))
        return _INVALID
    spec = _fields(cls)
    known = [key for _, key, _, _ in spec]
    removed = getattr(cls, "removed_keys", {})
    before = len(problems)
    for key in data:
        if key in removed:
            problems.append(Problem(_join(path, key), f"no such key: {removed[key]}"))
        elif key not in known:
            problems.append(problem(_join(path, key), "one of the keys " + one_of(known, key)[7:],
                                    found="an unknown key"))
    kwargs = {}
    for attr, key, tp, required in spec:
        if key in data:
            kwargs[attr] = convert(tp, data[key], _join(path, key), problems)
        elif required:
            problems.append(problem(_join(path, key), type_text(tp), found="nothing (a required key)"))
    if len(problems) > before:
        return _INVALID
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        problems.extend(p.under(path) for p in exc.items)
        return _INVALID


def build(cls, data, source: str | Path, path: str = "", error: type[ConfigError] | None = None):
    """Schema `cls` from the plain data of a TOML table; raises `error` (default: the class's `error`, else
    ConfigError) naming `source` with every problem found."""
    problems: list[Problem] = []
    result = convert(cls, data, path, problems)
    if problems or result is _INVALID:
        raise (error or getattr(cls, "error", ConfigError))(source, problems)
    return result


# --- construction-time checks -----------------------------------------------------------------------------
class Checked:
    """A dataclass mixin: every construction checks the fields' Annotated constraints (and types), then the
    class's `rules()`, and raises `error` (a ConfigError subclass) with every problem found."""

    error: typing.ClassVar[type[ConfigError]] = ConfigError
    source: typing.ClassVar[str] = "<parameters>"

    def __post_init__(self):
        found = list(tree_problems(self))
        if found:
            raise self.error(self.source, found)

    def rules(self) -> Iterable[Problem]:
        """Rules between fields (none by default); paths relative to this object."""
        return ()


def field_problems(obj) -> Iterable[Problem]:
    """The fields of dataclass `obj` that break their type or constraints (the dataclasses it holds are
    checked by `tree_problems`)."""
    for attr, key, tp, _ in _fields(type(obj)):
        value = getattr(obj, attr)
        problems: list[Problem] = []
        convert(tp, value, key, problems)
        yield from problems


def tree_problems(obj, prefix: str = "") -> Iterable[Problem]:
    """Every problem of dataclass `obj` and of the dataclasses it holds (fields, then `rules()` where the
    fields are valid), with paths under `prefix`: a whole tree re-checked after a change in place."""
    own = list(field_problems(obj))
    if not own and isinstance(obj, Checked):
        own = list(obj.rules())
    yield from (p.under(prefix) for p in own)
    for attr, key, _, _ in _fields(type(obj)):
        value = getattr(obj, attr)
        path = _join(prefix, key)
        if dataclasses.is_dataclass(value):
            yield from tree_problems(value, path)
        elif isinstance(value, (list, dict)):
            items = value.items() if isinstance(value, dict) else enumerate(value)
            for k, item in items:
                if dataclasses.is_dataclass(item):
                    yield from tree_problems(item, _join(path, k) if isinstance(value, dict) else f"{path}[{k}]")


# --- TOML files ---------------------------------------------------------------------------------------------
def read_text(path: str | Path, error: type[ConfigError] = ConfigError, what: str = "file") -> str:
    """The text of a configuration file; a missing or unreadable one raises `error` naming the file."""
    path = Path(path)
    try:
        return path.read_text()
    except FileNotFoundError:
        raise error(path, [Problem("", f"no such {what}")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(path, [Problem("", f"cannot read the {what}: {getattr(exc, 'strerror', None) or exc}")]) \
            from None


def read_toml(path: str | Path, error: type[ConfigError] = ConfigError, what: str = "file") -> dict:
    """The table of a TOML file; a missing, unreadable or malformed file raises `error` naming the file."""
    return parse_toml(read_text(path, error, what), path, error)


def parse_toml(text: str, source: str | Path, error: type[ConfigError] = ConfigError) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(source, [Problem("", f"not valid TOML: {exc}")]) from None
