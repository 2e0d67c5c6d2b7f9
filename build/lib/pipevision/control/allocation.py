"""Priority-based thrust allocation (paper section III-D).

The requested generalised force is split into priority levels, by default

    1. yaw torque N,       2. surge and sway forces X, Y,       3. heave force Z,

and each level is solved in the null space of the levels above it, then scaled down uniformly
(its direction kept) until no thruster leaves its limits:

    f_0 = 0,  P_0 = I
    df_k = pinv(B_k P_{k-1}) (tau_k - B_k f_{k-1})
    f_k = f_{k-1} + alpha_k df_k,  alpha_k = max a in [0, 1] with f_min <= f_{k-1} + a df_k <= f_max
    P_k = P_{k-1} - pinv(B_k P_{k-1}) B_k P_{k-1}

Because df_k lies in the null space of the rows above it, a lower level never changes what a
higher level achieved: the torque request is met first, always (the vehicle can turn), and the
linear force gets what is left, until the thrusters saturate. The heave level alone uses the
vertical thrusters, and its minimum-norm solution gives all of them the same thrust, as in
MARIS. Rows not listed in any level (roll and pitch: passive in MARIS) are left to chance.
The pseudo-inverses only depend on the geometry, so they are computed once.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipevision.errors import ConfigError

DEFAULT_LEVELS: tuple[tuple[int, ...], ...] = ((5,), (0, 1), (2,))  # N; X, Y; Z


class PriorityAllocator:
    """Map a (6,) generalised force request to (n,) thrusts with priority levels and limits."""

    def __init__(
        self,
        B: np.ndarray,
        f_min: np.ndarray,
        f_max: np.ndarray,
        levels: Sequence[Sequence[int]] = DEFAULT_LEVELS,
        rcond: float = 1e-9,
    ) -> None:
        """Precompute the projected pseudo-inverses of each level.

        Args:
            B: (6, n) thruster configuration matrix, tau = B @ f.
            f_min: (n,) lower thrust limits [N], <= 0.
            f_max: (n,) upper thrust limits [N], >= 0.
            levels: row indices of B (0..5 = X Y Z K M N) per level, highest priority first.
            rcond: relative cut-off of the pseudo-inverses (directions a level cannot act on).
        """
        self.B = np.asarray(B, dtype=float)
        if self.B.ndim != 2 or self.B.shape[0] != 6:
            raise ConfigError(f"B must be (6, n), got shape {self.B.shape}")
        n = self.B.shape[1]
        self.f_min = np.broadcast_to(np.asarray(f_min, dtype=float), (n,)).copy()
        self.f_max = np.broadcast_to(np.asarray(f_max, dtype=float), (n,)).copy()
        if np.any(self.f_min > 0) or np.any(self.f_max < 0):
            raise ConfigError("need f_min <= 0 <= f_max so that zero thrust is feasible")
        flat = [i for lev in levels for i in lev]
        if len(set(flat)) != len(flat) or not all(0 <= i < 6 for i in flat):
            raise ConfigError(f"levels must use distinct rows in 0..5, got {levels}")
        self.levels = tuple(tuple(int(i) for i in lev) for lev in levels)
        P = np.eye(n)
        # per level: rows, B_k, pinv(B_k P_k-1), and the thrusters it can move at all
        self._steps: list[tuple[list[int], np.ndarray, np.ndarray, list[int]]] = []
        for rows in self.levels:
            Bk = self.B[list(rows)]
            A = np.linalg.pinv(Bk @ P, rcond=rcond)
            cols = np.flatnonzero(np.abs(A).max(axis=1) > 1e-12).tolist()
            self._steps.append((list(rows), Bk, A, cols))
            P = P - A @ Bk @ P
        self._fmin_l = self.f_min.tolist()
        self._fmax_l = self.f_max.tolist()

    def allocate(self, tau_body: np.ndarray) -> np.ndarray:
        """(n,) thrusts [N] for the request `tau_body` (6,) [N, N m], within the limits."""
        tau = np.asarray(tau_body, dtype=float)
        f = np.zeros(self.B.shape[1])
        for rows, Bk, A, cols in self._steps:
            df = A @ (tau[rows] - Bk @ f)
            f = f + self._feasible_fraction(f, df, cols) * df
        return f

    def _feasible_fraction(self, f: np.ndarray, df: np.ndarray, cols: list[int]) -> float:
        """Largest a in [0, 1] with f_min <= f + a df <= f_max on `cols` (f itself feasible)."""
        a = 1.0
        fl, dl, lo, hi = f.tolist(), df.tolist(), self._fmin_l, self._fmax_l
        for i in cols:
            di = dl[i]
            if di > 1e-12:
                a = min(a, (hi[i] - fl[i]) / di)
            elif di < -1e-12:
                a = min(a, (lo[i] - fl[i]) / di)
        return max(a, 0.0)

    def max_wrench(self) -> np.ndarray:
        """(6,) largest |tau_i| [N, N m] the thrusters give on each DOF alone, either sign.

        0 on the rows no level lists (passive DOFs).
        """
        out = np.zeros(6)
        listed = [i for lev in self.levels for i in lev]
        for i in listed:
            e = np.zeros(6)
            e[i] = 1e9  # far beyond any thruster: the allocation saturates
            out[i] = min(abs(self.achieved(self.allocate(s * e))[i]) for s in (1.0, -1.0))
        return out

    def achieved(self, f: np.ndarray) -> np.ndarray:
        """(6,) generalised force [N, N m] produced by thrusts `f` (n,)."""
        return self.B @ f
