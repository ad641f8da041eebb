"""The [tracking] table of a design file: what the controller FMU tracks (tracking_mode), checked.

    state    x_ref, dx_ref are the FMU's inputs (the paper's tracking, and the default)
    output   the FMU takes r (m values) for the outputs y = C_y x; x_ref solves [A B; C_y 0] [x_ref; u_ref] = [0; r]
             (refused when that matrix is singular), dx_ref = 0
    model    a reference model inside the FMU, x_m' = A_m x_m + B_m r, A_m = A - B K_m with K_m placing the n
             model_poles, B_m = B N with N = (C_y (-A_m)^-1 B)^-1 (unit DC gain from r to C_y x_m); x_ref = x_m,
             dx_ref = A_m x_m + B_m r; x_m starts at 0 and is integrated exactly over each step by the FMU
"""
from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from harness.design.schema import Tracking
from harness.errors import InputError

#: tracking mode -> tracking_mode of the controller FMU.
TRACKING_MODES = {"state": 0, "output": 1, "model": 2}
#: The smallest reciprocal condition number of the matrices a mode inverts (the FMU uses the same limit).
RCOND_MIN = 1e-12


def _fail(path: Path, key: str, message: str) -> InputError:
    return InputError(f"{path}: [tracking] {key}: {message}")


def _rcond(M: np.ndarray) -> float:
    return 1.0 / np.linalg.cond(M, 1) if np.all(np.isfinite(M)) else 0.0


def _model_poles(path: Path, raw: list, n: int) -> np.ndarray:
    poles: list[complex] = []
    for item in raw:
        if isinstance(item, list):
            if len(item) != 2 or not all(math.isfinite(v) for v in item) or item[1] == 0:
                raise _fail(path, "model_poles", f"{item}: a complex pair is [re, im] with im != 0")
            poles += [complex(item[0], item[1]), complex(item[0], -item[1])]
        elif not math.isfinite(item):
            raise _fail(path, "model_poles", f"{item} is not finite")
        else:
            poles.append(complex(item))
    if len(poles) != n:
        raise _fail(path, "model_poles", f"gives {len(poles)} eigenvalues (a pair counts two), n = {n}")
    if any(not p.real < 0 for p in poles):
        raise _fail(path, "model_poles", "every pole must be in the open left half plane (Re < 0)")
    return np.array(poles)


def tracking_parameters(path: Path, table: Tracking | None, A: np.ndarray, B: np.ndarray,
                        place: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
                        ) -> tuple[str, np.ndarray, np.ndarray, np.ndarray | None]:
    """(mode, C_y, K_m, model poles) of [tracking]; C_y and K_m zero where not given (the FMU carries them; K_m is
    placed whenever model_poles are given, whatever the mode);
    `place(A, B, poles)` gives K with eig(A - B K) = poles. InputError naming the key for a missing C_y or
    model_poles, a wrong shape, a singular [A B; C_y 0] ('output') or DC gain C_y (-A_m)^-1 B ('model')."""
    n, m = B.shape
    if table is None:
        return "state", np.zeros((m, n)), np.zeros((m, n)), None
    mode = table.mode
    C_y = np.zeros((m, n))
    if table.C_y is not None:
        C_y = np.array(table.C_y, dtype=float) if len({len(r) for r in table.C_y}) == 1 else np.zeros((0, 0))
        if C_y.shape != (m, n) or not np.all(np.isfinite(C_y)):
            raise _fail(path, "C_y", f"must be an m x n = {m} x {n} matrix of finite numbers")
    elif mode != "state":
        raise _fail(path, "C_y", f"missing: mode '{mode}' needs the m x n output matrix C_y")
    K_m, poles = np.zeros((m, n)), None
    if mode == "output":
        big = np.block([[A, B], [C_y, np.zeros((m, m))]])
        if not _rcond(big) >= RCOND_MIN:
            raise _fail(path, "C_y", f"[A B; C_y 0] is singular (reciprocal condition number {_rcond(big):.2e}): no "
                        "equilibrium x_ref for a reference r")
    if table.model_poles is not None:
        poles = _model_poles(path, table.model_poles, n)
    elif mode == "model":
        raise _fail(path, "model_poles", "missing: mode 'model' needs the n eigenvalues of A_m")
    if poles is not None:  # placed whenever given: the FMU carries K_m, so a tool can switch tracking_mode
        try:
            K_m = place(A, B, poles)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise _fail(path, "model_poles", f"pole placement failed: {exc}") from None
    if mode == "model":
        A_m = A - B @ K_m
        gain = C_y @ np.linalg.solve(-A_m, B)
        if not _rcond(gain) >= RCOND_MIN:
            raise _fail(path, "C_y", f"the reference model's DC gain C_y (-A_m)^-1 B is singular (reciprocal condition "
                        f"number {_rcond(gain):.2e}): no N gives unit DC gain")
    return mode, C_y, K_m, poles
