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

Paths are relative to the sweep file, else to the current folder. `parse_sweep` checks the structure and the
draws; the keys are checked against the system files in plan.py. Every problem is collected and raised together
in one SweepFileError naming the file and the field.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

METHODS = ("monte-carlo", "latin-hypercube")
SWEEP_KEYS = {"system", "samples", "seed", "method", "case_seeds", "rank_by", "worst", "vary"}
DRAWS = {"uniform", "log_uniform", "normal", "values"}


class SweepFileError(ValueError):
    """The sweep file is wrong; `problems` lists every problem found, each naming its field."""

    def __init__(self, source: str, problems: list[str]):
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{source}: {len(self.problems)} problem(s) in the sweep file:\n{lines}")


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
    try:
        text = path.read_text()
    except OSError as exc:
        raise SweepFileError(str(path), [f"cannot read the file: {exc.strerror}"]) from exc
    return parse_sweep(text, path)


def parse_sweep(text: str, path: Path | None = None) -> SweepSpec:
    where = str(path) if path else "<sweep>"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepFileError(where, [f"not valid TOML: {exc}"]) from exc
    problems: list[str] = []
    for key in sorted(set(data) - {"sweep"}):
        problems.append(f"unknown section [{key}]; the file has one section, [sweep]")
    sweep = data.get("sweep")
    if not isinstance(sweep, dict):
        raise SweepFileError(where, problems + ["[sweep]: missing (a table with system, samples, seed, vary)"])
    for key in sorted(set(sweep) - SWEEP_KEYS):
        problems.append(f"sweep: unknown key {key!r}; allowed: {sorted(SWEEP_KEYS)}")

    systems = _systems(sweep.get("system"), path, problems)
    samples = _integer(sweep, "samples", 1, 1, problems)
    seed = _integer(sweep, "seed", 0, 0, problems)
    worst = _integer(sweep, "worst", 10, 0, problems)
    method = sweep.get("method", "monte-carlo")
    if method not in METHODS:
        problems.append(f"sweep.method: {method!r} is unknown; use one of {list(METHODS)}")
    case_seeds = sweep.get("case_seeds", [])
    if not (isinstance(case_seeds, list) and all(isinstance(s, str) and "." in s for s in case_seeds)):
        problems.append(f"sweep.case_seeds: must be a list of \"fmu.parameter\" names, got {case_seeds!r}")
        case_seeds = []
    rank_by = sweep.get("rank_by")
    if rank_by is not None and not isinstance(rank_by, str):
        problems.append(f"sweep.rank_by: must be a metric column name, got {rank_by!r}")
        rank_by = None

    variations = []
    vary = sweep.get("vary", {})
    if not isinstance(vary, dict):
        problems.append("sweep.vary: must be a table of \"key\" = { ... } entries")
        vary = {}
    for key, entry in vary.items():
        variation = _variation(key, entry, problems)
        if variation is not None:
            variations.append(variation)
    if not vary:
        problems.append("sweep.vary: nothing varies; add entries such as "
                        "\"scenario.sources[1].amplitude\" = { values = [5.0, 10.0] }")
    if problems:
        raise SweepFileError(where, problems)
    return SweepSpec(path=path, text=text, systems=systems, samples=samples, seed=seed, method=method,
                     variations=variations, case_seeds=case_seeds, rank_by=rank_by, worst=worst)


def _systems(raw, path: Path | None, problems: list) -> list[Path]:
    names = [raw] if isinstance(raw, str) else raw
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        problems.append(f"sweep.system: must be a system file or a list of them, got {raw!r}")
        return []
    found = []
    for name in names:
        candidates = ([path.parent / name] if path else []) + [Path.cwd() / name]
        hit = next((c for c in candidates if c.is_file()), None)
        if hit is None:
            problems.append(f"sweep.system: no file {name!r} relative to the sweep file or the current folder")
        else:
            found.append(hit.resolve())
    return found


def _integer(table: dict, key: str, default: int, minimum: int, problems: list) -> int:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        problems.append(f"sweep.{key}: must be an integer >= {minimum}, got {value!r}")
        return default
    return value


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _variation(key: str, entry, problems: list) -> Variation | None:
    where = f"sweep.vary.\"{key}\""
    if not isinstance(entry, dict):
        problems.append(f"{where}: must be a table such as {{ factor = {{ uniform = [0.8, 1.2] }} }}")
        return None
    factor = "factor" in entry
    if factor:
        if set(entry) != {"factor"} or not isinstance(entry["factor"], dict):
            problems.append(f"{where}: {{ factor = DRAW }} takes nothing besides the draw table, got {entry!r}")
            return None
        entry = entry["factor"]
    draw = _draw(where + (".factor" if factor else ""), entry, problems)
    return Variation(key, draw, factor) if draw is not None else None


def _draw(where: str, entry: dict, problems: list) -> Draw | None:
    kinds = sorted(set(entry) & DRAWS)
    extra = sorted(set(entry) - DRAWS - {"truncate"})
    if len(kinds) != 1 or extra:
        problems.append(f"{where}: needs exactly one of {sorted(DRAWS)} (plus truncate for normal), got {entry!r}")
        return None
    kind = kinds[0]
    args = entry[kind]
    if kind == "values":
        if not isinstance(args, list) or not args or len({type(a) for a in args}) != 1 \
                or not all(isinstance(a, (int, float, bool, str)) for a in args):
            problems.append(f"{where}.values: must be a non-empty list of values of one type, got {args!r}")
            return None
        if "truncate" in entry:
            problems.append(f"{where}: truncate applies to a normal draw only")
        return Draw(kind, tuple(args))
    if not (isinstance(args, list) and len(args) == 2 and all(_number(a) and math.isfinite(a) for a in args)):
        problems.append(f"{where}.{kind}: must be two finite numbers, got {args!r}")
        return None
    a, b = map(float, args)
    truncate = (-math.inf, math.inf)
    if kind in ("uniform", "log_uniform") and not a < b:
        problems.append(f"{where}.{kind}: needs low < high, got {args!r}")
    if kind == "log_uniform" and a <= 0:
        problems.append(f"{where}.log_uniform: needs low > 0, got {args!r}")
    if kind == "normal":
        if b <= 0:
            problems.append(f"{where}.normal: needs [mean, std] with std > 0, got {args!r}")
        raw = entry.get("truncate", [-math.inf, math.inf])
        if not (isinstance(raw, list) and len(raw) == 2 and all(_number(t) for t in raw) and raw[0] < raw[1]):
            problems.append(f"{where}.truncate: must be [low, high] with low < high (inf allowed), got {raw!r}")
        else:
            truncate = (float(raw[0]), float(raw[1]))
            if b > 0 and (truncate[0] >= a + 8 * b or truncate[1] <= a - 8 * b):
                problems.append(f"{where}.truncate: {raw!r} leaves no probability of normal {args!r}")
    elif "truncate" in entry:
        problems.append(f"{where}: truncate applies to a normal draw only")
    return Draw(kind, (a, b), truncate)
