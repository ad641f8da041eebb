"""The design FMUs against the independent oracle (reference_data/design_oracle.py).

* Synthesis: for every shipped design, the oracle's C (its own pole placement) equals ours for m = 1 (c_n = 1 fixes
  C there); for m > 1 C is not unique (Remark 2), so both must give the requested sliding poles and CB = I.
* Readings: the oracle reads every design scenario file (designs/scenarios/) and the design file it names itself;
  every value the FMU loop gets from the harness's reading (the run's grid, x0 and the plant, the exogenous
  signals at every communication point, the controller's start values) equals the oracle's, field by field.
* Closed loop, every design scenario with plain SMC and with the design's fuzzy law, run on the two FMUs by the
  generic master, against the oracle's own reading of the files (its C, phi_bl, sigma_phi, reference, disturbance
  and x0; for m > 1 with poles the controller FMU's C, which the oracle accepts only after checking that it places
  the requested sliding poles with CB = I):
  - sample by sample: at every sample k the controller FMU's u equals the oracle's law at the FMU loop's own state
    (and s of the previous sample), and the plant FMU's next state equals the oracle's exact discretisation from
    the FMU loop's state with that u and w; this holds whatever the loop does;
  - whole trajectories: where the loop contracts (no chattering), the oracle's own closed-loop simulation stays
    with the FMU loop to rounding. Where the sampled loop chatters (the excavator's FSMC and the two-mass drive
    cross the boundary layer at the sample rate while reaching), rounding differences of 1e-15 grow, as in any
    chattering sampled loop, so only the sample-by-sample check applies there.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness.design import load_design
from harness.design.scenario import load_design_scenario, run_design_scenario
from harness.design.synthesis import FUZZY_DEFAULTS, FUZZY_LAWS, SWITCHING_LAWS
from harness.simulation.fmu import read_fmu_description
from reference_data import design_oracle as oracle

ROOT = Path(__file__).resolve().parents[1]
DIST = ROOT / "dist"
DESIGN_FILES = sorted((ROOT / "designs").glob("*.toml"))
SCENARIO_FILES = sorted((ROOT / "designs" / "scenarios").glob("*.toml"))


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


def fmu_surface(own: oracle.DesignScenario, dist: Path = DIST) -> np.ndarray:
    """C as the controller FMU dist/<design>.fmu carries it: the start values of its parameters C[j,i]."""
    d = own.design
    starts = {v.name: v.start for v in read_fmu_description(dist / f"{d.name}.fmu").modelVariables}
    return np.array([[float(starts[f"C[{j + 1},{i + 1}]"]) for i in range(d.n)] for j in range(d.m)])


def oracle_law(own: oracle.DesignScenario, fuzzy_mode: int | None) -> oracle.Design:
    """The oracle's Design for the scenario's controller: its own C, or for m > 1 with poles the FMU's C checked
    by the oracle (DesignError if it does not place the requested poles with CB = I)."""
    return own.law(fuzzy_mode, None if own.unique_surface else fmu_surface(own))


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.stem)
def test_harness_and_oracle_read_the_files_alike(path: Path) -> None:
    """Every value the FMU loop gets from the harness's reading of a scenario and its design equals the oracle's
    reading, field by field: the grid, x0, the plant's A and B, x_ref, dx_ref and w at every communication point,
    the controller's start values (the design's, as the FMU is built with them, and the scenario's overrides), the
    requested poles and the integer encodings of the laws. C is compared where it is unique (given, or m = 1)."""
    ours, own = load_design_scenario(path), oracle.load_design_scenario(path)
    d, n, m = own.design, own.design.n, own.design.m
    assert (ours.name, ours.design.name, ours.design.path.resolve()) == (own.name, d.name, own.design_file.resolve())
    run = ours.raw.scenario
    assert (run.duration, run.plant_step, run.controller_period) == (own.duration, own.plant_step,
                                                                     own.controller_period)
    assert ours.ratio == own.ratio
    np.testing.assert_array_equal(ours.times(), own.times)
    starts = ours.start_values()
    plant = starts["plant"]
    np.testing.assert_array_equal([plant[f"x0[{i + 1}]"] for i in range(n)], own.x0)
    np.testing.assert_array_equal([[plant[f"A[{i + 1},{k + 1}]"] for k in range(n)] for i in range(n)], own.A)
    np.testing.assert_array_equal([[plant[f"B[{i + 1},{j + 1}]"] for j in range(m)] for i in range(n)], own.B)
    signals = ours.signals(ours.times())
    for name, theirs in (("x_ref", own.x_ref), ("dx_ref", own.dx_ref), ("w", own.w)):
        for i in range(n):
            np.testing.assert_array_equal(signals[f"{name}[{i + 1}]"], theirs[:, i], err_msg=f"{name}[{i + 1}]")
    assert starts["controller"] == own.controller
    params = ours.design.controller_parameters()
    np.testing.assert_array_equal(params["A"], d.A)
    np.testing.assert_array_equal(params["B"], d.B)
    if d.poles is None:
        np.testing.assert_array_equal(params["C"], d.C)
    elif m == 1:
        np.testing.assert_allclose(params["C"], d.C, rtol=0, atol=1e-12 * np.abs(d.C).max())
    if d.poles is None:
        assert ours.design.requested_poles is None
    else:
        np.testing.assert_array_equal(np.sort_complex(ours.design.requested_poles), np.sort_complex(d.poles))
    for key in ("delta", "upsilon", "phi_bl", "u_max", *FUZZY_DEFAULTS):
        np.testing.assert_array_equal(params[key], getattr(d, key), err_msg=key)
    assert params["epsilon"] == d.epsilon
    assert oracle.FUZZY_MODES[params["fuzzy_mode"]] == d.fuzzy
    assert oracle.SWITCHING_MODES[params["switching_mode"]] == d.switching
    assert {law: mode for law, (mode, _) in FUZZY_LAWS.items()} == {v: k for k, v in oracle.FUZZY_MODES.items()}
    assert SWITCHING_LAWS == {v: k for k, v in oracle.SWITCHING_MODES.items()}


def test_the_oracle_checks_a_surface_it_is_given() -> None:
    """For m > 1 the oracle takes the controller FMU's C only after its own check: the FMU's C passes, a C for
    poles 1 % off fails with the numbers, and a C where the oracle fixes C itself is refused."""
    own = oracle.load_design_scenario(ROOT / "designs" / "scenarios" / "two_input_step.toml")
    assert not own.unique_surface
    C = fmu_surface(own)
    own.law(None, C)
    wrong = oracle.sliding_surface(own.design.A, own.design.B, [-4.04, -6.06])
    with pytest.raises(oracle.DesignError, match=r"are not the poles .* \(off by 6\.00e-02"):
        own.law(None, wrong)
    with pytest.raises(oracle.DesignError, match="CB is not I"):
        own.law(None, 2.0 * C)
    with pytest.raises(oracle.DesignError, match="pass the controller's C"):
        own.law(None)
    single = oracle.load_design_scenario(ROOT / "designs" / "scenarios" / "two_mass_drive_step.toml")
    with pytest.raises(oracle.DesignError, match="fixes C itself"):
        single.law(None, single.design.C)


#: (scenario, variant) pairs whose sampled loop chatters while reaching (see the module docstring).
CHATTERING = {("excavator_linear_step", "design"), ("two_mass_drive_step", "smc"), ("two_mass_drive_step", "design")}


@pytest.mark.parametrize("variant", ["smc", "design"])
@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.stem)
def test_closed_loop_agrees_with_the_oracle(path: Path, variant: str) -> None:
    name = path.stem
    own = oracle.load_design_scenario(path)
    model = oracle_law(own, 0 if variant == "smc" else None)
    rec = run_design_scenario(load_design_scenario(path), DIST, {"fuzzy_mode": 0} if variant == "smc" else {})
    assert rec.complete, rec.error
    n, m, ratio = model.n, model.m, own.ratio
    T = own.plant_step * ratio
    N = own.steps // ratio
    x_ref, w = own.x_ref[::ratio][:N], own.w[::ratio][:N]
    dA, dB = own.A - model.A, own.B - model.B  # the plant the controller meets, against its design's model
    perts: dict[tuple, oracle.Perturbation] = {}

    def perturbation(k: int, t: float) -> oracle.Perturbation:
        key = tuple(w[k])
        if key not in perts:
            perts[key] = oracle.Perturbation(dA, dB, w[k])
        return perts[key]

    def reference(t: float) -> tuple[np.ndarray, np.ndarray]:
        return x_ref[int(round(t / T))], np.zeros(n)

    x_fmu = np.column_stack([rec.columns[f"x[{i + 1}]"][::ratio][:N + 1] for i in range(n)])
    u_fmu = np.column_stack([rec.columns[f"u[{j + 1}]"][::ratio][:N] for j in range(m)])
    s_fmu = np.column_stack([rec.columns[f"s[{j + 1}]"][::ratio][:N] for j in range(m)])
    x_scale = np.abs(x_fmu).max(axis=0) + 1e-300
    u_scale = np.abs(u_fmu).max() + 1e-300
    Phi, Gamma, _ = oracle.discretise(own.A, np.eye(n), T)  # x+ = Phi x + Gamma (B u + w)
    worst_law = worst_step = 0.0
    for k in range(N):
        law = oracle.control(model, x_fmu[k], x_ref[k], np.zeros(n), s_fmu[k - 1] if k > 0 else None)
        worst_law = max(worst_law, float(np.abs(law.u - u_fmu[k]).max() / u_scale))
        predicted = model.x_op + Phi @ (x_fmu[k] - model.x_op) + Gamma @ (own.B @ (u_fmu[k] - model.u_op) + w[k])
        worst_step = max(worst_step, float((np.abs(predicted - x_fmu[k + 1]) / x_scale).max()))
    print(f"{name} {variant}: law {worst_law:.2e}, plant step {worst_step:.2e} (relative)", end="")
    assert worst_law < 1e-9 and worst_step < 1e-11
    if (name, variant) in CHATTERING:
        print()
        return
    traj = oracle.simulate(model, own.x0, T, N, q=1, perturbation=perturbation, reference=reference)
    worst_x = float((np.abs(x_fmu - traj.x[:N + 1]) / x_scale).max())
    worst_u = float(np.abs(u_fmu - traj.u).max() / u_scale)
    print(f"; whole run: x {worst_x:.2e}, u {worst_u:.2e}")
    assert worst_x < 1e-9 and worst_u < 1e-9
