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

An FMU that ends the simulation (FMI 2: doStep returns discard and fmi2GetBooleanStatus(fmi2Terminated) is
true; FMI 3: doStep returns terminateSimulation) ends the run as completed, never retried by halving: if it
completed the step (FMI 3, lastSuccessfulTime = t + h), the other FMUs complete it too and the run ends at
t + h with that row; otherwise the run ends at the last recorded row. `RunResult.ended_by` names the FMU, the
time and the reason.

Initialisation: FMUs are instantiated, given their start values, and initialised one by one in `sequence`
(except that FMUs no connection feeds exit initialisation first, so that a source's initial output reaches
the FMUs it drives), each with inputs from the outputs known so far (start values, else 0). An error status from a get call then
stops the run at initialisation naming the FMU and the call; outputs an FMU cannot give before its first step
(a discard, or a non-finite value) take their start value, else 0, and a note says so.

Signals live in two lanes (cosim/slave.py): float64 arrays for Real/Float32/Boolean ports, object arrays of
Python ints for integer ports (Int64 and UInt64 exactly); a connection joins ports of one lane.

Where every FMU is a native FMI 2.0 FMU exchanging Real ports only and rollback is off, the steps run in chunks
through the compiled loop of cosim/stepping.py (the same calls, checks, rows and failures; the progress callback
once per chunk); elsewhere, or with `compiled=False`, in the Python loop below.
"""
from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass, field

import numpy as np
from fmpy.fmi1 import FMICallException

from flexsat.plant.disturbances import DisturbanceSet

from .recorder import Recorder
from .slave import ERROR, InputOutOfRange, Lane, Slave, StepDiscarded, type_category
from .stepping import CHUNK, STOP_GET, STOP_NOT_FINITE, STOP_SET, STOP_STEP, CompiledLoop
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
class EndedBy:
    """An FMU ended the simulation before the stop time."""
    fmu: str
    time: float                     # [s] where the run ended (its last row)
    reached: float | None           # [s] the FMU's last successful time, if it told
    reason: str

    def message(self) -> str:
        return f"FMU {self.fmu!r} ended the simulation at t = {self.time:.6g} s ({self.reason})"


@dataclass
class RunResult:
    status: str                     # "completed" (to the stop time, or ended by an FMU: `ended_by`) or "failed"
    steps: int                      # communication steps completed
    time: float                     # [s] last communication point reached
    wall_time: float                # [s]
    rejections: int = 0             # steps redone after a rollback
    failure: StepFailure | None = None
    notes: list[str] = field(default_factory=list)
    ended_by: EndedBy | None = None

    @property
    def ok(self) -> bool:
        return self.status != "failed"

    @property
    def message(self) -> str:
        if self.failure:
            return self.failure.message()
        text = f"{self.status}: {self.steps} steps to t = {self.time:.6g} s"
        return text + (f"; {self.ended_by.message()}" if self.ended_by else "")

    def to_dict(self) -> dict:
        d = {"status": self.status, "steps": self.steps, "time": self.time, "wall_time": self.wall_time,
             "rejections": self.rejections, "message": self.message, "notes": self.notes}
        if self.failure:
            d["failure"] = {"step": self.failure.step, "time": self.failure.time, "fmu": self.failure.fmu,
                            "variable": self.failure.variable, "reason": self.failure.reason}
        if self.ended_by:
            e = self.ended_by
            d["ended_by"] = {"fmu": e.fmu, "time": e.time, "reached": e.reached, "reason": e.reason}
        return d


class _Rejected(Exception):
    def __init__(self, fmu: str, variable: str | None, reason: str):
        super().__init__(reason)
        self.fmu, self.variable, self.reason = fmu, variable, reason


class _Failed(_Rejected):
    pass


class _Terminated(Exception):
    """An FMU ended the simulation: the run ends at `time` (recorded there if `completed`)."""

    def __init__(self, time: float, completed: bool, fmu: str, reached: float | None, reason: str):
        super().__init__(reason)
        self.time, self.completed, self.fmu, self.reached, self.reason = time, completed, fmu, reached, reason


def _float_lane(variables) -> list:
    """Real/Float64 ports first (the slave's fast buffer path), then Float32, then Boolean."""
    rank = {"Real": 0, "Float64": 0, "Float32": 1, "Boolean": 2}
    return sorted((v for v in variables if type_category(v.type) in ("real", "boolean")), key=lambda v: rank[v.type])


def _int_lane(variables) -> list:
    return [v for v in variables if type_category(v.type) == "integer"]


def _index_pairs(pairs) -> tuple[np.ndarray, np.ndarray]:
    """Two index arrays (firsts, seconds) from (a, b) pairs."""
    pairs = list(pairs)
    return np.array([a for a, _ in pairs], dtype=int), np.array([b for _, b in pairs], dtype=int)


def initialization_order(sequence: list[str], fed: set[str]) -> list[str]:
    """The order in which FMUs exit initialisation: those no connection feeds (not in `fed`: sources, e.g. the
    disturbance source FMUs of an exported system) first, then the others, each group in `sequence`."""
    return [n for n in sequence if n not in fed] + [n for n in sequence if n in fed]


class Master:
    """Runs a checked system, writing every communication point to `recorder`.

    Args:
        system: from `cosim.system.check_system`.
        recorder: where rows go (`Recorder`), its columns `system.record` in order.
        progress: optional callable progress(k, n) after each communication step (after each chunk of steps
            on the compiled loop, with k its last step).
        compiled: False for the Python loop always; None (default) for the compiled loop where it applies
            (cosim/stepping.py).
    """

    def __init__(self, system: CheckedSystem, recorder: Recorder, progress=None, compiled: bool | None = None):
        self.system = system
        self.compiled = compiled
        self.loop: CompiledLoop | None = None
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
        positions = self._allocate()
        out_pos, in_pos, out_int_pos, in_int_pos = positions
        self.out_names = {p: n for n, p in out_pos.items()}
        # Real outputs checked for NaN/Inf: Real/Float64, then Float32 lead each FMU's float slice.
        self._real_out = {name: slice(self._out_slice[name].start, self._out_slice[name].start + sum(
            type_category(v.type) == "real" for v in self.out_vars[name])) for name in self.sequence}
        # Connections (target index, source index) per target FMU and for all (Jacobi), in each lane.
        self._gather, self._gather_int = (
            {name: _index_pairs((dst[b.name], src[a.name]) for a, b in s.connections
                                if b.fmu == name and (a.category == "integer") == integer) for name in self.sequence}
            for integer, src, dst in ((False, out_pos, in_pos), (True, out_int_pos, in_int_pos)))
        self._gather_all, self._gather_int_all = (
            tuple(np.concatenate([g[j] for g in gather.values()] + [np.zeros(0, int)]) for j in (0, 1))
            for gather in (self._gather, self._gather_int))
        # Scenario sources.
        self._disturbances = DisturbanceSet([src for _, src in s.sources])
        self._source_names = list(dict.fromkeys(p.name for p, _ in s.sources))
        self._source_idx = np.array([in_pos[n] for n in self._source_names], dtype=int)
        # One source per port (the usual case): evaluate each source straight into its input.
        self._direct_sources = [src for _, src in s.sources] if len(self._source_names) == len(s.sources) else None
        self._direct_idx = np.array([in_pos[p.name] for p, _ in s.sources], dtype=int)
        self._recording(positions)
        # Rollback bounds.
        self._change_idx = np.array([out_pos[n] for n in self.desc.rollback.max_change], dtype=int)
        self._change_bound = np.array(list(self.desc.rollback.max_change.values()), dtype=float)

    def _allocate(self) -> tuple[dict, dict, dict, dict]:
        """The signal arrays (float and integer lanes, outputs and inputs), each FMU's slices of them bound as
        `Lane`s; returns the positions {"fmu.var": index} in (float out, float in, int out, int in)."""
        s = self.system
        needed = {a.name for a, _ in s.connections} | {p.name for p in s.record} | set(self.desc.rollback.max_change)
        driven = {b.name for _, b in s.connections} | {p.name for p, _ in s.sources}
        positions = ({}, {}, {}, {})
        counts = [0, 0, 0, 0]
        self.out_vars, self.in_vars, self._out_slice, self._in_slice, groups, starts = {}, {}, {}, {}, {}, {}
        for name in self.sequence:
            outs = [v for v in s.outputs(name) if f"{name}.{v.name}" in needed]
            ins = [v for v in s.inputs(name) if f"{name}.{v.name}" in driven]
            groups[name] = (_float_lane(outs), _float_lane(ins), _int_lane(outs), _int_lane(ins))
            starts[name] = list(counts)
            for j, variables in enumerate(groups[name]):
                for v in variables:
                    positions[j][f"{name}.{v.name}"] = counts[j]
                    counts[j] += 1
            self.out_vars[name], self.in_vars[name] = groups[name][:2]
            self._out_slice[name] = slice(starts[name][0], counts[0])
            self._in_slice[name] = slice(starts[name][1], counts[1])
        self.out, self.inp = np.zeros(counts[0]), np.zeros(counts[1])
        self.out_int, self.inp_int = np.zeros(counts[2], dtype=object), np.zeros(counts[3], dtype=object)
        arrays = (self.out, self.inp, self.out_int, self.inp_int)
        # Lanes in Slave.bind's order: float in, int in, float out, int out.
        self._lanes = {name: tuple(Lane(groups[name][j], arrays[j], starts[name][j]) for j in (1, 3, 0, 2))
                       for name in self.sequence}
        return positions

    def _recording(self, positions) -> None:
        """Where each recorded column comes from: the float columns fill `_row`, the integer ones (their exact
        values, in column order) `_row_int`; an input nobody drives holds its start value or parameter override."""
        s = self.system
        integer_columns = [k for k, p in enumerate(s.record) if p.category == "integer"]
        column = {k: j for j, k in enumerate(integer_columns)}
        self._row, self._row_int = np.zeros(len(s.record)), np.zeros(len(integer_columns), dtype=object)

        def taps(integer: bool, causality: str, pos: dict):
            return _index_pairs(((column[k] if integer else k), pos[p.name]) for k, p in enumerate(s.record)
                                if (p.category == "integer") == integer and p.variable.causality == causality
                                and p.name in pos)
        out_pos, in_pos, out_int_pos, in_int_pos = positions
        self._rec_out, self._rec_in = taps(False, "output", out_pos), taps(False, "input", in_pos)
        self._rec_int_out, self._rec_int_in = taps(True, "output", out_int_pos), taps(True, "input", in_int_pos)
        for k, p in enumerate(s.record):
            if p.variable.causality == "input" and p.name not in in_pos and p.name not in in_int_pos:
                value = self.desc.fmus[p.fmu].parameters.get(p.variable.name)
                if p.category == "integer":
                    self._row_int[column[k]] = int(value) if value is not None else _start_int(p.variable)
                else:
                    self._row[k] = float(value) if value is not None else _start(p.variable)

    # --- run ---------------------------------------------------------------------------------------------------
    def run(self) -> RunResult:
        d = self.desc
        n = d.n_steps
        t0 = wallclock.perf_counter()
        t, k, status, failure, ended_by = d.start_time, 0, "completed", None, None
        self._rejections = 0
        self._stopped: tuple[int, float] | None = None      # (step, time) where a chunk of the compiled loop stopped
        try:
            self._initialize()
            self._record(t)
            step = self._step_gauss_seidel if d.order == "gauss-seidel" else self._step_jacobi
            rollback = d.rollback.enabled
            self.loop = CompiledLoop.for_master(self) if self.compiled is not False else None
            while k < n:
                try:
                    if self.loop is not None:
                        t, k = self._chunk(t, k, n)
                    else:
                        k += 1
                        t = self._advance(step, t, d.step, 0) if rollback else self._attempt(step, t, d.step)
                        self._record(t)
                except _Terminated as end:
                    k, t = self._stopped or (k, t)
                    if end.completed:
                        self._record(end.time)
                    ended_by = EndedBy(end.fmu, float(self.recorder.time[-1]), end.reached, end.reason)
                    k = k if end.completed and math.isclose(end.time, t + d.step) else k - 1
                    break
                if self.progress is not None:
                    self.progress(k, n)
        except _Rejected as exc:
            k = self._stopped[0] if self._stopped else k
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
                         wallclock.perf_counter() - t0, self._rejections, failure, self.notes, ended_by)

    def _record(self, t: float) -> None:
        row, row_int = self._row, self._row_int
        row[self._rec_out[0]] = self.out[self._rec_out[1]]
        row[self._rec_in[0]] = self.inp[self._rec_in[1]]
        if not row_int.size:
            self.recorder.write(t, row)
            return
        row_int[self._rec_int_out[0]] = self.out_int[self._rec_int_out[1]]
        row_int[self._rec_int_in[0]] = self.inp_int[self._rec_int_in[1]]
        self.recorder.write(t, row, row_int.tolist())

    # --- initialisation ------------------------------------------------------------------------------------
    def _initialize(self) -> None:
        d, s = self.desc, self.system
        self._failed_at = d.start_time
        for name in self.sequence:
            sl = self._out_slice[name]
            self.out[sl] = [_start(v) for v in self.out_vars[name]]
            lane = self._lanes[name][3]
            self.out_int[lane.offset:lane.offset + len(lane.variables)] = [_start_int(v) for v in lane.variables]
        for name in self.sequence:
            slave = self._call(name, "instantiate", lambda n=name: self._make_slave(n))
            params = d.fmus[name].parameters
            md_vars = {v.name: v for v in s.model_descriptions[name].modelVariables}
            for var, value in params.items():
                self._call(name, f"setting {var} = {value!r}", lambda: slave.set_value(md_vars[var], value), var)
            self._call(name, "entering initialisation", lambda: slave.enter_initialization(d.start_time,
                                                                                            d.stop_time))
        self._apply_sources(d.start_time)
        for name in initialization_order(self.sequence, {b.fmu for _, b in self.system.connections}):
            slave = self.slaves[name]
            self._gather_inputs(name)
            self._call(name, "setting inputs", lambda: slave.set_inputs(self.inp, self.inp_int))
            self._call(name, "exiting initialisation", slave.exit_initialization)
            self._initial_outputs(name, slave)

    def _make_slave(self, name: str) -> Slave:
        s = self.system
        slave = Slave(name, s.paths[name], s.model_descriptions[name])
        self.slaves[name] = slave
        slave.bind(*self._lanes[name])
        slave.instantiate()
        return slave

    def _initial_outputs(self, name: str, slave: Slave) -> None:
        """Outputs after initialisation. An error from a get call stops the run naming the call; a discard or
        a non-finite value leaves the start values (else 0) in row 0, with a note."""
        sl, lane = self._out_slice[name], self._lanes[name][3]
        isl = slice(lane.offset, lane.offset + len(lane.variables))
        before, before_int = self.out[sl].copy(), self.out_int[isl].copy()
        try:
            slave.get_outputs(self.out, self.out_int)
        except FMICallException as exc:
            if exc.status >= ERROR:
                raise _Failed(name, None, f"reading the outputs after initialisation: {exc}") from exc
            self.out[sl], self.out_int[isl] = before, before_int
            self.notes.append(f"FMU {name!r} gives no outputs before its first step ({exc}); "
                              "using their start values (else 0)")
            return
        bad = ~np.isfinite(self.out[sl])
        if bad.any():
            names = [v.name for v, b in zip(self.out_vars[name], bad) if b]
            self.out[sl][bad] = before[bad]
            self.notes.append(f"FMU {name!r} gives non-finite outputs before its first step {names}; using "
                              "their start values (else 0)")

    def _call(self, name: str, what: str, fn, variable: str | None = None):
        try:
            return fn()
        except FMICallException as exc:
            raise _Failed(name, variable, f"{what}: {exc}") from exc
        except InputOutOfRange as exc:
            raise _Failed(name, exc.variable, f"{what}: {exc}") from exc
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
        self._ending = None
        self._apply_sources(t)
        step(t, h)
        if self._ending is not None:        # an FMU completed the step and asked to end: every FMU completed it
            fmu, result = self._ending
            raise _Terminated(t + h, True, fmu, result.reached, result.reason)
        return t + h

    def _gather_inputs(self, name: str) -> None:
        dst, src = self._gather[name]
        if dst.size:
            self.inp[dst] = self.out[src]
        dst, src = self._gather_int[name]
        if dst.size:
            self.inp_int[dst] = self.out_int[src]

    def _step_gauss_seidel(self, t: float, h: float) -> None:
        for name in self.sequence:
            self._gather_inputs(name)
            self._step_one(name, t, h)

    def _step_jacobi(self, t: float, h: float) -> None:
        dst, src = self._gather_all
        if dst.size:
            self.inp[dst] = self.out[src]
        dst, src = self._gather_int_all
        if dst.size:
            self.inp_int[dst] = self.out_int[src]
        for name in self.sequence:
            self._step_one(name, t, h)

    def _step_one(self, name: str, t: float, h: float) -> None:
        slave = self.slaves[name]
        try:
            slave.set_inputs(self.inp, self.inp_int)
            result = slave.do_step(t, h)
            if result.terminate and not result.completed:
                raise _Terminated(t, False, name, result.reached, result.reason)
            slave.get_outputs(self.out, self.out_int)
        except (StepDiscarded, FMICallException, InputOutOfRange) as exc:
            raise _fmu_error(name, exc, t, h) from exc
        real = self.out[self._real_out[name]]
        # One reduction finds any NaN/Inf (a sum of finite values is finite unless it overflows: then look closer).
        if not math.isfinite(np.add.reduce(real)) and not np.isfinite(real).all():
            self._not_finite(name, t, h)
        if result.terminate and self._ending is None:
            self._ending = (name, result)

    def _not_finite(self, name: str, t: float, h: float) -> None:
        """Raise the rejection naming the first non-finite Real output of `name` after the step from t."""
        real = self.out[self._real_out[name]]
        j = int(np.argmin(np.isfinite(real)))
        full = self.out_names[self._real_out[name].start + j]
        raise _Rejected(name, full.split(".", 1)[1], f"output is {float(real[j])!r} at t = {t + h:.6g} s")

    # --- the compiled loop (cosim/stepping.py) ------------------------------------------------------------------
    def _chunk(self, t: float, k: int, n: int) -> tuple[float, int]:
        """Steps k + 1 .. up to k + CHUNK (not beyond n) on the compiled loop: sources evaluated at the chunk's
        communication points, the rows recorded; returns the last (t, k). Where the loop stopped, records the
        steps before and raises what _step_one raises (`_chunk_stop`)."""
        loop, h = self.loop, self.desc.step
        m = min(CHUNK, n - k)
        times = loop.times
        times[0] = t
        for j in range(m):                          # t_{k+1} = t_k + h, the master's own sum
            t = t + h
            times[j + 1] = t
        if loop.n_sources:
            starts = times[:m].tolist()
            if self._direct_sources is not None:              # one column per source, as _apply_sources
                for i, src in enumerate(self._direct_sources):
                    loop.sources[:m, i] = [src.value(tj) for tj in starts]
            else:
                for j, tj in enumerate(starts):
                    loop.sources[j] = self._disturbances.vector(tj, self._source_names)
        done, stop = loop.run(h, m)
        if done:
            self.recorder.write_block(times[1:done + 1], loop.rows[:done])
        if done < m:
            self._failed_at = float(times[done])
            self._stopped = (k + done + 1, self._failed_at)
            self._chunk_stop(stop, self._failed_at, h)
        return float(times[m]), k + m

    def _chunk_stop(self, stop, t: float, h: float) -> None:
        """Raise, for the FMU and call where the compiled loop stopped, what _step_one raises."""
        name = self.sequence[stop.unit]
        slave = self.slaves[name]
        if stop.phase == STOP_NOT_FINITE:
            self._not_finite(name, t, h)
        try:
            if stop.phase == STOP_SET:
                slave.check_set_status(stop.status)
            elif stop.phase == STOP_STEP:
                result = slave.fmi2_step_result(stop.status)
                if result.terminate and not result.completed:
                    raise _Terminated(t, False, name, result.reached, result.reason)
            elif stop.phase == STOP_GET:
                slave.check_get_status(stop.status)
        except (StepDiscarded, FMICallException) as exc:
            raise _fmu_error(name, exc, t, h) from exc
        raise _Failed(name, None, f"the compiled stepping loop stopped in call {stop.phase} with status "
                                  f"{stop.status}")


def _fmu_error(name: str, exc: Exception, t: float, h: float) -> _Rejected:
    """The master's exception for an FMU call that raised `exc` in the step from t by h."""
    if isinstance(exc, StepDiscarded):
        return _Rejected(name, None, f"discarded the step from t = {t:.6g} s by {h:.4g} s ({exc})")
    if isinstance(exc, InputOutOfRange):
        return _Failed(name, exc.variable, str(exc))
    return _Failed(name, None, str(exc))


def _start(variable) -> float:
    """A variable's start value as a float (False/True -> 0/1), 0 if it has none."""
    if variable.start is None:
        return 0.0
    text = str(variable.start).strip().lower()
    if text in ("true", "false"):
        return float(text == "true")
    return float(text.split()[0])


def _start_int(variable) -> int:
    """An integer variable's start value exactly, 0 if it has none."""
    return 0 if variable.start is None else int(str(variable.start).split()[0])
