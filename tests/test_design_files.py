"""Design files (designs/*.toml): loading, synthesis of C and K_E, the matching check, and every bad input.

A bad design file gives one line on stderr naming the file and the key, exit code 2, and nothing written, both from
`python build_fmu.py --design FILE` and from `python -m harness design FILE`.
"""
from __future__ import annotations

import itertools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.design import load_design
from harness.design.summary import pole_errors, summary
from harness.design.synthesis import controllable, design_switching_matrix
from harness.design.uncertainty import UncertainModel
from harness.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
DESIGN_FILES = sorted((ROOT / "designs").glob("*.toml"))
EXCAVATOR = ROOT / "designs" / "excavator.toml"

BASE = """
[design]
name = "toy"
description = "a toy"
source = "made up for the test"
[plant]
A = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]]
B = [[0.0], [0.0], [1.0]]
[sliding]
poles = [-2.0, -3.0]
[bounds]
delta = [0.1, 0.1, 0.1]
epsilon = 0.2
upsilon = [0.5]
[switching]
law = "robust"
phi_bl = [0.0]
[fuzzy]
law = "tanh"
u_Fm = [1.0]
sigma_phi = [2.0]
[limits]
u_max = [10.0]
"""


EPS = float(np.finfo(float).eps)
#: The stated factor of the pole checks over the rounding-level bound eps * s^j (assert_poles_placed). Measured worst
#: ratios |c_j| / (eps s^j): 0.41 on the shipped designs (two_mass_drive's triple pole; 0.23 for a simple pole, in
#: two_input), 9.4 on the random systems of test_pole_placement (the pole -5 of [[-2, 1], -5], m = 2): 100 is ten
#: times the worst. A misplaced pole misses by far more: a relative error of 1e-9 in one entry of K_E already fails.
POLE_FACTOR = 100.0


def assert_poles_placed(A: np.ndarray, B: np.ndarray, K_E: np.ndarray, wanted: np.ndarray, m: int) -> float:
    """The eigenvalues of A - B K_E, by numpy alone (not the harness's pole_errors), are m zeros and the wanted
    poles, each to what rounding allows; returns the worst ratio |c_j| / (eps s^j) (the measured conditioning).

    s = ||A|| + ||B|| ||K_E|| (2-norms) is the scale of the rounding in forming A - B K_E and in eigvals (the
    backward error is about eps s). A simple pole, and the m zeros (a semisimple eigenvalue: C (A - B K_E) = 0 gives
    A - B K_E an m-dimensional null space), then move by about eps s. A repeated pole is ill-conditioned: a k-fold
    pole is a k x k Jordan block (the sliding dynamics of m = 1 is nonderogatory), and a perturbation eps s splits it
    into k eigenvalues about (eps s^k)^(1/k) = eps^(1/k) s away (6e-6 s for k = 3), so the eigenvalues themselves
    cannot be held tightly. What stays well-conditioned is the polynomial of the cluster: with d_i the deviations of
    the k eigenvalues nearest the pole, prod (z - d_i) = z^k + c_1 z^(k-1) + ... + c_k has c_j = O(eps s^j) (c_1 is
    k times the cluster's mean deviation, c_k the product). So each pole of multiplicity k is checked by
    |c_j| <= POLE_FACTOR eps s^j, j = 1..k; for k = 1 this is |lambda - wanted| <= POLE_FACTOR eps s."""
    M = A - B @ K_E
    s = float(np.linalg.norm(A, 2) + np.linalg.norm(B, 2) * np.linalg.norm(K_E, 2))
    eig = np.linalg.eigvals(M)
    eig = eig[np.argsort(np.abs(eig))]
    zeros, got = eig[:m], eig[m:]
    assert len(got) == len(wanted), (eig, wanted)
    worst = float(np.abs(zeros).max() / (EPS * s))
    assert worst <= POLE_FACTOR, f"the m = {m} eigenvalues at the origin are {zeros} (scale s = {s:.3g})"
    # each wanted pole to one eigenvalue: the assignment with the smallest largest distance
    order = min(itertools.permutations(range(len(got))),
                key=lambda perm: max(abs(got[j] - w) for w, j in zip(wanted, perm)))
    matched = got[list(order)]
    for pole in dict.fromkeys(wanted.tolist()):  # each distinct pole once, in order
        cluster = matched[wanted == pole] - pole
        coefficients = np.poly(cluster)[1:]
        for j, c in enumerate(coefficients, start=1):
            ratio = float(abs(c) / (EPS * s ** j))
            worst = max(worst, ratio)
            assert ratio <= POLE_FACTOR, (
                f"pole {pole} (multiplicity {len(cluster)}): eigenvalues {cluster + pole}, |c_{j}| = {abs(c):.3g} > "
                f"{POLE_FACTOR:g} eps s^{j} = {POLE_FACTOR * EPS * s ** j:.3g} (s = {s:.3g})")
    return worst


def write(tmp_path: Path, text: str, name: str = "toy.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("path", DESIGN_FILES, ids=lambda p: p.stem)
def test_shipped_designs_synthesise(path: Path) -> None:
    design = load_design(path)
    closed = design.A - design.B @ design.K_E
    scale = np.abs(design.C).max() * np.abs(closed).max()
    assert np.abs(design.C @ closed).max() <= 1e-9 * scale      # (10): C (A - B K_E) = 0
    np.testing.assert_allclose(design.K_E, np.linalg.solve(design.CB, design.C @ design.A))  # (9)
    eig = design.closed_loop_eigenvalues()
    assert np.sum(np.abs(eig) < 1e-6 * max(1.0, np.abs(eig).max())) >= design.m       # m at the origin (Remark 2)
    assert np.all(design.sliding_poles().real < 0)
    if design.requested_poles is not None:  # the excavator gives C: test_excavator_design_is_the_paper_surface
        worst = assert_poles_placed(design.A, design.B, design.K_E, np.asarray(design.requested_poles, complex),
                                    design.m)
        print(f"{path.stem}: worst |c_j| / (eps s^j) = {worst:.3g} (bound {POLE_FACTOR:g})")
        # the harness's report (`design` command) names eigenvalues of A - B K_E and their true distances
        eig = np.linalg.eigvals(design.A - design.B @ design.K_E)
        for requested, achieved, error in pole_errors(design):
            assert np.min(np.abs(eig - achieved)) <= 1e-12 * np.abs(eig).max(), (achieved, eig)
            assert error == abs(requested - achieved)


@pytest.mark.parametrize("poles, m", [([-1.0, -2.0], 1), ([[-1.0, 2.0]], 1), ([-3.0, -3.0], 1),
                                      ([-1.0, -2.0, -3.0], 2), ([[-2.0, 1.0], -5.0], 2), ([-4.0, -4.0], 3),
                                      ([-1.0, -1.0, -1.0], 2)])
def test_pole_placement(poles: list, m: int) -> None:
    rng = np.random.default_rng(len(poles) * 10 + m)
    count = sum(2 if isinstance(p, list) else 1 for p in poles)
    n = count + m
    A, B = rng.normal(size=(n, n)), rng.normal(size=(n, m))
    assert controllable(A, B)[0]
    wanted = np.array([c for p in poles for c in ([complex(p[0], p[1]), complex(p[0], -p[1])]
                                                  if isinstance(p, list) else [complex(p)])])
    C = design_switching_matrix(A, B, wanted)
    K_E = np.linalg.solve(C @ B, C @ A)
    worst = assert_poles_placed(A, B, K_E, wanted, m)  # a repeated pole through its cluster's polynomial
    print(f"poles {poles}, m = {m}: worst |c_j| / (eps s^j) = {worst:.3g} (bound {POLE_FACTOR:g})")
    if m == 1:
        assert C[0, -1] == 1.0                                  # Remark 3
    else:
        np.testing.assert_allclose(C @ B, np.eye(m), atol=1e-12)  # our normalisation for m > 1


def test_excavator_design_is_the_paper_surface() -> None:
    design = load_design(EXCAVATOR)
    np.testing.assert_array_equal(design.C, [[100.0, 20.0, 1.0]])
    poles = design.sliding_poles()
    assert np.all(np.abs(poles + 10.0) < 1e-5)                  # lambda^2 + c2 lambda + c1 = (lambda + 10)^2 (32)
    # the same by numpy alone, the double pole -10 through its cluster's polynomial (measured ratio 5.6e-4)
    assert_poles_placed(design.A, design.B, design.K_E, np.array([-10.0, -10.0], complex), design.m)
    b_hat = design.B[2, 0]
    a = -design.A[2]
    np.testing.assert_allclose(design.K_E[0], [-a[0] / b_hat, (100 - a[1]) / b_hat, (20 - a[2]) / b_hat],
                               rtol=1e-14)                      # (33)


def test_uncertainty_derives_the_paper_bounds() -> None:
    """With a_i and b themselves uncertain by +-30 % ((31)), the check gives delta_i = 0.3 a_i / b_hat and
    epsilon = 0.3, which are the paper's Section III-C values."""
    design = load_design(EXCAVATOR)
    a1, a2, a3 = (float(v) for v in -design.A[2])
    b = float(design.B[2, 0])
    from harness.design.schema import Uncertainty

    table = Uncertainty(parameters={"k1": [0.7, 1.3], "k2": [0.7, 1.3], "k3": [0.7, 1.3], "kb": [0.7, 1.3]},
                        nominal={"k1": 1.0, "k2": 1.0, "k3": 1.0, "kb": 1.0},
                        A=[["0", "1", "0"], ["0", "0", "1"], [f"-{a1!r}*k1", f"-{a2!r}*k2", f"-{a3!r}*k3"]],
                        B=[["0"], ["0"], [f"{b!r}*kb"]])
    report = UncertainModel(table, "test", 3, 1).check()
    np.testing.assert_allclose(report.delta, 0.3 * np.array([a1, a2, a3]) / b, rtol=1e-9)
    assert report.epsilon == pytest.approx(0.3, rel=1e-9)
    assert report.unmatched_A < 1e-12 and report.unmatched_B < 1e-12


def test_unmatched_uncertainty_is_named(tmp_path: Path) -> None:
    text = BASE + """
[uncertainty]
parameters = { k = [0.5, 1.5] }
nominal = { k = 1.0 }
A = [["0", "k", "0"], ["0", "0", "1"], ["-1", "-2", "-3"]]
B = [["0"], ["0"], ["1"]]
"""
    out = summary(load_design(write(tmp_path, text)))
    assert "unmatched: Delta A is not in the range of B" in out and "A[1,2]" in out


def test_excavator_physical_box_is_reported_with_numbers() -> None:
    out = summary(load_design(EXCAVATOR))
    assert "NOT consistent" in out and "epsilon 0.3 <" in out
    assert "(3a) holds" in out and "(3b) holds" in out


BAD = [
    ("[plant]\nA = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]]", "[plant]\nAA = [[0.0]]\nA = [[0.0]]",
     "[plant] unknown key 'AA'"),
    ("[bounds]", "[bound]", "unknown key 'bound' (did you mean 'bounds'?)"),
    ("B = [[0.0], [0.0], [1.0]]", "B = [[0.0], [0.0]]", "[plant] B: is 2 x 1, must be 3 x 1"),
    ("B = [[0.0], [0.0], [1.0]]", "B = [[0.0], [0.0], [0.0]]", "[plant] B: rank(B) = 0"),
    ("A = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]]", "A = [[-1.0, 0.0, 0.0], [0.0, -2.0, 0.0], [0.0, 0.0, -3.0]]",
     "not controllable"),
    ("poles = [-2.0, -3.0]", "poles = [-2.0, 3.0]", "not in the open left half plane"),
    ("poles = [-2.0, -3.0]", "poles = [-2.0]", "gives 1 eigenvalues"),
    ("poles = [-2.0, -3.0]", "C = [[0.0, 1.0, 0.0]]", "C B is singular or ill-conditioned"),
    ("poles = [-2.0, -3.0]", "poles = [-2.0, -3.0]\nC = [[1.0, 1.0, 1.0]]", "give exactly one of 'poles', 'C' and method = 'lq'"),
    ("epsilon = 0.2", "epsilon = 1.0", "[bounds] epsilon: = 1.0: must satisfy 0 <= epsilon < 1"),
    ("delta = [0.1, 0.1, 0.1]", "delta = [0.1, 0.1]", "[bounds] delta: has 2 entries, must have 3"),
    ("delta = [0.1, 0.1, 0.1]", "delta = [0.1, nan, 0.1]", "[bounds] delta: entries must be finite"),
    ("A = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]]", "A = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, inf, -3.0]]",
     "[plant] A: entries must be finite"),
    ("u_Fm = [1.0]\n", "", "[fuzzy] u_Fm: missing: law 'tanh' uses u_Fm, sigma_phi"),
    ('law = "tanh"', 'law = "fuzzy"', "[fuzzy] key 'law'"),
    ("sigma_phi = [2.0]", "sigma_phi = [0.0]", "[fuzzy] sigma_phi: entries must be > 0"),
    ('name = "toy"', 'name = "9toy"', "[design] key 'name'"),
    ("u_max = [10.0]", "u_max = [-1.0]", "[limits] u_max: entries must be > 0"),
    ('source = "made up for the test"\n', "", "[design] missing key 'source'"),
    ("[limits]", "[limits]\nu_min = [1.0]", "[limits] unknown key 'u_min'"),
    ("[limits]", "[operating_point]\nx = [1.0, 0.0]\n[limits]", "[operating_point] x: has 2 entries, must have 3"),
    ("[limits]", "[operating_point]\nu = [10.0]\n[limits]", "[operating_point] u: u[1] = 10 is not inside +-u_max"),
    # the LQ sliding matrix and the reaching laws (more in NEW_KEYS_BAD, checked without a build each)
    ("poles = [-2.0, -3.0]", 'method = "lq"\nQ = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]',
     "[sliding] Q: must be positive definite"),
    ('law = "robust"', 'law = "power_rate"\nk = [1.0]\nalpha = [1.5]', "[switching] alpha: entries must satisfy 0 < alpha_j < 1"),
]

#: Bad values of the keys of [sliding] method = "lq" and of the reaching laws: (old, new, message), in BASE.
NEW_KEYS_BAD = [
    ("poles = [-2.0, -3.0]", 'method = "lq"\nQ = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]', "[sliding] Q: is 2 x 3, must be 3 x 3"),
    ("poles = [-2.0, -3.0]", 'method = "lq"\nQ = [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]',
     "[sliding] Q: must be symmetric"),
    ("poles = [-2.0, -3.0]", 'method = "lq"', "[sliding] Q: missing: method 'lq' needs"),
    ("poles = [-2.0, -3.0]", 'poles = [-2.0, -3.0]\nQ = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]',
     "[sliding] Q: is the weight of method = 'lq'"),
    ("poles = [-2.0, -3.0]", 'poles = [-2.0, -3.0]\nmethod = "lq"\nQ = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]',
     "give exactly one of 'poles', 'C' and method = 'lq'"),
    ("poles = [-2.0, -3.0]", 'method = "pole"', "[sliding] key 'method'"),
    ('law = "robust"', 'law = "sliding"', "[switching] key 'law'"),
    ('law = "robust"', 'law = "constant_rate"', "[switching] eta: missing: law 'constant_rate' uses eta"),
    ('law = "robust"', 'law = "constant_rate"\neta = [-1.0]', "[switching] eta: entries must be >= 0"),
    ('law = "robust"', 'law = "constant_rate"\neta = [1.0, 2.0]', "[switching] eta: has 2 entries, must have 1"),
    ('law = "robust"', 'law = "exponential_rate"\neta = [1.0]', "[switching] k: missing: law 'exponential_rate'"),
    ('law = "robust"', 'law = "power_rate"\nk = [1.0]\nalpha = [0.0]', "[switching] alpha: entries must satisfy"),
    ('law = "robust"', 'law = "super_twisting"\nk1 = [1.0]', "[switching] k2: missing: law 'super_twisting' needs"),
    ('law = "robust"', 'law = "super_twisting"\nk1 = [1.0]\nk2 = [1.0]\nL = [1.0]', "[switching] L: give k1 and k2"),
    ('law = "robust"', 'law = "super_twisting"\nL = [0.0]', "[switching] L: entries must be > 0"),
    ('law = "robust"', 'law = "super_twisting"\nk1 = [1.0]\nk2 = [-1.0]', "[switching] k2: entries must be >= 0"),
    ('law = "robust"', 'law = "discrete"\nq = [10.0]\neps = [1.0]', "[switching] T_s: missing: law 'discrete'"),
    ('law = "robust"', 'law = "discrete"\nq = [200.0]\neps = [1.0]\nT_s = 0.01',
     "[switching] q: q_j T_s = [2.0]: the discrete law needs 0 < q_j T_s < 1"),
    ('law = "robust"', 'law = "discrete"\nq = [0.0]\neps = [1.0]\nT_s = 0.01', "the discrete law needs 0 < q_j T_s < 1"),
    ('law = "robust"', 'law = "discrete"\nq = [10.0]\neps = [0.0]\nT_s = 0.01', "[switching] eps: entries must be > 0"),
    ('law = "robust"', 'law = "discrete"\nq = [10.0]\neps = [1.0]\nT_s = -0.01', "[switching] T_s: = -0.01: must be"),
    ("[limits]", '[tracking]\nmode = "output"\n[limits]', "[tracking] C_y: missing: mode 'output' needs"),
    ("[limits]", '[tracking]\nmode = "output"\nC_y = [[1.0, 0.0]]\n[limits]', "[tracking] C_y: must be an m x n = 1 x 3"),
    ("[limits]", '[tracking]\nmode = "output"\nC_y = [[0.0, 1.0, 0.0]]\n[limits]', "[tracking] C_y: [A B; C_y 0] is singular"),
    ("[limits]", '[tracking]\nmode = "model"\nC_y = [[1.0, 0.0, 0.0]]\n[limits]', "[tracking] model_poles: missing: mode 'model'"),
    ("[limits]", '[tracking]\nmode = "model"\nC_y = [[1.0, 0.0, 0.0]]\nmodel_poles = [-1.0, -2.0]\n[limits]',
     "[tracking] model_poles: gives 2 eigenvalues (a pair counts two), n = 3"),
    ("[limits]", '[tracking]\nmode = "model"\nC_y = [[1.0, 0.0, 0.0]]\nmodel_poles = [-1.0, [0.5, 1.0]]\n[limits]',
     "[tracking] model_poles: every pole must be in the open left half plane"),
    ("[limits]", '[tracking]\nmode = "model"\nC_y = [[0.0, 1.0, 0.0]]\nmodel_poles = [-1.0, -2.0, -3.0]\n[limits]',
     "[tracking] C_y: the reference model's DC gain C_y (-A_m)^-1 B is singular"),
    ("[limits]", '[tracking]\nmode = "modal"\n[limits]', "[tracking] key 'mode'"),
]


@pytest.mark.parametrize("old, new, message", NEW_KEYS_BAD, ids=[b[2][:40] for b in NEW_KEYS_BAD])
def test_bad_new_key_is_one_line(tmp_path: Path, old: str, new: str, message: str) -> None:
    """Each bad value of a key of method 'lq' or of the reaching laws: one InputError naming the file and the key
    (the one-line exit-2 path of the build and the design command is the one BAD exercises)."""
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(InputError) as caught:
        load_design(path)
    assert message in str(caught.value) and str(path) in str(caught.value), str(caught.value)
    assert "\n" not in str(caught.value)


def test_discrete_law_needs_an_invertible_c_gamma(tmp_path: Path) -> None:
    """C Gamma not finite (an unstable plant over T_s = 1000 s overflows e^(A T_s)): one InputError naming T_s."""
    text = BASE.replace("[-1.0, -2.0, -3.0]", "[1.0, 2.0, 3.0]").replace(
        'law = "robust"', 'law = "discrete"\nq = [1e-4]\neps = [1.0]\nT_s = 1e3')
    path = write(tmp_path, text)
    with pytest.raises(InputError, match=r"\[switching\] T_s: C Gamma is singular or ill-conditioned"):
        load_design(path)


@pytest.mark.parametrize("old, new, message", BAD, ids=[b[2][:40] for b in BAD])
def test_bad_design_file_is_one_line_exit_2(tmp_path: Path, old: str, new: str, message: str) -> None:
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(InputError) as caught:
        load_design(path)
    assert message in str(caught.value) and str(path) in str(caught.value), str(caught.value)
    dist = tmp_path / "dist"
    result = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--design", str(path), "--dist", str(dist),
                             "--build-dir", str(tmp_path / "build")], capture_output=True, text=True)
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and message in result.stderr, result.stderr
    assert not dist.exists() or not any(dist.iterdir())


def test_design_command(tmp_path: Path) -> None:
    result = subprocess.run([sys.executable, "-m", "harness", "design", str(write(tmp_path, BASE)), "--at", "1,0,0"],
                            capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert "n = 3 states, m = 1 inputs" in result.stdout
    assert "requested -2" in result.stdout and "requested -3" in result.stdout
    # (14) at e = (1, 0, 0): (upsilon + (delta_1 + eps |K_E,11|) * 1) / (1 - eps)
    design = load_design(tmp_path / "toy.toml")
    gain = float((0.5 + 0.1 + 0.2 * abs(design.K_E[0, 0])) / 0.8)
    assert f"{gain!r}" in result.stdout
    bad = subprocess.run([sys.executable, "-m", "harness", "design", str(tmp_path / "toy.toml"), "--at", "1,0"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_design_builds_both_fmus(tmp_path: Path) -> None:
    path = write(tmp_path, BASE)
    dist = tmp_path / "dist"
    result = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--design", str(path), "--dist", str(dist),
                             "--build-dir", str(tmp_path / "build")], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in dist.iterdir()) == ["fmi3", "toy.fmu", "toy_plant.fmu"]
    assert sorted(p.name for p in (dist / "fmi3").iterdir()) == ["toy.fmu", "toy_plant.fmu"]  # the FMI 3.0 twins
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    for fmu in [*dist.glob("*.fmu"), *(dist / "fmi3").glob("*.fmu")]:
        assert validate_fmu(str(fmu)) == [], fmu
    md = read_model_description(str(dist / "toy.fmu"))
    names = {v.name: v for v in md.modelVariables}
    assert {"x[1]", "x[3]", "x_ref[2]", "dx_ref[3]", "u[1]", "phi[1]", "K_E[1,3]", "A[3,3]", "B[3,1]",
            "C[1,2]", "sigma_ds[1]", "fuzzy_mode", "switching_mode"} <= set(names)
    assert names["K_E[1,1]"].causality == "calculatedParameter"
    assert float(names["C[1,3]"].start) == 1.0 and float(names["A[3,2]"].start) == -2.0
    assert md.variableNamingConvention == "structured"



def test_accept_a_design_fmu_against_its_design_file(tmp_path: Path) -> None:
    """`accept --design FILE`: our two_input FMUs pass the contract, the law and the closed loop against the oracle;
    an FMU rebuilt from a design with one entry of B changed by 1e-6 fails the law check with its numbers."""
    ok = subprocess.run([sys.executable, "-m", "harness", "accept", "--controller", str(ROOT / "dist" / "two_input.fmu"),
                         "--design", str(ROOT / "designs" / "two_input.toml"), "--junit", str(tmp_path / "j.xml")],
                        capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert ok.stdout.count("PASS") == 3 and (tmp_path / "j.xml").is_file()
    text = (ROOT / "designs" / "two_input.toml").read_text(encoding="utf-8")
    import tomllib

    b = tomllib.loads(text)["plant"]["B"]
    changed = [row[:] for row in b]
    changed[1][0] += 1e-6
    bad = tmp_path / "two_input.toml"
    bad.write_text(text.replace(f"B = {b}", f"B = {changed}") if f"B = {b}" in text else text, encoding="utf-8")
    assert bad.read_text() != text, "the B line of two_input.toml was not found"
    dist = tmp_path / "dist"
    # linux64 only (no cross compiler named): accept runs the FMUs here, their win64 DLLs would not be used
    subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--design", str(bad), "--dist", str(dist),
                    "--build-dir", str(tmp_path / "build")], check=True, capture_output=True,
                   env=dict(os.environ, MINGW_CC="/nonexistent/x86_64-w64-mingw32-gcc"))
    fail = subprocess.run([sys.executable, "-m", "harness", "accept", "--controller", str(dist / "two_input.fmu"),
                           "--plant", str(dist / "two_input_plant.fmu"),
                           "--design", str(ROOT / "designs" / "two_input.toml")], capture_output=True, text=True,
                          cwd=ROOT)
    assert fail.returncode == 1, fail.stdout + fail.stderr
    assert "FAIL" in fail.stdout and "law vs oracle (design two_input)" in fail.stdout


@pytest.mark.parametrize("name", ["excavator", "load_frequency", "two_mass_drive", "two_input"])
def test_every_example_design_fmu_passes_its_acceptance(name: str) -> None:
    """Each example's FMUs pass the contract, the law (every output in its own unit: the excavator's s and phi are
    hundreds and millions where u is a fraction of a volt) and the closed loop against the oracle."""
    from harness.design.accept import run_design_acceptance

    results = run_design_acceptance(ROOT / "dist" / f"{name}.fmu", ROOT / "dist" / f"{name}_plant.fmu",
                                    ROOT / "designs" / f"{name}.toml")
    assert len(results) == 3 and all(r.passed for r in results), [(r.name, r.summary) for r in results]


LQ_CASES = [(3, 1, 11), (4, 2, 12), (5, 2, 13), (6, 3, 14)]


@pytest.mark.parametrize("n, m, seed", LQ_CASES)
def test_lq_sliding_motion_is_the_reduced_lq_loop(n: int, m: int, seed: int) -> None:
    """[sliding] method = "lq": on s = 0 the motion z1' = (A11 - A12 K_C) z1 (K_C read back from C in the regular
    form) has the cost int x^T Q x dt = z1(0)^T W z1(0), W from a Lyapunov equation; W equals the Riccati solution
    P of the reduced LQ problem with the cross term (the sliding motion is the LQ closed loop, and no other gain of
    the surface does better: a perturbed K_C costs more); the oracle's Hamiltonian solution gives the same C; Q
    scaled by 7 gives the same C; the normalisation is that of poles (c_n = 1, or CB = I)."""
    from scipy.linalg import solve_continuous_lyapunov

    from harness.design.synthesis import design_lq_switching_matrix, lq_reduced_problem
    from reference_data import design_oracle as oracle

    rng = np.random.default_rng(seed)
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, m))
    R = rng.standard_normal((n, n))
    Q = R @ R.T + 0.1 * np.eye(n)  # full: Q12 != 0 in the regular form
    C, P = design_lq_switching_matrix(A, B, Q)
    T, A11, A12, Q11, Q12, Q22 = lq_reduced_problem(A, B, Q)
    assert np.abs(Q12).max() > 1e-3  # the cross term is there
    k = n - m
    CT = C @ T.T                                    # s = C T^T z = C1 z1 + C2 z2
    K_C = np.linalg.solve(CT[:, k:], CT[:, :k])     # s = 0: z2 = -K_C z1

    def cost(K: np.ndarray) -> np.ndarray:
        closed = A11 - A12 @ K
        weight = np.vstack([np.eye(k), -K]).T @ (T @ Q @ T.T) @ np.vstack([np.eye(k), -K])
        return solve_continuous_lyapunov(closed.T, -weight)

    np.testing.assert_allclose(cost(K_C), P, rtol=1e-8, atol=1e-10 * np.abs(P).max())
    for _ in range(3):
        worse = cost(K_C + 1e-3 * rng.standard_normal(K_C.shape))
        assert np.linalg.eigvalsh(worse - P).min() > -1e-10 * np.abs(P).max() and np.trace(worse) > np.trace(P)
    np.testing.assert_allclose(C, oracle.lq_surface(A, B, Q), rtol=1e-8, atol=1e-10 * np.abs(C).max())
    np.testing.assert_allclose(design_lq_switching_matrix(A, B, 7.0 * Q)[0], C, rtol=1e-9,
                               atol=1e-11 * np.abs(C).max())
    if m == 1:
        assert C[0, -1] == 1.0
    else:
        np.testing.assert_allclose(C @ B, np.eye(m), atol=1e-12)
    eig = np.linalg.eigvals(A - B @ np.linalg.solve(C @ B, C @ A))
    sliding = np.sort_complex(eig[np.argsort(np.abs(eig))[m:]])
    np.testing.assert_allclose(sliding, np.sort_complex(np.linalg.eigvals(A11 - A12 @ K_C)), rtol=1e-7, atol=1e-9)
    assert np.all(sliding.real < 0)


def test_design_command_prints_the_lq_sliding_eigenvalues_and_the_band(tmp_path: Path) -> None:
    """`design` on an LQ design with the discrete law: how C was made, the sliding eigenvalues (for the triple
    integrator chain with Q = I the reduced problem is x1'' = u: K = [1, sqrt 3], -sqrt3/2 +- i/2)
    and the quasi-sliding band eps T_s / (1 - q T_s)."""
    text = BASE.replace("poles = [-2.0, -3.0]", 'method = "lq"\nQ = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]')
    text = text.replace("[-1.0, -2.0, -3.0]", "[0.0, 0.0, 0.0]").replace(
        'law = "robust"', 'law = "discrete"\nq = [50.0]\neps = [2.0]\nT_s = 0.01')
    result = subprocess.run([sys.executable, "-m", "harness", "design", str(write(tmp_path, text))],
                            capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert "quadratic minimization" in result.stdout
    design = load_design(tmp_path / "toy.toml")
    np.testing.assert_allclose(design.C, [[1.0, np.sqrt(3.0), 1.0]], rtol=1e-12)
    for pole in design.sliding_poles():
        assert f"sliding: {pole:.10g}" in result.stdout
    np.testing.assert_allclose(np.sort_complex(design.sliding_poles()), [complex(-np.sqrt(3) / 2, -0.5),
                                                                         complex(-np.sqrt(3) / 2, 0.5)], rtol=1e-12)
    assert f"quasi-sliding band eps_j T_s / (1 - q_j T_s) = {[2.0 * 0.01 / (1 - 0.5)]}" in result.stdout
