"""The sweep file (TOML) and every check made on it before anything runs (docs/sweeps.md, "The sweep file").

    [sweep]
    system = "scenarios/pd_rom_impulse.toml"   # or a list of system files: each case runs on each
    samples = 8                                 # Monte Carlo samples per grid point (default 1)
    seed = 1                                    # sampling seed; every case's scenario seed derives from it
    method = "monte-carlo"                      # or "latin-hypercube"
    case_seeds = ["plant.seed"]                 # FMU integer parameters that also get the case's seed
    rank_by = "tip.plant.beam1.tip_deflection.rms_m"   # the metric that orders the worst cases
    worst = 10                                  # how many worst cases the report lists

    [sweep.vary]
    "plant.params.beams[*].youngs_modulus" = { factor = { uniform = [0.8, 1.2] } }
    "scenario.sources[1].amplitude" = { values = [5.0, 10.0, 20.0] }

A vary entry is a draw, `{ factor = DRAW }` (the draw multiplies the nominal value) or `DRAW` (the draw is the
value), with DRAW one of

    { uniform = [low, high] }
    { log_uniform = [low, high] }                      low > 0; log of the value uniform
    { normal = [mean, std], truncate = [low, high] }   truncate optional; -inf / inf allowed
    { values = [v1, v2, ...] }                         a grid dimension: every case table row is repeated
                                                       for every value (several lists: their product)

Paths are relative to the sweep file, else to the current folder. The dataclasses below are the schema
(core/schema.py, the loader of every configuration file): `parse_sweep` reports every problem of the file at
once (types, unknown or missing keys, ranges, draws), each with its field path, what it expects and what it
found, in one SweepFileError naming the file. The keys are checked against the system files in plan.py.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from flexsat.core.schema import (Checked, ConfigError, Length, Problem, Range, build, parse_toml, problem,
                                 read_text)

METHODS = ("monte-carlo", "latin-hypercube")
DRAWS = ("uniform", "log_uniform", "normal", "values")
PAIR = Annotated[list[float], Length(2)]


class SweepFileError(ConfigError):
    """The sweep file is wrong; `problems` lists every problem found, each naming its field."""

    what = "sweep file"


class _Section(Checked):
    error = SweepFileError
    source = "<sweep>"


@dataclass
class DrawTable(_Section):
    """One draw: exactly one of the keys below (truncate only with normal)."""
    uniform: PAIR | None = None
    log_uniform: PAIR | None = None
    normal: PAIR | None = None                               # [mean, std]
    truncate: Annotated[list[Any], Length(2)] | None = None  # [low, high] of a normal; -inf / inf allowed
    values: Annotated[list[Any], Length(minimum=1)] | None = None

    def kinds(self) -> list[str]:
        return [k for k in DRAWS if getattr(self, k) is not None]

    def rules(self):
        kinds = self.kinds()
        if len(kinds) != 1:
            yield Problem("", f"exactly one of {', '.join(DRAWS)}", f"{kinds or 'none'}")
            return
        kind, args = kinds[0], getattr(self, kinds[0])
        if self.truncate is not None and kind != "normal":
            yield Problem("truncate", "truncate with a normal draw only", f"a {kind} draw")
        if kind == "values":
            if len({type(a) for a in args}) != 1 or not all(isinstance(a, (int, float, bool, str)) for a in args):
                yield problem("values", "a list of numbers, integers, booleans or strings, all of one type", args)
        elif kind in ("uniform", "log_uniform") and not args[0] < args[1]:
            yield problem(kind, "[low, high] with low < high", args)
        elif kind == "log_uniform" and args[0] <= 0:
            yield problem(kind, "[low, high] with low > 0", args)
        elif kind == "normal":
            if args[1] <= 0:
                yield problem(kind, "[mean, std] with std > 0", args)
            elif self.truncate is not None:
                yield from _truncation_problems(args, self.truncate)

    def draw(self) -> "Draw":
        kind = self.kinds()[0]
        args = tuple(getattr(self, kind))
        truncate = tuple(float(t) for t in self.truncate) if self.truncate else (-math.inf, math.inf)
        return Draw(kind, args if kind == "values" else tuple(map(float, args)), truncate)


def _truncation_problems(normal: list[float], truncate: list) -> list[Problem]:
    if not all(isinstance(t, (int, float)) and not isinstance(t, bool) and not math.isnan(t) for t in truncate) \
            or not truncate[0] < truncate[1]:
        return [problem("truncate", "[low, high] with low < high (-inf, inf allowed)", truncate)]
    mean, std = normal
    if truncate[0] >= mean + 8 * std or truncate[1] <= mean - 8 * std:
        return [problem("truncate", f"bounds that leave some probability to normal {normal}", truncate)]
    return []


@dataclass
class VaryEntry(DrawTable):
    """A draw (the value) or { factor = DRAW } (the draw multiplies the nominal value)."""
    factor: DrawTable | None = None

    def rules(self):
        if self.factor is None:
            yield from super().rules()
        elif self.kinds() or self.truncate is not None:
            yield Problem("", "{ factor = DRAW } and nothing besides", f"also {self.kinds() or ['truncate']}")


@dataclass
class SweepSection(_Section):
    system: Any                                              # a file or a list of files
    vary: dict[str, VaryEntry]
    samples: Annotated[int, Range(1)] = 1
    seed: Annotated[int, Range(0)] = 0
    method: Literal["monte-carlo", "latin-hypercube"] = "monte-carlo"
    case_seeds: list[str] = field(default_factory=list)
    rank_by: str | None = None
    worst: Annotated[int, Range(0)] = 10

    def rules(self):
        names = [self.system] if isinstance(self.system, str) else self.system
        if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
            yield problem("system", "a system file or a list of them", self.system)
        if not self.vary:
            yield Problem("vary", 'something to vary, e.g. "scenario.sources[1].amplitude" = '
                                  "{ values = [5.0, 10.0] }", "nothing")
        for k, name in enumerate(self.case_seeds):
            if "." not in name:
                yield problem(f"case_seeds[{k}]", 'an FMU parameter as "fmu.parameter"', name)


@dataclass
class SweepFile(_Section):
    sweep: SweepSection


@dataclass(frozen=True)
class Draw:
    """How one varied quantity is drawn: kind in DRAWS, `args` its numbers (values: the list)."""
    kind: str
    args: tuple
    truncate: tuple = (-math.inf, math.inf)

    @property
    def is_grid(self) -> bool:
        return self.kind == "values"


@dataclass(frozen=True)
class Variation:
    key: str                    # as written: "plant.params.beams[*].youngs_modulus"
    draw: Draw
    factor: bool                # the draw multiplies the nominal value

    @property
    def column(self) -> str:
        """The column of cases.csv holding the drawn number (a factor is marked as one)."""
        return f"{self.key}:factor" if self.factor else self.key


@dataclass
class SweepSpec:
    path: Path | None
    text: str
    systems: list[Path]
    samples: int
    seed: int
    method: str
    variations: list[Variation]
    case_seeds: list[str] = field(default_factory=list)
    rank_by: str | None = None
    worst: int = 10


def load_sweep(path) -> SweepSpec:
    path = Path(path)
    return parse_sweep(read_text(path, SweepFileError, "sweep file"), path)


def _system_files(raw, path: Path | None, problems: list[Problem]) -> list[Path]:
    """The system files named by sweep.system (a name or a list), relative to the sweep file or the cwd."""
    names = [raw] if isinstance(raw, str) else raw if isinstance(raw, list) else []
    systems = []
    for k, name in enumerate(names):
        if not isinstance(name, str):
            continue                         # the schema's rules name it
        candidates = ([path.parent / name] if path else []) + [Path.cwd() / name]
        hit = next((c for c in candidates if c.is_file()), None)
        if hit is None:
            at = "sweep.system" + (f"[{k}]" if isinstance(raw, list) else "")
            problems.append(problem(at, "a system file relative to the sweep file or the current folder", name,
                                    f"no file {name!r}"))
        else:
            systems.append(hit.resolve())
    return systems


def parse_sweep(text: str, path: Path | None = None) -> SweepSpec:
    """The sweep of TOML `text` (read from `path`); every problem in one SweepFileError naming the file."""
    where = str(path) if path else "<sweep>"
    data = parse_toml(text, where, SweepFileError)
    problems: list[Problem] = []
    try:
        spec = build(SweepFile, data, where).sweep
    except SweepFileError as exc:
        problems, spec = list(exc.items), None
    raw = data.get("sweep", {}).get("system") if isinstance(data.get("sweep"), dict) else None
    systems = _system_files(raw, path, problems)
    if problems:
        raise SweepFileError(where, problems)
    variations = [Variation(key, (entry.factor or entry).draw(), entry.factor is not None)
                  for key, entry in spec.vary.items()]
    return SweepSpec(path=path, text=text, systems=systems, samples=spec.samples, seed=spec.seed,
                     method=spec.method, variations=variations, case_seeds=spec.case_seeds, rank_by=spec.rank_by,
                     worst=spec.worst)
