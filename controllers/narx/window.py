"""The sliding window of input-output pairs that every online adapter of the NARX model keeps.

Row k holds the pair (y(k), S(k)): the measured sensor voltages y(k) [V] and the PZT voltages S(k) [V] that
acted over [k, k+1). After sample t the adapter learns y(t) and S(t-1) (the input that acted over [t-1, t) and
produced y(t)): S(t-1) completes the newest row, the rows shift by one, and the new row holds y(t) with its S
still unknown (zero, never used). Rows are chronological, the newest last. Per sample O(rows) copy work.

Used by nnd.OnlineAdapter (windowed LM), family.FamilyAdapter (model family) and output_rls.OutputLayerRLS; each
serialises it through get_state / set_state.
"""
from __future__ import annotations

import numpy as np


class PairWindow:
    """The last `rows` pairs (y(k), S(k)), the number of pairs seen (`count`) and the samples since the
    adapter's last update (`since_update`, reset by the adapter)."""

    def __init__(self, rows: int, n_y: int, n_s: int):
        if rows < 2 or n_y < 1 or n_s < 1:
            raise ValueError(f"pair window: at least 2 rows and one output and input, got rows={rows}, n_y={n_y}, "
                             f"n_s={n_s}")
        self.rows, self.n_y, self.n_s = rows, n_y, n_s
        self.reset()

    def reset(self) -> None:
        self.y = np.zeros((self.rows, self.n_y))
        self.s = np.zeros((self.rows, self.n_s))
        self.count = 0
        self.since_update = 0

    def push(self, y: np.ndarray, s_previous: np.ndarray) -> None:
        """Record y(t) and S(t-1) (module docstring)."""
        self.s[-1] = s_previous
        self.y, self.s = np.roll(self.y, -1, axis=0), np.roll(self.s, -1, axis=0)
        self.y[-1], self.s[-1] = y, 0.0
        self.count += 1
        self.since_update += 1

    def recent(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The last n rows (y, S), chronological; the newest row's S is not known yet."""
        return self.y[-n:], self.s[-n:]

    def complete(self) -> tuple[np.ndarray, np.ndarray]:
        """The rows seen so far (at most rows) whose S is known: all but the newest."""
        rows = slice(self.rows - min(self.count, self.rows), self.rows - 1)
        return self.y[rows], self.s[rows]

    @property
    def full(self) -> bool:
        return self.count >= self.rows

    def get_state(self) -> dict:
        return {"y": self.y.copy(), "s": self.s.copy(), "count": self.count, "since_update": self.since_update}

    def set_state(self, state: dict) -> None:
        y, s = np.array(state["y"], dtype=float), np.array(state["s"], dtype=float)
        if y.shape != (self.rows, self.n_y) or s.shape != (self.rows, self.n_s):
            raise ValueError(f"pair window state: arrays of shape {y.shape} / {s.shape}, expected "
                             f"{(self.rows, self.n_y)} / {(self.rows, self.n_s)}")
        self.y, self.s = y, s
        self.count, self.since_update = int(state["count"]), int(state["since_update"])
