"""The fixed-step co-simulation master (docs/cosim.md, "Stepping").

Communication points t_k = t_0 + k h, accumulated as t_{k+1} = t_k + h (the sum an FMU forms itself, so an FMU
that rejects a time discontinuity sees none). In every step the master evaluates the scenario sources at t_k
(zero-order hold over the step) and then, in one of two orders:

    Gauss-Seidel   for each FMU in `sequence`: inputs <- the latest outputs (those of FMUs earlier in the
                   sequence are already at t_{k+1}), doStep(t_k, h), read its outputs
    Jacobi         all inputs <- the outputs at t_k, then every FMU steps (the order does not matter)

After each doStep the FMU's status is checked (fmpy raises for error/fatal; discard is a rejection) and its real
outputs for NaN/Inf. With rollback enabled, every FMU's state is saved before a step; a rejected step (discard,
a non-finite output, an output changing by more than its `max_change`) restores all FMUs and is redone as two
half steps, recursively, up to `max_refinements` times; results stay on the communication grid. Without
rollback, or when refinement is exhausted, the run stops with a `StepFailure` that names the FMU, the step,
the time and the variable, and every row before that step stays on disk.

Initialisation: FMUs are instantiated, given their start values, and initialised one by one in `sequence`,
each with inputs from the outputs known so far (start values, else 0). Outputs an FMU cannot give before its
first step (a get error or a non-finite value) take their start value, else 0, and a note says so.
"""
from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass, field

import numpy as np
from fmpy.fmi1 import FMICallException

from flexsat.plant.disturbances import DisturbanceSet

from .recorder import Recorder
from .slave import Slave, StepDiscarded, type_category
from .system import CheckedSystem


@dataclass
class StepFailure:
    step: int                       # communication step k (from t_{k-1} to t_k; 0 = initialisation)
    time: float                     # [s] where the failing (sub)step started
    fmu: str | None
    variable: str | None
    reason: str

    def message(self) -> str:
        where = "initialisation" if self.step == 0 else f"step {self.step} (t = {self.time:.6g} s)"
        who = f"FMU {self.fmu!r}" if self.fmu else "master"
        var = f", variable {self.variable!r}" if self.variable else ""
        return f"{where}: {who}{var}: {self.reason}"


@dataclass
class RunResult:
    status: str                     # "completed", "terminated" (an FMU asked to stop) or "failed"
    steps: int                      # communication steps completed
    time: float                     # [s] last communication point reached
    wall_time: float                # [s]
    rejections: int = 0             # steps redone after a rollback
    failure: StepFailure | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status != "failed"

    @property
    def message(self) -> str:
        if self.failure:
            return self.failure.message()
        return f"{self.status}: {self.steps} steps to t = {self.time:.6g} s"

    def to_dict(self) -> dict:
        d = {"status": self.status, "steps": self.steps, "time": self.time, "wall_time": self.wall_time,
             "rejections": self.rejections, "message": self.message, "notes": self.notes}
        if self.failure:
            d["failure"] = {"step": self.failure.step, "time": self.failure.time, "fmu": self.failure.fmu,
                            "variable": self.failure.variable, "reason": self.failure.reason}
        return d


class _Rejected(Exception):
    def __init__(self, fmu: str, variable: str | None, reason: str):
        super().__init__(reason)
        self.fmu, self.variable, self.reason = fmu, variable, reason


class _Failed(_Rejected):
    pass


class _Terminated(Exception):
    pass


def _ordered(variables) -> list:
    """Real (FMI 2 Real, FMI 3 Float64) ports first: they use the slave's fast buffer path."""
    fast = [v for v in variables if v.type in ("Real", "Float64")]
    return fast + [v for v in variables if v.type not in ("Real", "Float64")]


class Master:
    """Runs a checked system, writing every communication point to `recorder`.

    Args:
        system: from `cosim.system.check_system`.
        recorder: where rows go (`Recorder`), its columns `system.record` in order.
        progress: optional callable progress(k, n) after each communication step.
    """

    def __init__(self, system: CheckedSystem, recorder: Recorder, progress=None):
        self.system = system
        self.desc = system.description
        self.recorder = recorder
        self.progress = progress
        self.sequence = list(self.desc.sequence)
        self.slaves: dict[str, Slave] = {}
        self.notes: list[str] = []
        self._layout()

    # --- signal layout --------------------------------------------------------------------------------------
    def _layout(self) -> None:
        s = self.system
        needed = {a.name for a, _ in s.connections} | {p.name for p in s.record} | set(self.desc.rollback.max_change)
        driven = {b.name for _, b in s.connections} | {p.name for p, _ in s.sources}
        self.out_vars, self.in_vars = {}, {}
        out_pos, in_pos = {}, {}
        self._out_slice, self._in_slice = {}, {}
        n_out = n_in = 0
        for name in self.sequence:
            outs = _ordered([v for v in s.outputs(name) if f"{name}.{v.name}" in needed])
            ins = _ordered([v for v in s.inputs(name) if f"{name}.{v.name}" in driven])
            self.out_vars[name], self.in_vars[name] = outs, ins
            self._out_slice[name] = slice(n_out, n_out + len(outs))
            self._in_slice[name] = slice(n_in, n_in + len(ins))
            for v in outs:
                out_pos[f"{name}.{v.name}"] = n_out
                n_out += 1
            for v in ins:
                in_pos[f"{name}.{v.name}"] = n_in
                n_in += 1
        self.out = np.zeros(n_out)
        self.inp = np.zeros(n_in)
        self.out_names = {p: n for n, p in out_pos.items()}
        # Real outputs checked for NaN/Inf: the fast-path ones lead each FMU's slice (then Float32 ones).
        self._real_out = {name: slice(self._out_slice[name].start, self._out_slice[name].start + sum(
            type_category(v.type) == "real" for v in self.out_vars[name])) for name in self.sequence}
        # Connections, per target FMU and for all (Jacobi).
        self._gather = {}
        for name in self.sequence:
            pairs = [(in_pos[b.name], out_pos[a.name]) for a, b in s.connections if b.fmu == name]
            self._gather[name] = (np.array([p[0] for p in pairs], dtype=int), np.array([p[1] for p in pairs],
                                                                                        dtype=int))
        self._gather_all = (np.concatenate([g[0] for g in self._gather.values()] + [np.zeros(0, int)]),
                            np.concatenate([g[1] for g in self._gather.values()] + [np.zeros(0, int)]))
        # Scenario sources.
        self._disturbances = DisturbanceSet([src for _, src in s.sources])
        self._source_names = list(dict.fromkeys(p.name for p, _ in s.sources))
        self._source_idx = np.array([in_pos[n] for n in self._source_names], dtype=int)
        # One source per port (the usual case): evaluate each source straight into its input.
        self._direct_sources = [src for _, src in s.sources] if len(self._source_names) == len(s.sources) else None
        self._direct_idx = np.array([in_pos[p.name] for p, _ in s.sources], dtype=int)
        # Recording: columns from the output and the input arrays.
        rec_out = [(k, out_pos[p.name]) for k, p in enumerate(s.record) if p.variable.causality == "output"]
        rec_in = [(k, in_pos[p.name]) for k, p in enumerate(s.record) if p.variable.causality == "input"
                  and p.name in in_pos]
        self._rec_out = (np.array([a for a, _ in rec_out], dtype=int), np.array([b for _, b in rec_out], dtype=int))
        self._rec_in = (np.array([a for a, _ in rec_in], dtype=int), np.array([b for _, b in rec_in], dtype=int))
        undriven = [(k, p) for k, p in enumerate(s.record) if p.variable.causality == "input" and p.name not in in_pos]
        self._row = np.zeros(len(s.record))
        for k, p in undriven:       # an input nobody drives holds its start value (or a parameter override)
            spec = self.desc.fmus[p.fmu].parameters
            self._row[k] = float(spec.get(p.variable.name, _start(p.variable)))
        # Rollback bounds.
        self._change_idx = np.array([out_pos[n] for n in self.desc.rollback.max_change], dtype=int)
        self._change_bound = np.array(list(self.desc.rollback.max_change.values()), dtype=float)

    # --- run ---------------------------------------------------------------------------------------------------
    def run(self) -> RunResult:
        d = self.desc
        n = d.n_steps
        t0 = wallclock.perf_counter()
        t, k, status, failure = d.start_time, 0, "completed", None
        self._rejections = 0
        try:
            self._initialize()
            self._record(t)
            step = self._step_gauss_seidel if d.order == "gauss-seidel" else self._step_jacobi
            rollback = d.rollback.enabled
            for k in range(1, n + 1):
                try:
                    t = self._advance(step, t, d.step, 0) if rollback else self._attempt(step, t, d.step)
                except _Terminated as exc:
                    t = float(exc.args[0])
                    self._record(t)
                    status = "terminated"
                    self.notes.append(f"FMU {exc.args[1]!r} asked to terminate at t = {t:.6g} s")
                    break
                self._record(t)
                if self.progress is not None:
                    self.progress(k, n)
            else:
                k = n
        except _Rejected as exc:
            status = "failed"
            failure = StepFailure(k, self._failed_at, exc.fmu, exc.variable, exc.reason)
        except KeyboardInterrupt:
            status = "failed"
            failure = StepFailure(k, t, None, None, "interrupted by the user")
        finally:
            for slave in self.slaves.values():
                slave.close()
        steps = k if status != "failed" else max(k - 1, 0)
        return RunResult(status, steps, float(self.recorder.time[-1]) if self.recorder.rows else d.start_time,
                         wallclock.perf_counter() - t0, self._rejections, failure, self.notes)

    def _record(self, t: float) -> None:
        row = self._row
        row[self._rec_out[0]] = self.out[self._rec_out[1]]
        row[self._rec_in[0]] = self.inp[self._rec_in[1]]
        self.recorder.write(t, row)

    # --- initialisation ------------------------------------------------------------------------------------
    def _initialize(self) -> None:
        d, s = self.desc, self.system
        self._failed_at = d.start_time
        for name in self.sequence:
            for v in self.out_vars[name]:
                self.out[self._pos_out(name, v)] = _start(v)
        for name in self.sequence:
            slave = self._call(name, "instantiate", lambda n=name: self._make_slave(n))
            params = d.fmus[name].parameters
            md_vars = {v.name: v for v in s.model_descriptions[name].modelVariables}
            for var, value in params.items():
                self._call(name, f"setting {var} = {value!r}", lambda: slave.set_value(md_vars[var], value), var)
            self._call(name, "entering initialisation", lambda: slave.enter_initialization(d.start_time,
                                                                                            d.stop_time))
        self._apply_sources(d.start_time)
        for name in self.sequence:
            slave = self.slaves[name]
            dst, src = self._gather[name]
            self.inp[dst] = self.out[src]
            self._call(name, "setting inputs", lambda: slave.set_inputs(self.inp))
            self._call(name, "exiting initialisation", slave.exit_initialization)
            self._initial_outputs(name, slave)

    def _make_slave(self, name: str) -> Slave:
        s = self.system
        slave = Slave(name, s.paths[name], s.model_descriptions[name])
        self.slaves[name] = slave
        slave.bind(self.in_vars[name], self.inp, self._in_slice[name].start,
                   self.out_vars[name], self.out, self._out_slice[name].start)
        slave.instantiate()
        return slave

    def _initial_outputs(self, name: str, slave: Slave) -> None:
        sl = self._out_slice[name]
        before = self.out[sl].copy()
        try:
            slave.get_outputs(self.out)
        except FMICallException as exc:
            if exc.status >= 4:
                raise _Failed(name, None, f"reading the initial outputs: {exc}") from exc
            self.out[sl] = before
            self.notes.append(f"FMU {name!r} gives no outputs before its first step ({exc}); "
                              "using their start values (else 0)")
            return
        bad = ~np.isfinite(self.out[sl])
        if bad.any():
            names = [v.name for v, b in zip(self.out_vars[name], bad) if b]
            self.out[sl][bad] = before[bad]
            self.notes.append(f"FMU {name!r} gives non-finite outputs before its first step {names}; using "
                              "their start values (else 0)")

    def _pos_out(self, name: str, v) -> int:
        return self._out_slice[name].start + self.out_vars[name].index(v)

    def _call(self, name: str, what: str, fn, variable: str | None = None):
        try:
            return fn()
        except FMICallException as exc:
            raise _Failed(name, variable, f"{what}: {exc}") from exc
        except Exception as exc:  # noqa: BLE001 - e.g. "Failed to instantiate model" from fmpy
            raise _Failed(name, variable, f"{what}: {type(exc).__name__}: {exc}") from exc

    # --- stepping -----------------------------------------------------------------------------------------
    def _apply_sources(self, t: float) -> None:
        if self._direct_sources is not None:
            if self._direct_sources:
                self.inp[self._direct_idx] = [src.value(t) for src in self._direct_sources]
        else:                   # several sources on one port: their sum (plant.disturbances.DisturbanceSet)
            self.inp[self._source_idx] = self._disturbances.vector(t, self._source_names)

    def _advance(self, step, t: float, h: float, depth: int) -> float:
        """One (sub)step with rollback: save, try, on rejection restore and redo as two half steps."""
        for name in self.sequence:
            self._call(name, "getting the FMU state", self.slaves[name].save_state)
        previous = self.out[self._change_idx].copy()
        try:
            t_next = self._attempt(step, t, h)
            if self._change_idx.size:
                jump = np.abs(self.out[self._change_idx] - previous) > self._change_bound
                if jump.any():
                    j = int(np.argmax(jump))
                    full = self.out_names[int(self._change_idx[j])]
                    raise _Rejected(full.split(".", 1)[0], full.split(".", 1)[1],
                                    f"changed by {abs(self.out[self._change_idx[j]] - previous[j]):.4g} in one "
                                    f"step, more than max_change {self._change_bound[j]:.4g}")
            return t_next
        except _Failed:
            raise
        except _Rejected as exc:
            if depth >= self.desc.rollback.max_refinements:
                raise _Failed(exc.fmu, exc.variable, exc.reason + (
                    f" (still after {depth} step halvings, step {h:.4g} s)" if depth else "")) from exc
            for name in self.sequence:
                self._call(name, "setting the FMU state", self.slaves[name].restore_state)
            self.out[self._change_idx] = previous
            self._rejections += 1
            t_mid = self._advance(step, t, h / 2, depth + 1)
            return self._advance(step, t_mid, h / 2, depth + 1)

    def _attempt(self, step, t: float, h: float) -> float:
        self._failed_at = t
        self._apply_sources(t)
        step(t, h)
        return t + h

    def _step_gauss_seidel(self, t: float, h: float) -> None:
        for name in self.sequence:
            dst, src = self._gather[name]
            if dst.size:
                self.inp[dst] = self.out[src]
            self._step_one(name, t, h)

    def _step_jacobi(self, t: float, h: float) -> None:
        dst, src = self._gather_all
        if dst.size:
            self.inp[dst] = self.out[src]
        for name in self.sequence:
            self._step_one(name, t, h)

    def _step_one(self, name: str, t: float, h: float) -> None:
        slave = self.slaves[name]
        try:
            slave.set_inputs(self.inp)
            result = slave.do_step(t, h)
            slave.get_outputs(self.out)
        except StepDiscarded as exc:
            raise _Rejected(name, None, f"discarded the step from t = {t:.6g} s by {h:.4g} s ({exc})") from exc
        except FMICallException as exc:
            raise _Failed(name, None, str(exc)) from exc
        real = self.out[self._real_out[name]]
        # One reduction finds any NaN/Inf (a sum of finite values is finite unless it overflows: then look closer).
        if not math.isfinite(np.add.reduce(real)) and not np.isfinite(real).all():
            j = int(np.argmin(np.isfinite(real)))
            full = self.out_names[self._real_out[name].start + j]
            raise _Rejected(name, full.split(".", 1)[1], f"output is {real[j]!r} at t = {t + h:.6g} s")
        if result.terminate:
            raise _Terminated(t + h, name)


def _start(variable) -> float:
    """A variable's start value as a float (False/True -> 0/1), 0 if it has none."""
    if variable.start is None:
        return 0.0
    text = str(variable.start).strip().lower()
    if text in ("true", "false"):
        return float(text == "true")
    return float(text.split()[0])
