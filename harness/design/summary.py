"""`python -m harness design FILE`: what a design file gives, printed for the engineer who wrote it."""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from harness.design.reaching import discrete_closed_loop, quasi_sliding_band
from harness.design.synthesis import Design
from harness.design.uncertainty import UncertainModel


def _matrix_text(name: str, M: np.ndarray) -> list[str]:
    rows = ["  " + "  ".join(f"{v: .10g}" for v in row) for row in np.atleast_2d(M)]
    return [f"{name} ({M.shape[0]} x {M.shape[1]}):", *rows]


def _named(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else f"{name} (unit-less)"


def pole_errors(design: Design) -> list[tuple[complex, complex, float]]:
    """Each requested sliding pole, the nearest achieved eigenvalue of A - B K_E (one to one) and |difference|."""
    if design.requested_poles is None:
        return []
    achieved = design.sliding_poles()
    cost = np.abs(design.requested_poles[:, None] - achieved[None, :])
    rows, cols = linear_sum_assignment(cost)
    return [(design.requested_poles[r], achieved[c], float(cost[r, c])) for r, c in zip(rows, cols)]


def reaching_law_text(design: Design) -> list[str]:
    """The lines on a reaching law ([switching] law other than robust/known_plant): its equation and parameters,
    the super-twisting gains, the discrete law's quasi-sliding band eps_j T_s / (1 - q_j T_s)."""
    r, law = design.reaching, design.switching_law
    equation = {"constant_rate": "h_j = -eta_j sw(s_j)", "exponential_rate": "h_j = -eta_j sw(s_j) - k_j s_j",
                "power_rate": "h_j = -k_j |s_j|^alpha_j sw(s_j)",
                "super_twisting": "h_j = -k1_j |s_j|^(1/2) sw(s_j) + v_j, v_j <- v_j - T k2_j sw(s_j) per step",
                "discrete": "s_k+1 = (1 - q_j T_s) s_k - eps_j T_s sw(s_k)"}[law]
    used = {"constant_rate": ("eta",), "exponential_rate": ("eta", "k"), "power_rate": ("k", "alpha"),
            "super_twisting": ("k1", "k2"), "discrete": ("q", "eps")}[law]
    lines = [f"reaching law '{law}' on s = C e, u_sw = (CB)^-1 h(s): {equation}",
             "  sw(s_j) = " + ", ".join("sgn(s_%d)" % (j + 1) if w <= 0 else f"sat(s_{j + 1} / {w:g})"
                                        for j, w in enumerate(design.phi_bl)),
             "  " + ", ".join(f"{key} = {r[key].tolist()}" for key in used)]
    if law == "constant_rate":
        lines.append("  reaching time |s_j(0)| / eta_j (continuous time, sgn)")
    if law == "discrete":
        band = quasi_sliding_band(r["q"], r["eps"], design.T_s)
        lines.append(f"  T_s = {design.T_s:g}; quasi-sliding band eps_j T_s / (1 - q_j T_s) = {band.tolist()}")
        poles = discrete_closed_loop(design.A, design.B, design.C, r["q"], design.T_s)
        radius = float(np.max(np.abs(poles)))
        lines.append("  closed loop on the nominal model (the m reaching poles 1 - q_j T_s and the sampled zeros): "
                     + ", ".join(f"{z:.6g}" for z in sorted(poles, key=abs)))
        if radius >= 1.0:
            lines.append(f"  WARNING: a sampled zero of C (zI - Phi)^-1 Gamma lies outside the unit circle (|z| = "
                         f"{radius:.4g}): the discrete law is unstable at T_s = {design.T_s:g} on this surface")
    return lines


def summary(design: Design, at: np.ndarray | None = None) -> str:
    """The text the design command prints: sizes, C, K_E, CB, eigenvalues, a switching gain, the bounds."""
    n, m = design.n, design.m
    lines = [f"design '{design.name}' ({design.path}): n = {n} states, m = {m} inputs", design.description, ""]
    lines += ["states x: " + ", ".join(f"x[{i}] = {_named(name, unit)}" for i, (name, unit) in
                                       enumerate(zip(design.state_names, design.state_units), start=1)),
              "inputs u: " + ", ".join(f"u[{j}] = {_named(name, unit)}" for j, (name, unit) in
                                       enumerate(zip(design.input_names, design.input_units), start=1)), ""]
    if np.any(design.x_op) or np.any(design.u_op):
        lines += [f"operating point: x_op = {design.x_op.tolist()}, u_op = {design.u_op.tolist()} (A, B act on "
                  "x - x_op, u - u_op; u = u_op + the law, |u| <= u_max)", ""]
    norm = "c_n = 1 (Remark 3)" if m == 1 else "CB = I (Remark 2 leaves C free up to this choice)"
    how = {"C": "given in [sliding] C",
           "poles": "designed from [sliding] poles in the regular form, normalised " + norm,
           "lq": "designed by quadratic minimization of int x^T Q x dt over the sliding motion ([sliding] method = "
                 "'lq', the reduced LQ problem in the regular form), normalised " + norm}[design.sliding_method]
    lines += [f"C: {how}", *_matrix_text("C", design.C)[1:], ""]
    lines += [*_matrix_text("CB", design.CB), f"  reciprocal condition number {1 / np.linalg.cond(design.CB, 1):.3g}",
              ""]
    lines += [*_matrix_text("K_E = (CB)^-1 C A, (9)", design.K_E), ""]
    eig = design.closed_loop_eigenvalues()
    order = np.argsort(np.abs(eig))
    lines.append("eigenvalues of A - B K_E (Remark 2: m at the origin and the n - m sliding poles):")
    lines += [f"  at the origin: {eig[i]:.3g}" for i in order[:m]]
    errors = pole_errors(design)
    if errors:
        lines += [f"  requested {r:.6g}  achieved {a:.10g}  error {e:.2e}" for r, a, e in errors]
    else:
        lines += [f"  sliding: {p:.10g}" for p in design.sliding_poles()]
    e = np.zeros(n) if at is None else at
    if at is None:
        e[0] = 1.0
    if design.switching_law in ("robust", "known_plant"):
        law = "(16): upsilon_j" if design.switching_law == "known_plant" else \
            "(14): (upsilon_j + sum_i (delta_i + epsilon |K_E,ji|) |e_i|) / (1 - epsilon)"
        gain = design.switching_gain(e)
        lines += ["", f"switching gain {law}", f"  at e = x - x_ref = {e.tolist()}: {gain.tolist()}"]
    else:
        lines += ["", *reaching_law_text(design)]
    if design.tracking_mode != "state":
        lines += ["", f"tracking mode '{design.tracking_mode}': r for y = C_y x, C_y = {design.C_y.tolist()}"]
        if design.tracking_mode == "model":
            lines.append(f"  reference model A_m = A - B K_m, eigenvalues {np.sort_complex(design.model_poles).tolist()}")
    lines += ["", f"bounds (3): delta = {design.delta.tolist()}, epsilon = {design.epsilon:g}, "
              f"upsilon = {design.upsilon.tolist()}"]
    table = design.raw.uncertainty
    if table is None:
        lines.append("  no [uncertainty] table: the bounds are taken as given (0 <= epsilon < 1 holds)")
        return "\n".join(lines) + "\n"
    model = UncertainModel(table, str(design.path), n, m)
    report = model.check()
    nominal_gap = max(np.abs(report.nominal_A - design.A).max(), np.abs(report.nominal_B - design.B).max())
    lines.append(f"  [uncertainty]: {len(model.names)} parameters, {report.points} points (vertices and seeded "
                 "interior points)")
    lines.append(f"  A(p_nom), B(p_nom) against [plant]: max |difference| {nominal_gap:.3g}")
    lines.append(f"  smallest bounds (3) accepts: delta = {report.delta.tolist()}, epsilon = {report.epsilon:.6g} "
                 f"(E_jj from {report.E_range[0]:.4g} to {report.E_range[1]:.4g})")
    short_delta = [i + 1 for i in range(n) if design.delta[i] < report.delta[i] * (1 - 1e-9)]
    verdict = []
    if short_delta:
        verdict.append("delta_" + ", delta_".join(map(str, short_delta)) + " below what the box needs")
    if design.epsilon < report.epsilon * (1 - 1e-9):
        verdict.append(f"epsilon {design.epsilon:g} < {report.epsilon:.6g}")
    if report.epsilon >= 1:
        verdict.append("no epsilon < 1 covers the box, as (3b) requires" + (
            "; 1 + E_jj <= 0: the input gain reverses (Remark 1)" if report.E_range[0] <= -1 else
            " (the gain only grows there, 1 + E_jj > 0, so the direction of u is kept)"))
    lines.append("  the file's bounds cover the box" if not verdict else "  NOT consistent: " + "; ".join(verdict))
    if report.unmatched_A > 1e-9:
        i, k = report.worst_A_entry
        lines.append(f"  unmatched: Delta A is not in the range of B (relative residual {report.unmatched_A:.3g}, "
                     f"largest at A[{i},{k}]): (3a) does not hold")
    else:
        lines.append("  Delta A is matched (in the range of B): (3a) holds")
    if report.unmatched_B > 1e-9:
        lines.append(f"  unmatched: Delta B is not B E with E diagonal (relative residual {report.unmatched_B:.3g}): "
                     "(3b) does not hold")
    else:
        lines.append("  Delta B = B E with E diagonal: (3b) holds")
    return "\n".join(lines) + "\n"
