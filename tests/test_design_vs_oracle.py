"""The design FMUs against the independent oracle (reference_data/design_oracle.py).

* Synthesis: for every shipped design, the oracle's C (its own pole placement) equals ours for m = 1 (c_n = 1 fixes
  C there); for m > 1 C is not unique (Remark 2), so both must give the requested sliding poles and CB = I.
* Closed loop, every design scenario with plain SMC and with the design's fuzzy law, run on the two FMUs by the
  generic master:
  - sample by sample: at every sample k the controller FMU's u equals the oracle's law at the FMU loop's own state
    (and s of the previous sample), and the plant FMU's next state equals the oracle's exact discretisation from
    the FMU loop's state with that u and w; this holds whatever the loop does;
  - whole trajectories: where the loop contracts (no chattering), the oracle's own closed-loop simulation stays
    with the FMU loop to rounding. Where the sampled loop chatters (the excavator's FSMC and the two-mass drive
    cross the boundary layer at the sample rate while reaching), rounding differences of 1e-15 grow, as in any
    chattering sampled loop, so only the sample-by-sample check applies there.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from harness.design import load_design
from harness.design.report_section import shipped_scenarios
from harness.design.scenario import load_design_scenario, run_design_scenario
from reference_data import design_oracle as oracle

ROOT = Path(__file__).resolve().parents[1]
DIST = ROOT / "dist"
DESIGN_FILES = sorted((ROOT / "designs").glob("*.toml"))


@pytest.mark.parametrize("path", DESIGN_FILES, ids=lambda p: p.stem)
def test_synthesis_agrees_with_the_oracle(path: Path) -> None:
    ours, theirs = load_design(path), oracle.load_design(path)
    if ours.m == 1:
        np.testing.assert_allclose(ours.C, theirs.C, rtol=1e-7, atol=1e-9 * np.abs(ours.C).max())
        np.testing.assert_allclose(ours.K_E, theirs.K_E, rtol=1e-6, atol=1e-9 * np.abs(ours.K_E).max())
    else:
        np.testing.assert_allclose(ours.CB, np.eye(ours.m), atol=1e-12)
        np.testing.assert_allclose(theirs.CB, np.eye(theirs.m), atol=1e-12)
        eig = np.linalg.eigvals(theirs.A - theirs.B @ theirs.K_E)
        eig = np.sort_complex(eig[np.argsort(np.abs(eig))][ours.m:])
        np.testing.assert_allclose(eig, np.sort_complex(ours.requested_poles), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(np.sort_complex(ours.sliding_poles()), np.sort_complex(ours.requested_poles),
                                   rtol=1e-6, atol=1e-9)


#: (scenario, variant) pairs whose sampled loop chatters while reaching (see the module docstring).
CHATTERING = {("excavator_linear_step", "design"), ("two_mass_drive_step", "smc"), ("two_mass_drive_step", "design")}


@pytest.mark.parametrize("variant", ["smc", "design"])
@pytest.mark.parametrize("name", shipped_scenarios())
def test_closed_loop_agrees_with_the_oracle(name: str, variant: str) -> None:
    scenario = load_design_scenario(name)
    design = scenario.design
    rec = run_design_scenario(scenario, DIST, {"fuzzy_mode": 0} if variant == "smc" else {})
    assert rec.complete, rec.error
    model = oracle.load_design(design.path)
    overrides = scenario.raw.controller  # the scenario's controller start values, e.g. phi_bl[1]

    def channel(key: str, default: np.ndarray) -> np.ndarray:
        return np.array([overrides.get(f"{key}[{j + 1}]", default[j]) for j in range(design.m)])

    model = dataclasses.replace(model, C=design.C, fuzzy="none" if variant == "smc" else model.fuzzy,
                                phi_bl=channel("phi_bl", design.phi_bl),
                                sigma_phi=channel("sigma_phi", design.fuzzy["sigma_phi"]))
    times = scenario.times()
    signals = scenario.signals(times)
    n, ratio = design.n, scenario.ratio
    T = scenario.raw.scenario.plant_step * ratio
    N = (len(times) - 1) // ratio
    w_at = {k: np.array([signals[f"w[{i + 1}]"][k * ratio] for i in range(n)]) for k in range(N)}
    zero = (np.zeros((n, n)), np.zeros((n, design.m)))
    perts: dict[tuple, oracle.Perturbation] = {}

    def perturbation(k: int, t: float) -> oracle.Perturbation:
        key = tuple(w_at[k])
        if key not in perts:
            perts[key] = oracle.Perturbation(zero[0], zero[1], w_at[k])
        return perts[key]

    def reference(t: float) -> tuple[np.ndarray, np.ndarray]:
        k = int(round(t / scenario.raw.scenario.plant_step))
        return (np.array([signals[f"x_ref[{i + 1}]"][k] for i in range(n)]), np.zeros(n))

    x_fmu = np.column_stack([rec.columns[f"x[{i + 1}]"][::ratio][:N + 1] for i in range(n)])
    u_fmu = np.column_stack([rec.columns[f"u[{j + 1}]"][::ratio][:N] for j in range(design.m)])
    s_fmu = np.column_stack([rec.columns[f"s[{j + 1}]"][::ratio][:N] for j in range(design.m)])
    x_scale = np.abs(x_fmu).max(axis=0) + 1e-300
    u_scale = np.abs(u_fmu).max() + 1e-300
    Phi, Gamma, _ = oracle.discretise(model.A, np.eye(n), T)  # x+ = Phi x + Gamma (B u + w)
    worst_law = worst_step = 0.0
    for k in range(N):
        x_ref, dx_ref = reference(k * T)
        law = oracle.control(model, x_fmu[k], x_ref, dx_ref, s_fmu[k - 1] if k > 0 else None)
        worst_law = max(worst_law, float(np.abs(law.u - u_fmu[k]).max() / u_scale))
        predicted = Phi @ x_fmu[k] + Gamma @ (model.B @ u_fmu[k] + w_at[k])
        worst_step = max(worst_step, float((np.abs(predicted - x_fmu[k + 1]) / x_scale).max()))
    print(f"{name} {variant}: law {worst_law:.2e}, plant step {worst_step:.2e} (relative)", end="")
    assert worst_law < 1e-9 and worst_step < 1e-11
    if (name, variant) in CHATTERING:
        print()
        return
    traj = oracle.simulate(model, scenario.x0, T, N, q=1, perturbation=perturbation, reference=reference)
    worst_x = float((np.abs(x_fmu - traj.x[:N + 1]) / x_scale).max())
    worst_u = float(np.abs(u_fmu - traj.u).max() / u_scale)
    print(f"; whole run: x {worst_x:.2e}, u {worst_u:.2e}")
    assert worst_x < 1e-9 and worst_u < 1e-9
