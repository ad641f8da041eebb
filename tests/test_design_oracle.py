"""The design oracle (reference_data/design_oracle.py) and the example design files (designs/*.toml).

Synthesis is checked by its properties (Remarks 2, 3 and (9), (10)): the eigenvalues of A - B K_E are the requested
poles plus m zeros (compared through the characteristic polynomial, which stays well conditioned for repeated
poles), C (A - B K_E) = 0, c_n = 1 (m = 1) or CB = I (m > 1). The law is checked against the paper's special case
(reference_data/oracle.py, Section III) and branch by branch; the simulator against scipy. Each example design is
re-derived from its physical parameters, synthesised, and run through its scenario of designs/README.md. The
oracle's reader of design scenario files is checked on a toy file and on every kind of bad input.
"""
from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from reference_data import oracle as paper_oracle
from reference_data.design_oracle import (SCHEMA, Design, DesignError, Perturbation, ackermann, check_schema,
                                          control, discretise, expand_poles, expm, is_controllable, load_design,
                                          load_design_scenario, matching_bounds, matrix_poly, pole_errors, real_poly,
                                          simulate, sliding_surface, surface_coordinates)

ROOT = Path(__file__).resolve().parent.parent
DESIGNS = ROOT / "designs"
PAPER = tomllib.loads((ROOT / "reference_data" / "paper.toml").read_text())


# ============================================================================================ synthesis
def assert_synthesis(A: np.ndarray, B: np.ndarray, poles: list, C: np.ndarray) -> None:
    """The properties of a synthesised surface (Remarks 2, 3, (9), (10))."""
    n, m = B.shape
    d = Design(A=A, B=B, C=C, delta=None, epsilon=0.0, upsilon=None)
    Acl = A - B @ d.K_E
    scale = max(1.0, np.abs(A).max(), np.abs(B @ d.K_E).max())
    assert np.abs(C @ Acl).max() <= 1e-9 * scale * np.abs(C).max(), "(10): C (A - B K_E) = 0"
    want = real_poly(np.concatenate([expand_poles(poles), np.zeros(m)]))
    got = np.poly(Acl).real
    tol = 1e-8 * np.maximum(1.0, np.abs(want)) * scale ** np.arange(n + 1)
    assert np.all(np.abs(got - want) <= tol), f"characteristic polynomial {got} != {want}"
    if m == 1:
        assert C[0, -1] == 1.0, "Remark 3: c_n = 1"
    else:
        assert np.abs(C @ B - np.eye(m)).max() <= 1e-10, "CB = I"


def random_pair(rng: np.random.Generator, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """A random controllable (A, B)."""
    while True:
        A, B = rng.standard_normal((n, n)), rng.standard_normal((n, m))
        if is_controllable(A, B, 1e-6):
            return A, B


POLE_SETS = {  # n - m -> list of pole sets: distinct, repeated, complex, repeated complex
    1: [[-1.0], [-7.5]],
    2: [[-1.0, -2.0], [-3.0, -3.0], [[-1.0, 2.0]]],
    3: [[-1.0, -2.0, -3.0], [-2.0, -2.0, -2.0], [-1.0, [-2.0, 1.0]]],
    4: [[-1.0, -1.0, -2.0, -2.0], [[-1.0, 1.0], [-1.0, 1.0]], [-0.5, -1.0, [-3.0, 2.0]]],
    5: [[-1.0, -1.0, -1.0, -1.0, -1.0], [-2.0, [-1.0, 1.0], [-1.5, 0.5]]],
}


@pytest.mark.parametrize("n,m", [(n, m) for n in range(2, 7) for m in (1, 2, 3) if m < n])
def test_synthesis_properties(n: int, m: int):
    """m = 1, 2, 3, n up to 6, distinct, repeated, complex and repeated complex poles, both m > 1 paths
    (n - m <= m: A12^+ (A11 - L); n - m > m: single-input reduction)."""
    rng = np.random.default_rng(100 * n + m)
    for poles in POLE_SETS[n - m]:
        for _ in range(3):
            A, B = random_pair(rng, n, m)
            assert_synthesis(A, B, poles, sliding_surface(A, B, poles))


def test_single_input_matches_ackermann_surface():
    """m = 1: C from the null space of A - b k_E equals, after normalisation, c = e_n^T Q^-1 psi(A), psi(s) the
    polynomial of the sliding poles (an independent closed form: c b = 1 and c (A - b k_E) = 0)."""
    rng = np.random.default_rng(5)
    for n in range(2, 7):
        A, B = random_pair(rng, n, 1)
        poles = [-1.0 - 0.5 * i for i in range(n - 1)]
        Q = np.hstack([np.linalg.matrix_power(A, i) @ B for i in range(n)])
        q = np.linalg.solve(Q.T, np.eye(n)[-1])
        c = q @ matrix_poly(A, real_poly(expand_poles(poles)))
        C = sliding_surface(A, B, poles)
        np.testing.assert_allclose(C[0], c / c[-1], rtol=1e-7, atol=1e-9 * np.abs(c / c[-1]).max())
        k = ackermann(A, B[:, 0], np.concatenate([expand_poles(poles), [0.0]]))
        d = Design(A=A, B=B, C=C, delta=None, epsilon=0.0, upsilon=None)
        np.testing.assert_allclose(d.K_E[0], k, rtol=1e-7, atol=1e-9 * np.abs(k).max())  # (9) = Ackermann's gain


def test_excavator_surface_from_poles():
    """Section III-C: poles {-10, -10} give c1 = 100, c2 = 20 (32), and K_E is (33)."""
    nom = PAPER["nominal"]
    a1, a2, a3, b = (nom[k]["value"] for k in ("a1_hat", "a2_hat", "a3_hat", "b_hat"))
    A = np.array([[0, 1, 0], [0, 0, 1], [-a1, -a2, -a3]])
    B = np.array([[0.0], [0.0], [b]])
    C = sliding_surface(A, B, [-10.0, -10.0])
    np.testing.assert_allclose(C, [[100.0, 20.0, 1.0]], rtol=1e-6)
    d = Design(A=A, B=B, C=np.array([[100.0, 20.0, 1.0]]), delta=None, epsilon=0.0, upsilon=None)
    np.testing.assert_allclose(d.K_E[0], np.array([-a1, 100.0 - a2, 20.0 - a3]) / b, rtol=1e-12)


def test_surface_coordinates_give_the_sliding_dynamics():
    """W B = 0, [W; C][P Q] = I and eig(W A P) = the sliding poles."""
    rng = np.random.default_rng(9)
    A, B = random_pair(rng, 6, 2)
    poles = [-1.0, -2.0, [-1.5, 0.5]]
    C = sliding_surface(A, B, poles)
    W, P, Q = surface_coordinates(B, C)
    assert np.abs(W @ B).max() < 1e-12
    np.testing.assert_allclose(np.vstack([W, C]) @ np.hstack([P, Q]), np.eye(6), atol=1e-10)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(W @ A @ P)), np.sort_complex(expand_poles(poles)),
                               atol=1e-8)


@pytest.mark.parametrize("what", ["count", "unstable", "uncontrollable", "pair", "cb"])
def test_synthesis_rejects_bad_designs(what: str):
    """Wrong number of poles, poles not in the open left half plane, an uncontrollable pair, a malformed complex
    pole, a singular CB: DesignError."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]])
    B = np.array([[0.0], [0.0], [1.0]])
    with pytest.raises(DesignError):
        if what == "count":
            sliding_surface(A, B, [-1.0])
        elif what == "unstable":
            sliding_surface(A, B, [-1.0, 0.0])
        elif what == "uncontrollable":
            sliding_surface(np.diag([-1.0, -2.0, -3.0]), np.array([[1.0], [0.0], [0.0]]), [-1.0, -2.0])
        elif what == "pair":
            sliding_surface(A, B, [[-1.0, 0.0, 2.0]])
        else:
            Design(A=A, B=B, C=np.array([[1.0, 1.0, 0.0]]), delta=None, epsilon=0.0, upsilon=None)


# ============================================================================================ law
def excavator_design(fuzzy: str, phi_bl: float) -> Design:
    """The Section III law as a Design, from paper.toml (phi_bl in units of phi = b_hat s)."""
    nom, des = PAPER["nominal"], PAPER["design"]
    a1, a2, a3, b = (nom[k]["value"] for k in ("a1_hat", "a2_hat", "a3_hat", "b_hat"))
    return Design(A=np.array([[0, 1, 0], [0, 0, 1], [-a1, -a2, -a3]]), B=np.array([[0.0], [0.0], [b]]),
                  C=np.array([[des["c1"]["value"], des["c2"]["value"], 1.0]]),
                  delta=np.array(des["delta"]["value"]), epsilon=des["epsilon"]["value"],
                  upsilon=[des["v"]["value"]], phi_bl=[phi_bl], fuzzy=fuzzy, u_Fm=[des["u_Fm"]["value"]],
                  sigma_phi=[des["sigma_t"]["value"]], u_max=[10.0])


@pytest.mark.parametrize("fuzzy_mode,phi_bl", [(0, 0.0), (1, 0.0), (0, 50.0), (1, 50.0)])
def test_law_equals_the_papers_special_case(fuzzy_mode: int, phi_bl: float):
    """For the excavator, the general law equals (32)-(36) of reference_data/oracle.py (an independent, earlier
    implementation) for random inputs, with dx_ref = (v_ref, a_ref, 0) and phi_bl(design) = b_hat phi_bl(fsmc)."""
    plant = paper_oracle.PlantParams.from_paper()
    c = paper_oracle.ControllerParams.from_paper(plant, fuzzy_mode=fuzzy_mode, phi_bl=phi_bl)
    d = excavator_design("tanh" if fuzzy_mode else "none", c.b * phi_bl)
    rng = np.random.default_rng(34)
    for _ in range(500):
        xr, vr, ar = rng.uniform(0, 0.442), rng.normal(0, 0.2), rng.normal(0, 5.0)
        x, v, a = xr + rng.normal(0, 0.02), vr + rng.normal(0, 0.1), ar + rng.normal(0, 5.0)
        ref = paper_oracle.control_law(c, xr, vr, ar, x, v, a)
        o = control(d, [x, v, a], [xr, vr, ar], [vr, ar, 0.0])
        for name, r in zip(("u", "u_eq", "u_sw", "u_fuzzy", "s"), ref):
            got = float(getattr(o, name)[0])
            assert abs(got - r) <= 1e-12 * max(1.0, abs(r)), f"{name}: {got} != {r}"
        assert o.phi[0] == pytest.approx(c.b * o.s[0], rel=1e-15)


def gamma_design(law: str) -> Design:
    """A small m = 2 design for branch tests of (21), (24), (25)."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, -2.0, 0.5]])
    B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    C = sliding_surface(A, B, [-2.0])
    return Design(A=A, B=B, C=C, delta=[0.1, 0.2, 0.3], epsilon=0.2, upsilon=[0.1, 0.2], fuzzy=law,
                  gamma_m=[2.0, 3.0], sigma_s=[0.5, 0.7], sigma_ds=[0.01, 0.02], u_Fm=[0.4, 0.5],
                  sigma_phi=[0.3, 0.6])


def test_fuzzy_gamma_branches():
    """(24) for s_j Delta s_j > 0 and < 0, (25) where s_j Delta s_j = 0 or on the first sample, (25) for law gamma."""
    d = gamma_design("gamma_delta")
    x = np.array([0.3, -0.2, 0.1])
    o0 = control(d, x)
    s = o0.s
    large = 1.0 - np.exp(-np.abs(s) / d.sigma_s)
    np.testing.assert_allclose(o0.u_fuzzy, -d.gamma_m * large * o0.phi, rtol=1e-15)  # first sample: (25)
    ds = np.array([0.005, -0.004]) * np.sign(s)  # s Delta s > 0 on channel 0 (away), < 0 on channel 1 (towards)
    o1 = control(d, x, s_prev=s - ds)
    f_away = 1.0 - np.exp(-abs(ds[0]) / d.sigma_ds[0])
    f_towards = np.exp(-abs(ds[1]) / d.sigma_ds[1])
    np.testing.assert_allclose(o1.u_fuzzy, -d.gamma_m * large * np.array([f_away, f_towards]) * o1.phi, rtol=1e-14)
    o2 = control(d, x, s_prev=s)  # Delta s = 0: (25)
    np.testing.assert_allclose(o2.u_fuzzy, o0.u_fuzzy, rtol=1e-15)
    d25 = gamma_design("gamma")
    np.testing.assert_allclose(control(d25, x, s_prev=s - ds).u_fuzzy, o0.u_fuzzy, rtol=1e-15)


def test_switching_sat_saturation_and_known_plant():
    """sgn(0) = 0; sat(phi/phi_bl) inside the layer; (16) gain upsilon; u clipped to +-u_max (28); phi = (CB)^T s."""
    d = gamma_design("tanh")
    x = np.array([0.3, -0.2, 0.1])
    o = control(d, x)
    np.testing.assert_allclose(o.phi, (d.C @ d.B).T @ (d.C @ x), rtol=1e-15)
    np.testing.assert_allclose(o.u_fuzzy, -d.u_Fm * np.tanh(o.phi / d.sigma_phi), rtol=1e-15)
    gain = (d.upsilon + (d.delta[None, :] + d.epsilon * np.abs(d.K_E)) @ np.abs(x)) / (1 - d.epsilon)
    np.testing.assert_allclose(o.u_sw, -gain * np.sign(o.phi), rtol=1e-14)
    o0 = control(d, np.zeros(3))  # s = 0 exactly: sgn(0) = 0, tanh(0) = 0
    assert np.all(o0.u_sw == 0.0) and np.all(o0.u_fuzzy == 0.0)
    bl = Design(A=d.A, B=d.B, C=d.C, delta=d.delta, epsilon=d.epsilon, upsilon=d.upsilon, phi_bl=[10.0, 1e-9])
    ob = control(bl, x)
    assert ob.u_sw[0] == pytest.approx(-gain[0] * ob.phi[0] / 10.0, rel=1e-14)
    assert ob.u_sw[1] == pytest.approx(-gain[1] * np.sign(ob.phi[1]), rel=1e-14)
    kp = Design(A=d.A, B=d.B, C=d.C, delta=d.delta, epsilon=d.epsilon, upsilon=d.upsilon, switching="known_plant")
    np.testing.assert_allclose(control(kp, x).u_sw, -d.upsilon * np.sign(o.phi), rtol=1e-15)
    lim = Design(A=d.A, B=d.B, C=d.C, delta=d.delta, epsilon=d.epsilon, upsilon=d.upsilon, u_max=[1e-3, 1e-3])
    ol = control(lim, 100 * x)
    assert np.all(np.abs(ol.u) <= 1e-3) and np.any(np.abs(ol.u_eq + ol.u_sw) > 1e-3)


# ============================================================================================ simulation
def test_expm_matches_scipy():
    """The oracle's Taylor scaling-and-squaring exponential equals scipy.linalg.expm to rounding."""
    rng = np.random.default_rng(3)
    for scale in (1e-4, 1e-1, 1.0, 30.0):
        M = rng.standard_normal((7, 7)) * scale
        ref = sla.expm(M)
        assert np.abs(expm(M) - ref).max() <= 1e-12 * np.abs(ref).max()


def test_simulation_matches_solve_ivp():
    """Sampled loop with a matched perturbation held per sample: exact discretisation vs DOP853 at rtol 1e-12."""
    rng = np.random.default_rng(11)
    A, B = random_pair(rng, 4, 2)
    C = sliding_surface(A, B, [-1.0, -2.0])
    d = Design(A=A, B=B, C=C, delta=[0.2] * 4, epsilon=0.2, upsilon=[0.1, 0.1], phi_bl=[0.05, 0.05],
               fuzzy="tanh", u_Fm=[0.2, 0.2], sigma_phi=[0.5, 0.5])
    p = Perturbation(B @ (0.1 * rng.standard_normal((2, 4))), B @ np.diag([0.1, -0.1]), B @ np.array([0.05, -0.02]))
    T, N = 0.01, 50
    tr = simulate(d, np.ones(4), T, N, q=2, perturbation=lambda k, t: p)
    x = np.ones(4)
    for k in range(N):
        u = tr.u[k]
        x = solve_ivp(lambda t, y: (A + p.dA) @ y + (B + p.dB) @ u + p.w, (0.0, T), x, method="DOP853",
                      rtol=1e-12, atol=1e-14).y[:, -1]
    assert np.abs(x - tr.x[-1]).max() < 1e-10
    np.testing.assert_allclose(tr.dx[-1, -1], (A + p.dA) @ tr.x[-1] + (B + p.dB) @ tr.u[-1] + p.w, rtol=1e-12)


def test_matching_bounds_excavator():
    """(31): a_i within +-30 % of a_i_hat and b within +-30 % of b_hat give delta_i = 0.3 a_i_hat/b_hat, eps = 0.3;
    a perturbation of the first row is reported as unmatched."""
    d = excavator_design("none", 0.0)
    a = -d.A[2]
    b = d.B[2, 0]
    verts = []
    for f in np.array(np.meshgrid(*[[0.7, 1.3]] * 4)).reshape(4, -1).T:
        verts.append((np.vstack([d.A[:2], -(a * f[:3])]), np.array([[0.0], [0.0], [b * f[3]]])))
    mb = matching_bounds(d.A, d.B, verts)
    np.testing.assert_allclose(mb.delta, PAPER["design"]["delta"]["value"], rtol=1e-12)
    assert mb.epsilon == pytest.approx(0.3, rel=1e-12) and mb.unmatched_dA < 1e-9 and mb.unmatched_dB < 1e-9
    bad = d.A.copy()
    bad[0, 1] = 1.1
    assert matching_bounds(d.A, d.B, [(bad, d.B)]).unmatched_dA == pytest.approx(0.1, rel=1e-12)


# ============================================================================================ design files
def test_schema_is_the_issue_schema():
    """The tables and keys the oracle accepts are exactly issue 11's, with issue 19's optional names and units."""
    assert {k: (sorted(r), sorted(o)) for k, (r, o) in SCHEMA.items()} == {
        "design": (["description", "name", "source"], []),
        "plant": (["A", "B"], ["input_units", "inputs", "state_units", "states"]),
        "sliding": ([], ["C", "poles"]), "bounds": (["delta", "epsilon", "upsilon"], []),
        "switching": (["law", "phi_bl"], []),
        "fuzzy": (["law"], ["gamma_m", "sigma_ds", "sigma_phi", "sigma_s", "u_Fm"]), "limits": (["u_max"], [])}


@pytest.mark.parametrize("edit", ["unknown_key", "missing_key", "both_surfaces", "law_param"])
def test_schema_errors(edit: str):
    """Unknown or missing keys, both poles and C, a law without its parameters: DesignError naming the key."""
    doc = tomllib.loads((DESIGNS / "load_frequency.toml").read_text())
    if edit == "unknown_key":
        doc["bounds"]["delta_typo"] = 1.0
    elif edit == "missing_key":
        del doc["limits"]["u_max"]
    elif edit == "both_surfaces":
        doc["sliding"]["C"] = [[1.0, 1.0, 1.0, 1.0]]
    else:
        del doc["fuzzy"]["sigma_ds"]
    with pytest.raises(DesignError, match=r"delta_typo|u_max|exactly one|sigma_ds"):
        check_schema(doc, "load_frequency.toml")


def lfc_model(D=0.8, H=5.0, Tt=0.5, Tg=0.2, R=0.05):
    """Single-area LFC, states (d_omega, dP_m, dP_V, int d_omega); returns A, B and the load input column."""
    A = np.array([[-D / (2 * H), 1 / (2 * H), 0, 0], [0, -1 / Tt, 1 / Tt, 0], [-1 / (R * Tg), 0, -1 / Tg, 0],
                  [1, 0, 0, 0]])
    return A, np.array([[0.0], [0.0], [1 / Tg], [0.0]]), np.array([-1 / (2 * H), 0.0, 0.0, 0.0])


def two_mass_model(T1=0.203, T2=0.203, Tc=0.0026):
    """Per-unit two-mass drive, states (theta_2, omega_2, m_s, omega_1); returns A, B and the load-torque column."""
    A = np.array([[0, 1, 0, 0], [0, 0, 1 / T2, 0], [0, -1 / Tc, 0, 1 / Tc], [0, 0, -1 / T1, 0]])
    return A, np.array([[0.0], [0.0], [0.0], [1 / T1]]), np.array([0.0, -1 / T2, 0.0, 0.0])


def arm_model(kg=1.0, friction=(0.0, 0.0), gains=(1.0, 1.0)):
    """Two-link planar arm linearised at q* = (pi/3, -pi/6) (values of designs/two_input.toml)."""
    m1 = m2 = 1.0
    l1, lc1, lc2, I1, I2, g = 1.0, 0.5, 0.5, 1 / 12, 1 / 12, 9.81
    q1, q2 = math.pi / 3, -math.pi / 6
    d11 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * math.cos(q2)) + I1 + I2
    d12 = m2 * (lc2**2 + l1 * lc2 * math.cos(q2)) + I2
    d22 = m2 * lc2**2 + I2
    Mi = np.linalg.inv(np.array([[d11, d12], [d12, d22]]))
    a, b = -(m1 * lc1 + m2 * l1) * g * math.sin(q1), -m2 * lc2 * g * math.sin(q1 + q2)
    Gq = kg * np.array([[a + b, b], [b, b]])
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2:, :2] = -Mi @ Gq
    A[2:, 2:] = -Mi @ np.diag(friction)
    B = np.zeros((4, 2))
    B[2:, :] = Mi @ np.diag(gains)
    return A, B


def excavator_model(fa=(1.0, 1.0, 1.0), fb=1.0):
    """(29) with a_i = fa_i a_i_hat, b = fb b_hat."""
    nom = PAPER["nominal"]
    a = np.array([nom[k]["value"] for k in ("a1_hat", "a2_hat", "a3_hat")]) * np.array(fa)
    return (np.array([[0, 1, 0], [0, 0, 1], -a]), np.array([[0.0], [0.0], [nom["b_hat"]["value"] * fb]]))


def vertices(model, ranges: dict) -> list:
    """(A, B) of model(**p) at every corner of the parameter box."""
    keys = list(ranges)
    out = []
    for corner in np.array(np.meshgrid(*[ranges[k] for k in keys])).reshape(len(keys), -1).T:
        out.append(model(**dict(zip(keys, corner)))[:2])
    return out


DERIVATIONS = {  # design -> (nominal (A, B), vertices of the stated uncertainty)
    "load_frequency": (lfc_model()[:2], vertices(lfc_model, {"Tg": [0.16, 0.24], "R": [0.04, 0.06]})),
    "two_mass_drive": (two_mass_model()[:2], vertices(two_mass_model, {"T1": [0.8 * 0.203, 1.2 * 0.203]})),
    "two_input": (arm_model(), [arm_model(kg, (f1, f2), (k1, k2)) for kg in (0.7, 1.3) for f1 in (0.0, 0.5)
                                for f2 in (0.0, 0.5) for k1 in (0.8, 1.2) for k2 in (0.8, 1.2)]),
    "excavator": (excavator_model(), [excavator_model((f1, f2, f3), fb) for f1 in (0.7, 1.3) for f2 in (0.7, 1.3)
                                      for f3 in (0.7, 1.3) for fb in (0.7, 1.3)]),
}


@pytest.mark.parametrize("name", sorted(DERIVATIONS))
def test_design_file_matches_its_derivation(name: str):
    """The file follows the schema; A, B equal the cited model; delta, epsilon are (3) at the stated uncertainty
    (matched: no unmatched residual, E diagonal); the sliding eigenvalues are where requested."""
    path = DESIGNS / f"{name}.toml"
    doc = tomllib.loads(path.read_text())
    check_schema(doc, path.name)
    assert doc["design"]["name"] == name
    d = load_design(path)
    (A, B), verts = DERIVATIONS[name]
    np.testing.assert_allclose(d.A, A, rtol=1e-15, atol=0)
    np.testing.assert_allclose(d.B, B, rtol=1e-15, atol=0)
    mb = matching_bounds(A, B, verts)
    np.testing.assert_allclose(d.delta, mb.delta, rtol=1e-12, atol=1e-15)
    assert d.epsilon == pytest.approx(mb.epsilon, rel=1e-12)
    assert mb.unmatched_dA < 1e-9 * np.abs(A).max() and mb.unmatched_dB < 1e-9 and mb.offdiag_E < 1e-9
    poles = d.poles if d.poles is not None else expand_poles([-10.0, -10.0])
    eig, worst = pole_errors(d, poles)
    assert_synthesis(d.A, d.B, [complex(p).real if p.imag == 0 else [p.real, p.imag] for p in poles
                                if p.imag >= 0], d.C)
    print(f"\n{name}: C = {d.C.tolist()}\n  K_E = {d.K_E.tolist()}\n  eig(A - B K_E) = "
          f"{np.round(np.sort_complex(eig), 6).tolist()}, largest pole error {worst:.2e}")


def step_run(d: Design, T: float, duration: float, x0, x_ref, w_fn):
    """Nominal plant, constant reference x_ref (dx_ref = 0), disturbance w_fn(t) held per sample."""
    cache: dict = {}

    def pert(k: int, t: float) -> Perturbation:
        w = w_fn(t)
        key = tuple(w)
        if key not in cache:
            cache[key] = Perturbation(np.zeros((d.n, d.n)), np.zeros((d.n, d.m)), w)
        return cache[key]

    xr = np.asarray(x_ref, float)
    return simulate(d, np.asarray(x0, float), T, int(round(duration / T)), q=1, perturbation=pert,
                    reference=lambda t: (xr, np.zeros(d.n)))


def settle_time(t: np.ndarray, err: np.ndarray, tol: float) -> float:
    """First time after which |err| stays <= tol."""
    out = np.nonzero(np.abs(err) > tol)[0]
    return float(t[out[-1] + 1]) if out.size else 0.0


def test_load_frequency_scenario():
    """0.2 pu step load at t = 1 s (unmatched), T = 10 ms: the frequency returns to 0 (integral state), generation
    meets the load, and the state settles at the equilibrium the unmatched load forces (not x = 0)."""
    d = load_design(DESIGNS / "load_frequency.toml")
    F = lfc_model()[2]
    tr = step_run(d, 0.01, 30.0, np.zeros(4), np.zeros(4), lambda t: F * (0.2 if t >= 1.0 else 0.0))
    dw = tr.x[:, 0]
    peak = float(np.abs(dw).max())
    ts = settle_time(tr.t, dw, 0.02 * peak) - 1.0
    print(f"\nload_frequency: peak |d_omega| {peak:.5f} pu at {tr.t[np.argmax(np.abs(dw))]:.2f} s, 2% settling "
          f"{ts:.2f} s after the step, final x {tr.x[-1].tolist()}, max |u| {np.abs(tr.u).max():.4f}")
    # equilibrium under the load: d_omega = 0 (integral state), dP_m = dP_V = dP_L = u; the integral state settles
    # where u_sw + u_fuzzy balance the load inside the boundary layer (|phi| <= phi_bl), not at x4 = 0
    np.testing.assert_allclose(tr.x[-1, :3], [0.0, 0.2, 0.2], atol=1e-6)
    assert abs(tr.u[-1, 0] - 0.2) < 1e-6 and abs(tr.phi[-1, 0]) <= d.phi_bl[0] and ts < 10.0
    assert abs(d.C @ F * 0.2)[0] / d.CB[0, 0] <= d.upsilon[0], "upsilon covers the load's effect on s"


def test_two_mass_drive_scenario():
    """Position step 0.1 at t = 0, load torque 0.5 pu at t = 1 s (unmatched), T = 1 ms: the step settles, the load
    leaves the offset -P F^-1 W w predicted on the sliding surface."""
    d = load_design(DESIGNS / "two_mass_drive.toml")
    F = two_mass_model()[2]
    xr = np.array([0.1, 0.0, 0.0, 0.0])
    tr = step_run(d, 0.001, 3.0, np.zeros(4), xr, lambda t: F * (0.5 if t >= 1.0 else 0.0))
    e = tr.x[:, 0] - 0.1
    ts = settle_time(tr.t[:1001], e[:1001], 0.002)
    W, P, Q = surface_coordinates(d.B, d.C)
    offset = P @ np.linalg.solve(W @ d.A @ P, -W @ F * 0.5)
    print(f"\ntwo_mass_drive: 2% settling {ts:.3f} s, error at 1 s {e[1000]:.2e}, final position error {e[-1]:.5f} "
          f"(predicted unmatched offset {offset[0]:.5f}), max |u| {np.abs(tr.u).max():.3f} (u_max 3)")
    assert ts < 0.6 and abs(e[1000]) < 0.002
    assert abs(e[-1] - offset[0]) < 0.02 * abs(offset[0])


def test_two_input_scenario():
    """Joint steps (0.1, -0.1) rad at t = 0, matched torque step (0.5, -0.5) N m at t = 1.5 s, T = 2 ms: both
    joints settle; the boundary layer leaves a small offset under the constant disturbance."""
    d = load_design(DESIGNS / "two_input.toml")
    xr = np.array([0.1, -0.1, 0.0, 0.0])
    tr = step_run(d, 0.002, 3.0, np.zeros(4), xr, lambda t: d.B @ np.array([0.5, -0.5]) * (t >= 1.5))
    e = tr.x - xr
    ts = [settle_time(tr.t[:751], e[:751, j], 0.002) for j in range(2)]
    print(f"\ntwo_input: 2% settling {ts[0]:.3f} s, {ts[1]:.3f} s; error at 1.5 s {e[750, :2].tolist()}; final "
          f"error under the disturbance {e[-1, :2].tolist()}; max |u| {np.abs(tr.u).max(axis=0).tolist()}")
    assert max(ts) < 1.5 and np.abs(e[-1, :2]).max() < 0.005 and np.abs(tr.u).max() < 50.0


@pytest.mark.parametrize("fuzzy", ["tanh", "none"])
def test_excavator_scenario(fuzzy: str):
    """Section III-C step 0.144 -> 0.070 m on the linear model (29) with pure sgn at T = 10 us (at 1 ms pure sgn
    chatters at the sample rate and lags, as reference_data/README.md reports for the nonlinear plant).

    Derived bound: d = e - e_ideal, e_ideal = e0 (1 + 10 t) exp(-10 t), obeys d'' + 20 d' + 100 d = s with
    d(0) = d'(0) = 0, so |d(t)| <= b(t) = int_0^t (t - tau) exp(-10 (t - tau)) |s(tau)| dtau (the impulse response
    is positive); b is computed exactly as the same filter driven by max(|s|) over each sub-step's two ends.
    """
    d = load_design(DESIGNS / "excavator.toml")
    d.fuzzy = fuzzy
    xr = np.array([0.070, 0.0, 0.0])
    tr = simulate(d, np.array([0.144, 0.0, 0.0]), 1e-5, 30000, q=4, reference=lambda t: (xr, np.zeros(3)))
    e = tr.x[:, 0] - 0.070
    dev_t = np.abs(e - 0.074 * (1 + 10 * tr.t) * np.exp(-10 * tr.t))
    s_abs = np.abs((tr.x - xr) @ d.C[0])
    drive = np.maximum(s_abs[:-1], s_abs[1:])
    Phi, G, _ = discretise(np.array([[0.0, 1.0], [-100.0, -20.0]]), np.array([[0.0], [1.0]]), 1e-5 / 4)
    b, bound = np.zeros(2), np.zeros(len(tr.t))
    for i, m_i in enumerate(drive):
        b = Phi @ b + G[:, 0] * m_i
        bound[i + 1] = b[0]
    dev = dev_t.max()
    ratio = float(np.max(dev_t[1:] / bound[1:]))
    print(f"\nexcavator ({fuzzy}): |x - x_ideal| max {dev:.2e} m over 0.3 s (at most {ratio:.3f} of the bound), "
          f"e(0.3 s) {e[-1]:.4e} m, mean s over the last 0.05 s {tr.s[-5000:, 0].mean():.3f} m/s2, "
          f"max |u| {np.abs(tr.u).max():.3f} V")
    assert ratio <= 1.0
    assert np.abs(tr.u).max() < d.u_max[0]


# ============================================================================================ design scenarios
SCENARIO = """[scenario]
name = "toy"
title = "a toy scenario"
source = "this test"
design = "two_mass_drive"
duration = 0.1
plant_step = 0.01
controller_period = 0.01

[initial]
x0 = [0.0, 0.0, 0.0, 0.0]

[reference]
kind = "step"
value = [0.1, 0.0, 0.0, 0.0]
time = 0.05
"""


def write_scenario(tmp_path: Path, text: str) -> Path:
    """text as tmp/scenarios/toy.toml next to a copy of designs/two_mass_drive.toml in tmp/."""
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "two_mass_drive.toml").write_text((DESIGNS / "two_mass_drive.toml").read_text())
    path = tmp_path / "scenarios" / "toy.toml"
    path.write_text(text)
    return path


def test_scenario_reading(tmp_path: Path):
    """The grid, the step on from the first sample at or after its time, the plant scaled entry by entry, and the
    controller's start values applied to the design (fuzzy_mode to its law)."""
    text = SCENARIO + '\n[plant]\nA_scale = ' + str([[2.0] * 4] * 4) + '\n\n[controller]\n"phi_bl[1]" = 0.5\n' \
        'fuzzy_mode = 0\n'
    sc = load_design_scenario(write_scenario(tmp_path, text))
    assert (sc.steps, sc.ratio, sc.unique_surface) == (10, 1, True)
    np.testing.assert_array_equal(sc.times, np.arange(11) * 0.01)
    assert sc.x_ref[:, 0].tolist() == [0.0] * 5 + [0.1] * 6 and not sc.w.any() and not sc.dx_ref.any()
    np.testing.assert_array_equal(sc.A, 2.0 * sc.design.A)
    law = sc.law()
    assert law.phi_bl.tolist() == [0.5] and law.fuzzy == "none" and sc.design.fuzzy != "none"
    assert sc.law(fuzzy_mode=3).fuzzy == "gamma"


@pytest.mark.parametrize("edit, message", [
    (lambda s: s + "\n[extra]\nk = 1\n", "toy.toml: unknown table [extra]"),
    (lambda s: s.replace("[initial]\nx0 = [0.0, 0.0, 0.0, 0.0]\n", ""), "toy.toml: missing table [initial]"),
    (lambda s: s.replace('name = "toy"', 'name = "toy"\ncolour = 1'), "[scenario] unknown key 'colour'"),
    (lambda s: s.replace("x0 = [0.0, 0.0, 0.0, 0.0]", "x0 = [0.0, 0.0]"), "[initial] x0: expected 4 finite"),
    (lambda s: s.replace('kind = "step"', 'kind = "ramp"'), "[reference] kind 'ramp' is not one of"),
    (lambda s: s.replace("value = [0.1, 0.0, 0.0, 0.0]\n", ""), "[reference] kind 'step' needs key 'value'"),
    (lambda s: s.replace("time = 0.05", "time = -1.0"), "[reference] time must be a finite number >= 0"),
    (lambda s: s.replace("duration = 0.1", "duration = 0.105"), "duration / plant_step: 10.5"),
    (lambda s: s.replace("duration = 0.1", 'duration = "long"'), "[scenario] duration must be a finite number > 0"),
    (lambda s: s.replace('design = "two_mass_drive"', 'design = "nope"'), "no file nope.toml"),
    (lambda s: s + "\n[plant]\nA = [[0.0]]\nA_scale = [[1.0]]\n", "[plant] give A or A_scale, not both"),
    (lambda s: s + "\n[plant]\nB = [[1.0, 2.0]]\n", "[plant] B: expected shape (4, 1)"),
    (lambda s: s + '\n[controller]\n"C[1,1]" = 1.0\n', "[controller] 'C[1,1]': not a start value the oracle"),
    (lambda s: s + '\n[controller]\n"phi_bl[2]" = 1.0\n', "[controller] 'phi_bl[2]': index out of 1..1"),
    (lambda s: s + "\n[controller]\nfuzzy_mode = 4\n", "[controller] 'fuzzy_mode': not a start value"),
])
def test_scenario_errors(tmp_path: Path, edit, message: str):
    """A bad scenario file is one DesignError naming the file's table and key."""
    with pytest.raises(DesignError, match=re.escape(message)):
        load_design_scenario(write_scenario(tmp_path, edit(SCENARIO)))
