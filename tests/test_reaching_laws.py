"""The reaching laws of the design controller (switching_mode 2..6: constant, exponential and power rate,
super-twisting, the discrete-time law) and the LQ sliding matrix, on FMUs built here from one design file
(n = 4, m = 2, [sliding] method = "lq", law "super_twisting" and every reaching-law key given, so that one FMU
runs every law by its switching_mode start value, as a tool would switch it):

* sample by sample against the independent oracle (reference_data/design_oracle.py), FMI 2.0 and 3.0, with the
  tolerances of test_design_vs_oracle.py: at every sample the controller FMU's u equals the oracle's law at the
  FMU loop's state (the super-twisting term v rebuilt by the oracle from the FMU's s), the plant's next state the
  oracle's exact step, and where the loop contracts the oracle's own closed loop stays with the FMU's to 1e-9;
* the theorems, on the FMUs: the constant rate reaches the surface in |s_j(0)| / eta_j as T -> 0; super-twisting
  reaches |s| = O(T^2) in a time that does not shrink with T under a matched disturbance with |d'| <= L; the
  discrete law follows s_k+1 = (1 - q T_s) s_k - eps T_s sgn(s_k) and stays in its band once inside;
* the FMU contracts: a doStep of another size than T_s is an fmi2Error for the discrete law, the super-twisting
  term is FMU state (a restored or deserialized state continues bit for bit).

Runs are short (0.4 to 1 s of plant time at 0.5 to 2 ms); the FMUs are built once (linux64 only: win64 is built
for the shipped designs by build_fmu.py from the same model.c) into the test build cache.
"""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from build_cache import build_inputs, cached, key
from fmu_helpers import ROOT

from harness.design import load_design
from harness.design.scenario import design_system, load_design_scenario, run_design_scenario
from harness.simulation.fmu import FMI_VERSION_ENV, use_fmi_version
from harness.simulation.master import Master
from reference_data import design_oracle as oracle

A = [[0.0, 1.0, 0.0, 0.0], [-2.0, -0.5, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [1.0, 0.0, -3.0, -0.7]]
B = [[0.0, 0.0], [1.0, 0.2], [0.0, 0.0], [0.1, 2.0]]
DESIGN = f"""
[design]
name = "laws_two_input"
description = "n = 4, m = 2 design running every reaching law"
source = "made up for the test"
[plant]
A = {A}
B = {B}
[sliding]
method = "lq"
Q = [[4.0, 0.5, 0.0, 0.0], [0.5, 1.0, 0.0, 0.2], [0.0, 0.0, 4.0, 0.0], [0.0, 0.2, 0.0, 1.0]]
[bounds]
delta = [0.1, 0.1, 0.1, 0.1]
epsilon = 0.1
upsilon = [0.5, 0.5]
[switching]
law = "super_twisting"
phi_bl = [0.05, 0.02]
eta = [2.0, 3.0]
k = [5.0, 8.0]
alpha = [0.5, 0.7]
L = [4.0, 4.0]
q = [20.0, 30.0]
eps = [1.0, 2.0]
T_s = 0.002
[fuzzy]
law = "tanh"
u_Fm = [0.5, 0.5]
sigma_phi = [0.2, 0.2]
[limits]
u_max = [100.0, 100.0]
[tracking]
mode = "state"
C_y = [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
model_poles = [-3.0, -4.0, [-5.0, 2.0]]
"""
#: law -> switching_mode (the FMU's encoding)
MODES = {"constant_rate": 2, "exponential_rate": 3, "power_rate": 4, "super_twisting": 5, "discrete": 6}


def scenario_text(duration: float, step: float, x0: list[float], reference: str = "", disturbance: str = "") -> str:
    return f"""
[scenario]
name = "laws_step"
title = "reaching laws"
source = "made up for the test"
design = "laws_two_input.toml"
duration = {duration}
plant_step = {step}
controller_period = {step}
[initial]
x0 = {x0}
{reference}
{disturbance}
"""


#: A matched disturbance w = B (0.3, -0.2) from t = 0.5 s and a reference step at t = 0.2 s.
STEPS = ('[reference]\nkind = "step"\nvalue = [0.1, 0.0, -0.1, 0.0]\ntime = 0.2',
         '[disturbance]\nkind = "step"\nvalue = ' + str((np.array(B) @ [0.3, -0.2]).tolist()) + "\ntime = 0.5")


def _build(folder: Path) -> None:
    (folder / "laws_two_input.toml").write_text(DESIGN, encoding="utf-8")
    env = {**os.environ, "MINGW_CC": "no-such-cross-compiler"}
    result = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--design", str(folder / "laws_two_input.toml"),
                             "--dist", str(folder / "dist"), "--build-dir", str(folder / "build")],
                            capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr


@pytest.fixture(scope="module")
def built() -> Path:
    """The folder with laws_two_input.toml and dist/ (its controller and plant FMUs, FMI 2.0 and 3.0)."""
    return cached("reaching-laws", key(build_inputs(), [DESIGN]), _build)


@pytest.fixture
def fmi_env(monkeypatch: pytest.MonkeyPatch):
    """Leaves the harness's FMI version choice as it was after the test."""
    monkeypatch.delenv(FMI_VERSION_ENV, raising=False)
    yield
    os.environ.pop(FMI_VERSION_ENV, None)


def scenario(built: Path, tmp_path: Path, text: str):
    (tmp_path / "laws_two_input.toml").write_text(DESIGN, encoding="utf-8")
    path = tmp_path / "laws_step.toml"
    path.write_text(text, encoding="utf-8")
    return load_design_scenario(path)


def oracle_model(built: Path, law: str, fuzzy: str = "none", **changes) -> oracle.Design:
    """The oracle's own reading of the design file (its own LQ surface), with the law switched."""
    return dataclasses.replace(oracle.load_design(built / "laws_two_input.toml"), switching=law, fuzzy=fuzzy,
                               **changes)


def columns(rec, name: str, count: int, ratio: int = 1) -> np.ndarray:
    return np.column_stack([rec.columns[f"{name}[{j + 1}]"][::ratio] for j in range(count)])


def test_lq_surfaces_agree(built: Path) -> None:
    """The harness's LQ surface (scipy's Riccati solver with cross term) is the oracle's (Hamiltonian eigenvectors):
    for the LQ method C is unique for m > 1 as well (the optimal surface with CB = I)."""
    ours, theirs = load_design(built / "laws_two_input.toml"), oracle.load_design(built / "laws_two_input.toml")
    np.testing.assert_allclose(ours.C, theirs.C, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ours.CB, np.eye(2), atol=1e-12)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("law, fuzzy", [(law, "none") for law in MODES] + [("exponential_rate", "tanh")])
def test_law_agrees_with_the_oracle(built: Path, tmp_path: Path, fmi_env, law: str, fuzzy: str, version: int) -> None:
    use_fmi_version(version)
    loaded = scenario(built, tmp_path, scenario_text(1.0, 0.002, [0.2, 0.0, -0.1, 0.0], *STEPS))
    rec = run_design_scenario(loaded, built / "dist", {"switching_mode": MODES[law],
                                                       "fuzzy_mode": 1 if fuzzy == "tanh" else 0})
    assert rec.complete, rec.error
    model = oracle_model(built, law, fuzzy)
    n, m, T = 4, 2, 0.002
    times = loaded.times()
    N = len(times) - 1
    signals = loaded.signals(times)
    x_ref = np.column_stack([signals[f"x_ref[{i + 1}]"] for i in range(n)])
    w = np.column_stack([signals[f"w[{i + 1}]"] for i in range(n)])
    x_fmu, u_fmu, s_fmu = columns(rec, "x", n), columns(rec, "u", m), columns(rec, "s", m)
    x_scale = np.abs(x_fmu).max(axis=0) + 1e-300
    u_scale = np.abs(u_fmu).max() + 1e-300
    Phi, Gamma, _ = oracle.discretise(model.A, np.eye(n), T)
    worst_law = worst_step = 0.0
    v = np.zeros(m)
    for k in range(N):
        out = oracle.control(model, x_fmu[k], x_ref[k], np.zeros(n), s_fmu[k - 1] if k > 0 else None, v)
        worst_law = max(worst_law, float(np.abs(out.u - u_fmu[k]).max() / u_scale))
        predicted = Phi @ x_fmu[k] + Gamma @ (model.B @ u_fmu[k] + w[k])
        worst_step = max(worst_step, float((np.abs(predicted - x_fmu[k + 1]) / x_scale).max()))
        v = v - T * model.k2 * oracle.reaching_direction(model, s_fmu[k])
    print(f"{law} {fuzzy} FMI {version}: law {worst_law:.2e}, plant step {worst_step:.2e}", end="")
    assert worst_law < 1e-9 and worst_step < 1e-11
    perts = {}

    def perturbation(k: int, t: float) -> oracle.Perturbation:
        return perts.setdefault(tuple(w[k]), oracle.Perturbation(np.zeros((n, n)), np.zeros((n, m)), w[k]))

    traj = oracle.simulate(model, loaded.x0, T, N, perturbation=perturbation,
                           reference=lambda t: (x_ref[int(round(t / T))], np.zeros(n)))
    worst_x = float((np.abs(x_fmu - traj.x) / x_scale).max())
    print(f"; whole run: x {worst_x:.2e}")
    assert worst_x < 1e-9


def run_nominal(built: Path, tmp_path: Path, step: float, duration: float, law: str, x0: list[float],
                signals: dict[str, np.ndarray] | None = None, **controller: float):
    """A run on the nominal plant from x0 without reference; `signals` replace the scenario's (e.g. a w(t))."""
    loaded = scenario(built, tmp_path, scenario_text(duration, step, x0))
    starts = {"switching_mode": MODES[law], "fuzzy_mode": 0, "phi_bl[1]": 0.0, "phi_bl[2]": 0.0, **controller}
    if signals is None:
        rec = run_design_scenario(loaded, built / "dist", starts)
    else:
        system = design_system(loaded.design, step, step)
        values = loaded.start_values()
        values["controller"].update(starts)
        times = loaded.times()
        with Master.load(system, built / "dist") as master:
            rec = master.run(times, {**loaded.signals(times), **signals}, values)
    assert rec.complete, rec.error
    return loaded, rec


X0 = [0.3, 0.0, -0.2, 0.4]


def test_constant_rate_reaching_time(built: Path, tmp_path: Path) -> None:
    """s_j' = -eta_j sgn(s_j) on the nominal plant: s_j reaches 0 at |s_j(0)| / eta_j. Sampled at T, the first sample
    with |s_j| <= eta_j T (one step of the law) comes at most one period early, and the law's u_eq, held over a
    period, lets s drift by O(T^2) per step, O(T) in time over the reaching phase: so |t_reach - |s0| / eta| <= c T.
    Measured c (both channels, T = 4, 2, 1 ms): at most 1.0 (the sample's own quantisation); asserted: 2."""
    C = load_design(built / "laws_two_input.toml").C
    s0 = C @ np.array(X0)
    eta = np.array([2.0, 3.0])
    predicted = np.abs(s0) / eta
    errors = []
    for T in (0.004, 0.002, 0.001):
        _, rec = run_nominal(built, tmp_path, T, float(predicted.max()) + 0.1, "constant_rate", X0)
        s = columns(rec, "s", 2)
        t = rec.columns["time"]
        for j in range(2):
            reached = t[np.argmax(np.abs(s[:, j]) <= eta[j] * T * (1 + 1e-9))]
            errors.append(abs(reached - predicted[j]) / T)
            assert abs(reached - predicted[j]) <= 2 * T, (T, j, reached, predicted[j])
    print("reaching-time errors / T:", np.round(errors, 3))


#: The super-twisting band in units of T^2 (measured residuals: 14.6 T^2 at T = 2 ms, 15.3 T^2 at 1 ms).
BAND_T2 = 25.0


def test_super_twisting_converges_in_finite_time(built: Path, tmp_path: Path) -> None:
    """s_j' = -k1 |s_j|^(1/2) sgn(s_j) + v_j + d_j(t), v_j' = -k2 sgn(s_j), with the matched disturbance
    w = B d, d_j = 0.5 sin(6 t + j) (CB = I, so d enters s_j as is; |d_j'| = 3 <= L = 4, k1 = 3, k2 = 4.4): after a
    reaching time that does not depend on T, |s| stays O(T^2) (second-order sliding: halving T quarters the
    residual; first-order sliding would leave O(T)). Measured: max |s| after 1 s 5.8e-5 (T = 2 ms) and 1.5e-5
    (1 ms), ratio 3.8; |s| <= 25 T^2 for good from t = 0.910 s and 0.901 s."""
    residual, entered = [], []
    for T in (0.002, 0.001):
        times = np.arange(int(round(1.5 / T)) + 1) * T
        d = np.column_stack([0.5 * np.sin(6.0 * times + j) for j in range(2)])
        w = d @ np.array(B).T
        _, rec = run_nominal(built, tmp_path, T, 1.5, "super_twisting", X0,
                             {f"w[{i + 1}]": w[:, i] for i in range(4)})
        s = np.abs(columns(rec, "s", 2)).max(axis=1)
        residual.append(float(s[times >= 1.0].max()))
        entered.append(float(times[np.nonzero(s > BAND_T2 * T**2)[0][-1] + 1]))
    print(f"super-twisting: max |s| after 1 s {residual}, |s| <= {BAND_T2} T^2 from t = {entered}")
    assert residual[1] < residual[0] / 3.0          # O(T^2): halving T divides the band by about 4
    assert max(residual) < BAND_T2 * 0.001**2 * 4   # and inside BAND_T2 T^2
    assert abs(entered[1] - entered[0]) < 0.05 and max(entered) < 1.0   # in finite time, nearly the same for both T


def test_discrete_law_stays_in_its_band(built: Path, tmp_path: Path) -> None:
    """On the nominal plant at T_s (the plant FMU integrates exactly over the step with u held), the discrete law
    gives s_k+1 = (1 - q T_s) s_k - eps T_s sgn(s_k) to rounding; |s_j| enters the band eps_j T_s / (1 - q_j T_s)
    and stays from the step after reaching."""
    T, q, eps = 0.002, np.array([20.0, 30.0]), np.array([1.0, 2.0])
    _, rec = run_nominal(built, tmp_path, T, 0.4, "discrete", X0)
    s = columns(rec, "s", 2)
    predicted = (1 - q * T) * s[:-1] - eps * T * np.sign(s[:-1])
    scale = np.abs(s).max()
    assert np.abs(predicted - s[1:]).max() <= 1e-9 * scale
    band = eps * T / (1 - q * T)
    for j in range(2):
        inside = np.abs(s[:, j]) <= band[j] * (1 + 1e-9)
        first = int(np.argmax(inside))
        assert inside[first] and first > 0 and np.all(inside[first:]), (j, first)


def test_discrete_law_refuses_another_step(built: Path, tmp_path: Path) -> None:
    """A doStep of another size than T_s is an error for the discrete law (logged, the run stops)."""
    _, rec_ok = run_nominal(built, tmp_path, 0.002, 0.01, "discrete", X0)
    loaded = scenario(built, tmp_path, scenario_text(0.01, 0.001, X0))
    rec = run_design_scenario(loaded, built / "dist", {"switching_mode": 6})
    assert not rec.complete and "is not the controller period T_s = 0.002" in rec.error, rec.error


def test_super_twisting_term_is_fmu_state(built: Path) -> None:
    """v of super-twisting is FMU state: a state got after some steps, or serialized and deserialized into a fresh
    instance, continues exactly as the run it was taken from."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu = built / "dist" / "laws_two_input.fmu"
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(fmu))

    def instance() -> FMU2Slave:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="laws_two_input",
                          instanceName="st")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.setInteger([vr["switching_mode"]], [5])
        slave.exitInitializationMode()
        return slave

    def run(slave: FMU2Slave, t0: float, steps: int) -> list[float]:
        out = []
        for k in range(steps):
            slave.setReal([vr[f"x[{i + 1}]"] for i in range(4)], [0.1 * np.sin(k + i) for i in range(4)])
            out += slave.getReal([vr["u[1]"], vr["u[2]"]])
            slave.doStep(t0 + k * 0.001, 0.001)
        return out

    first = instance()
    run(first, 0.0, 10)
    state = first.getFMUstate()
    blob = first.serializeFMUstate(state)
    reference = run(first, 0.01, 10)
    first.setFMUstate(state)
    assert run(first, 0.01, 10) == reference
    second = instance()
    second.setFMUstate(second.deSerializeFMUstate(blob))
    assert run(second, 0.01, 10) == reference
    fresh = instance()
    assert run(fresh, 0.0, 10) != reference  # v (and only the state) makes the difference: same inputs
    for slave in (first, second, fresh):
        slave.terminate()
        slave.freeInstance()


@pytest.mark.parametrize("starts, message", [
    ({"q[2]": 600.0}, "q[2] T_s = 1.2: the discrete reaching law needs 0 < q_j T_s < 1"),
    ({"eps[1]": 0.0}, "eps[1] = 0: the discrete reaching law needs eps_j > 0"),
    ({"T_s": 1e3, "A[1,1]": 5.0}, "C Gamma (Gamma = int_0^T_s e^(A t) dt B, T_s = 1000) is singular"),
])
def test_discrete_law_checks_at_initialization(built: Path, starts: dict, message: str) -> None:
    """switching_mode 6 with parameters the discrete law cannot use: fmi2ExitInitializationMode fails with the
    reason logged under the function's name (an unstable A over T_s = 1000 s overflows e^(A T_s))."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    from fmu_helpers import _libc

    fmu = built / "dist" / "laws_two_input.fmu"
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    logged: list[str] = []
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier="laws_two_input",
                      instanceName="d")
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, text: logged.append(
        text.decode()))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc.free)
    slave.instantiate(callbacks=callbacks, loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setInteger([vr["switching_mode"]], [6])
    slave.setReal([vr[name] for name in starts], list(starts.values()))
    with pytest.raises(FMICallException):
        slave.exitInitializationMode()
    assert any(text.startswith("fmi2ExitInitializationMode: ") and message in text for text in logged), logged
    slave.freeInstance()


def test_accept_checks_the_super_twisting_law(built: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`accept --design`'s law check on this FMU (its design file's law is super-twisting): the oracle advances v
    from s as the FMU does, so 300 samples x 4 fuzzy modes agree to the check's tolerance; with v left at 0 the
    same check fails."""
    from harness.design import accept

    fmu, design = built / "dist" / "laws_two_input.fmu", load_design(built / "laws_two_input.toml")
    result = accept.check_law(fmu, design)
    assert result.passed, result.summary
    monkeypatch.setattr(accept, "advance_twisting", lambda model, v, s, h: v)
    assert not accept.check_law(fmu, design).passed


# ------------------------------------------------------------------------------------------------ tracking modes
R_STEP = np.array([0.1, -0.05])  # r from t = 0.1 s


def run_tracking(built: Path, tmp_path: Path, tracking_mode: int, duration: float = 5.0, step: float = 0.002):
    """The loop with the reference r[j] wired to the controller (the scenario's x_ref, dx_ref stay 0 and are not
    used in tracking_mode 1, 2): the exponential-rate law with its boundary layer, nominal plant, x0 = 0."""
    from harness.simulation.system import Input, Port

    loaded = scenario(built, tmp_path, scenario_text(duration, step, [0.0] * 4))
    system = design_system(loaded.design, step, step)
    system = dataclasses.replace(system, inputs=system.inputs + tuple(
        Input(f"r[{j + 1}]", Port("controller", f"r[{j + 1}]")) for j in range(2)))
    times = loaded.times()
    r = np.where(times[:, None] >= 0.1 - 1e-12, R_STEP[None, :], 0.0)
    values = loaded.start_values()
    values["controller"].update({"switching_mode": 3, "fuzzy_mode": 0, "tracking_mode": tracking_mode})
    with Master.load(system, built / "dist") as master:
        rec = master.run(times, {**loaded.signals(times), **{f"r[{j + 1}]": r[:, j] for j in range(2)}}, values)
    assert rec.complete, rec.error
    return loaded, rec, r


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("tracking_mode", [1, 2])
def test_tracking_mode_agrees_with_the_oracle(built: Path, tmp_path: Path, fmi_env, tracking_mode: int,
                                              version: int) -> None:
    """tracking_mode 1 (x_ref the equilibrium of r for y = C_y x) and 2 (the reference model A_m = A - B K_m,
    B_m = B N inside the FMU): sample by sample, the FMU's u is the oracle's law at the oracle's own x_ref, dx_ref
    (its equilibrium solve; its own exact discretisation of the reference model, with the FMU's K_m, whose
    eigenvalues the oracle checks: K_m is not unique for m = 2); the whole run stays with the oracle's to 1e-9;
    and y = C_y x settles at r (the point of both modes)."""
    use_fmi_version(version)
    loaded, rec, r = run_tracking(built, tmp_path, tracking_mode)
    design = loaded.design
    model = oracle_model(built, "exponential_rate", tracking={1: "output", 2: "model"}[tracking_mode],
                         K_m=design.K_m)
    if tracking_mode == 2:
        eig = np.sort_complex(np.linalg.eigvals(model.A - model.B @ model.K_m))
        np.testing.assert_allclose(eig, np.sort_complex(design.model_poles), rtol=1e-9)
    n, m, T = 4, 2, 0.002
    N = len(loaded.times()) - 1
    x_fmu, u_fmu = columns(rec, "x", n), columns(rec, "u", m)
    u_scale = np.abs(u_fmu).max() + 1e-300

    def references():
        ref_model = oracle.ReferenceModel(model, T) if tracking_mode == 2 else None
        for k in range(N):
            if ref_model is None:
                yield oracle.equilibrium_reference(model, r[k]), np.zeros(n)
            else:
                yield ref_model.reference(r[k])
                ref_model.advance(r[k])

    worst = 0.0
    for k, (x_ref, dx_ref) in enumerate(references()):
        out = oracle.control(model, x_fmu[k], x_ref, dx_ref, None)
        worst = max(worst, float(np.abs(out.u - u_fmu[k]).max() / u_scale))
    stream = references()
    traj = oracle.simulate(model, np.zeros(n), T, N, reference=lambda t: next(stream))
    worst_x = float((np.abs(x_fmu - traj.x) / (np.abs(x_fmu).max(axis=0) + 1e-300)).max())
    y_end = model.C_y @ x_fmu[-1]
    print(f"tracking_mode {tracking_mode} FMI {version}: law {worst:.2e}, whole run x {worst_x:.2e}, "
          f"y(end) - r = {y_end - R_STEP}")
    assert worst < 1e-9 and worst_x < 1e-9
    np.testing.assert_allclose(y_end, R_STEP, atol=1e-3 * np.abs(R_STEP).max())


def test_reference_model_is_fmu_state(built: Path) -> None:
    """x_m (tracking_mode 2) is FMU state: a restored or deserialized state continues bit for bit; the cached
    Phi_m, Gamma_m are recomputed when the step size changes (a run with steps of 1 ms then 2 ms equals the oracle's
    reference model over the same steps)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu = built / "dist" / "laws_two_input.fmu"
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="laws_two_input", instanceName="m")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setInteger([vr["tracking_mode"], vr["switching_mode"], vr["fuzzy_mode"]], [2, 3, 0])
    slave.exitInitializationMode()
    slave.setReal([vr["r[1]"], vr["r[2]"]], list(R_STEP))
    model = oracle_model(built, "exponential_rate", tracking="model", K_m=load_design(built / "laws_two_input.toml").K_m)
    t, outputs = 0.0, []
    for h in [0.001] * 5 + [0.002] * 5:
        ref_model = oracle.ReferenceModel(model, h)
        ref_model.x_m = np.zeros(4) if not outputs else outputs[-1][1]
        got = np.array(slave.getReal([vr[f"s[{j + 1}]"] for j in range(2)]))
        x_ref, dx_ref = ref_model.reference(R_STEP)
        np.testing.assert_allclose(got, oracle.control(model, np.zeros(4), x_ref, dx_ref).s, rtol=1e-12,
                                   atol=1e-15)
        ref_model.advance(R_STEP)
        outputs.append((got, ref_model.x_m))
        slave.doStep(t, h)
        t += h
    state = slave.getFMUstate()
    blob = slave.serializeFMUstate(state)

    def more() -> list[float]:
        out, now = [], t
        for _ in range(5):
            out += slave.getReal([vr["s[1]"], vr["s[2]"]])
            slave.doStep(now, 0.002)
            now += 0.002
        return out

    reference = more()
    slave.setFMUstate(state)
    assert more() == reference
    slave.setFMUstate(slave.deSerializeFMUstate(blob))
    assert more() == reference
    slave.terminate()
    slave.freeInstance()


@pytest.mark.parametrize("law", list(MODES))
def test_every_output_against_the_oracle_for_random_inputs(built: Path, law: str) -> None:
    """Each reaching law with the tanh fuzzy term, 200 random samples of x, x_ref and dx_ref (a third near the
    surface): every output of the FMU (u, u_eq, u_sw, u_fuzzy, s, phi) equals the oracle's to 1e-9 of its scale
    (the dx_ref term of u_eq, and the discrete law's x_ref,k+1 = x_ref,k + T_s dx_ref,k, included), with steps of
    T_s = 2 ms and the super-twisting v advanced by the oracle from s."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu = built / "dist" / "laws_two_input.fmu"
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier="laws_two_input",
                      instanceName="o")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setInteger([vr["switching_mode"], vr["fuzzy_mode"]], [MODES[law], 1])
    slave.exitInitializationMode()
    model = oracle_model(built, law, "tanh")
    rng = np.random.default_rng(MODES[law])
    names = ("u", "u_eq", "u_sw", "u_fuzzy", "s", "phi")
    inputs = [vr[f"{name}[{i + 1}]"] for name in ("x", "x_ref", "dx_ref") for i in range(4)]
    outputs = [vr[f"{name}[{j + 1}]"] for name in names for j in range(2)]
    v, worst = np.zeros(2), 0.0
    for k in range(200):
        x, x_ref, dx_ref = rng.normal(size=4), rng.normal(size=4), rng.normal(size=4)
        if rng.random() < 0.3:
            x = x_ref + 1e-3 * rng.normal(size=4)
        slave.setReal(inputs, [*x, *x_ref, *dx_ref])
        got = np.array(slave.getReal(outputs)).reshape(6, 2)
        out = oracle.control(model, x, x_ref, dx_ref, None, v)
        for row, name in enumerate(names):
            expected = getattr(out, name)
            scale = max(float(np.abs(expected).max()), float(np.abs(out.u_eq).max()), 1e-300)
            worst = max(worst, float(np.abs(got[row] - expected).max()) / scale)
        slave.doStep(k * 0.002, 0.002)
        v = v - 0.002 * model.k2 * oracle.reaching_direction(model, out.s) if law == "super_twisting" else v
    slave.terminate()
    slave.freeInstance()
    print(f"{law}: worst relative difference {worst:.2e}")
    assert worst < 1e-9
