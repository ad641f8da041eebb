"""The sampling rule of any design (harness/design/sampling.py, docs/sampling-rule.md Part II) and the
`design FILE --period T` options: the slopes as the controller FMU computes them, the verdicts, the bound at the
vertices, the suggestion, the reaching time, the JSON, and every bad option (one line, exit 2, nothing written)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.cli.main import main
from harness.design import load_design, sampling
from harness.study import rule

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "designs"

TOY = """
[design]
name = "toy"
description = "a toy"
source = "made up for the test"
[plant]
A = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]]
B = [[0.0], [0.0], [2.0]]
[sliding]
poles = [-2.0, -3.0]
[bounds]
delta = [0.1, 0.1, 0.1]
epsilon = 0.2
upsilon = [0.4]
[switching]
law = "{law}"
phi_bl = [{phi_bl}]
[fuzzy]
{fuzzy}
[limits]
u_max = [10.0]
"""
#: An input-gain box for TOY: B(p) = B (1 + e), e in [-0.3, 0.5] (b from 1.4 to 3), and a matched Delta A.
BOX = """
[uncertainty]
parameters = { e = [-0.3, 0.5], a = [-1.0, 1.0] }
nominal = { e = 0.0, a = 0.0 }
A = [["0", "1", "0"], ["0", "0", "1"], ["-1 + 0.2*a", "-2", "-3"]]
B = [["0"], ["0"], ["2*(1 + e)"]]
"""


def toy(tmp_path: Path, phi_bl: float = 0.1, law: str = "robust", fuzzy: str = 'law = "none"', box: bool = False,
        upsilon: float = 0.4, name: str = "toy.toml") -> Path:
    text = TOY.format(phi_bl=phi_bl, law=law, fuzzy=fuzzy).replace("upsilon = [0.4]", f"upsilon = [{upsilon}]")
    path = tmp_path / name
    path.write_text(text + (BOX if box else ""), encoding="utf-8")
    return path


# ------------------------------------------------------------------------------------------------ the slopes
def test_excavator_slopes_and_bound_are_part_one_rule() -> None:
    """m = 1, CB = b_hat: k_eff and (P2) on the nominal plant equal Part I's k_eff (harness.study.rule, phi_bl on s)
    and 2 / (T b_hat). Fails if the design's phi = b_hat s scaling is lost (k_eff off by b_hat)."""
    design = load_design(DESIGNS / "excavator.toml")
    phi_bl_s, sigma_s = 50.0, 50.0  # on s, the fsmc.fmu units; the design file's phi_bl and sigma_phi are on phi
    s = sampling.slopes(design, np.array([phi_bl_s * rule.B_HAT]),
                        {**design.fuzzy, "sigma_phi": np.array([sigma_s * rule.B_HAT])})
    part_one = rule.effective_slope(rule.Gains(fuzzy_mode=1, phi_bl=phi_bl_s, u_Fm=0.3, sigma_phi=sigma_s * rule.B_HAT))
    assert s.k_eff[0] == pytest.approx(part_one, rel=1e-12)
    nominal = sampling.plants(design)[0][:1]
    assert sampling.first_order_bound(design, nominal, 1e-3)[0] == pytest.approx(rule.first_order_bound(1e-3),
                                                                                rel=1e-12)


def test_slopes_follow_the_fmu_law(tmp_path: Path) -> None:
    """g0 = upsilon / (1 - epsilon) for (14), upsilon for (16); the tanh slope u_Fm / sigma_phi; the (21) laws' sector
    gamma_m and slope 0 at s = 0; sgn is an infinite slope, g0 = 0 no slope."""
    robust = sampling.slopes(load_design(toy(tmp_path, 0.1, fuzzy='law = "tanh"\nu_Fm = [0.3]\nsigma_phi = [2.0]')))
    assert robust.g0[0] == pytest.approx(0.4 / 0.8) and robust.switching[0] == pytest.approx(0.5 / 0.1)
    assert robust.fuzzy[0] == pytest.approx(0.15) and robust.kappa_zero[0] == robust.kappa[0]
    known = sampling.slopes(load_design(toy(tmp_path, 0.1, law="known_plant",
                                            fuzzy='law = "gamma"\ngamma_m = [3.0]\nsigma_s = [1.0]')))
    assert known.g0[0] == pytest.approx(0.4) and known.kappa[0] == pytest.approx(4.0 + 3.0)
    assert known.kappa_zero[0] == pytest.approx(4.0)
    assert sampling.slopes(load_design(toy(tmp_path, 0.0))).relay[0]
    none = sampling.slopes(load_design(toy(tmp_path, 0.0, law="known_plant", upsilon=0.0)))
    assert none.kappa[0] == 0.0 and not none.relay[0]


# ------------------------------------------------------------------------------------------------ the verdicts
@pytest.mark.parametrize("lam, verdict", [(0.5, "converges"), (0.0, "converges"), (-1e-3, "alternates"),
                                          (-0.99, "alternates"), (1.0, "drifts"), (1.3, "drifts"),
                                          (-1.0, "oscillates"), (-3.0, "oscillates"), (complex(-np.inf), "oscillates"),
                                          (0.9 * np.exp(2.0j), "alternates"), (0.9 * np.exp(1.0j), "converges"),
                                          (1.1 * np.exp(0.5j), "oscillates")])
def test_classify(lam: complex, verdict: str) -> None:
    assert sampling.classify(lam) == verdict


@pytest.mark.parametrize("margin, verdict", [(0.3, "converges"), (0.7, "alternates"), (1.3, "oscillates")])
def test_margin_sets_the_eigenvalue(tmp_path: Path, margin: float, verdict: str) -> None:
    """m = 1 without [uncertainty]: lambda = 1 - 2 margin, so margin < 1/2 converges, < 1 alternates, > 1
    oscillates."""
    design = load_design(toy(tmp_path))
    T = 0.01
    g0 = sampling.switching_gain_at_zero(design)[0]
    bound = 2.0 / (T * abs(design.CB[0, 0]))
    phi_bl = g0 * abs(design.CB[0, 0]) / (margin * bound)
    report = sampling.evaluate(load_design(toy(tmp_path, phi_bl)), T)
    assert report.margin[0] == pytest.approx(margin, rel=1e-12)
    assert report.results[0].eigenvalues[0] == pytest.approx(1.0 - 2.0 * margin, abs=1e-12)
    assert report.verdicts == [verdict] and report.ok == (margin < 1)


def test_no_slope_drifts(tmp_path: Path) -> None:
    report = sampling.evaluate(load_design(toy(tmp_path, 0.1, law="known_plant", upsilon=0.0)), 0.01)
    assert report.verdicts == ["drifts"] and report.margin[0] == 0.0 and not report.ok


def test_vertices_and_worst_plant(tmp_path: Path) -> None:
    """[uncertainty] with 2 parameters: the nominal plant and 4 vertices; the bound uses the largest input gain
    b = 2 (1 + 0.5) = 3 (not the nominal 2). The worst plant is the most severe verdict's, and among equal verdicts
    the largest |lambda|: at margin 0.3 all converge and the slowest is e = -0.3; at margin 0.7 the e = 0.5 vertices
    alternate (lambda = -0.4) while the nominal plant converges (lambda = 1 - 0.7 * 2 * 2/3)."""
    design = load_design(toy(tmp_path, 0.05, box=True))
    report = sampling.evaluate(design, 0.01)
    assert len(report.results) == 5 and "4 vertices" in report.plants_note
    assert design.CB[0, 0] == pytest.approx(2.0)  # c_n = 1 (Remark 3): C B(p) = b(p)
    assert report.bound[0] == pytest.approx(2.0 / (0.01 * 3.0))
    assert report.margin[0] == pytest.approx(0.3) and report.verdicts == ["converges"]
    assert report.worst(0).plant.values["e"] == -0.3
    alternating = sampling.evaluate(load_design(toy(tmp_path, 0.05 * 0.3 / 0.7, box=True)), 0.01)
    worst = alternating.worst(0)
    assert alternating.verdicts == ["alternates"] and worst.plant.values["e"] == 0.5
    assert worst.eigenvalues[0] == pytest.approx(-0.4, abs=1e-12)
    assert alternating.results[0].eigenvalues[0] == pytest.approx(1.0 - 0.7 * 2.0 * 2.0 / 3.0, abs=1e-12)
    assert sum(r.verdicts[0] == "alternates" for r in alternating.results) == 2
    nominal_only = sampling.evaluate(load_design(toy(tmp_path, 0.05, name="plain.toml")), 0.01)
    assert nominal_only.plants_note == "no [uncertainty] table: the nominal B only"
    assert nominal_only.bound[0] == pytest.approx(1.5 * report.bound[0])


def test_two_input_channels_are_decoupled() -> None:
    """CB = I and no [uncertainty]: (P1) is diagonal, lambda_j = 1 - T k_eff_j for each channel."""
    design = load_design(DESIGNS / "two_input.toml")
    report = sampling.evaluate(design, 0.002)
    np.testing.assert_allclose(report.results[0].eigenvalues, 1.0 - 0.002 * report.slopes.k_eff, atol=1e-12)


def test_channel_eigenvalues_follow_their_channel() -> None:
    """A coupled 3 x 3 matrix with known modes: each channel gets the eigenvalue of the eigenvector that lives
    mostly in it, whatever order eig returns them in (fails for a plain sort or the largest |lambda|)."""
    V = np.array([[0.2, 1.0, 0.1], [1.0, 0.3, -0.2], [0.1, -0.1, 1.0]])
    lam = np.array([0.9, -0.4, 0.2])
    M = V @ np.diag(lam) @ np.linalg.inv(V)
    np.testing.assert_allclose(sampling.channel_eigenvalues(M).real, [-0.4, 0.9, 0.2], atol=1e-12)


# ------------------------------------------------------------------------------------------------ suggestion
@pytest.mark.parametrize("name, margin", [("excavator", 0.5), ("two_mass_drive", 0.8), ("two_input", 0.3),
                                          ("load_frequency", 1.0)])
def test_suggestion_puts_the_worst_plant_at_the_margin(name: str, margin: float) -> None:
    design = load_design(DESIGNS / f"{name}.toml")
    report = sampling.evaluate(design, 0.004, margin=margin)
    sg = report.suggestion
    np.testing.assert_allclose(sg.slopes.k_eff / report.bound, margin, rtol=1e-12)
    # these designs' (P1) is diagonal: lambda_j = 1 - T b_j(p) k_eff_j, smallest (1 - 2 margin) on the worst plant
    lam = np.array([r.eigenvalues.real for r in sg.results])
    np.testing.assert_allclose(lam.min(axis=0), 1.0 - 2.0 * margin, atol=1e-9)
    now = report.slopes
    if np.all(np.isfinite(now.kappa)):  # the file's split of the slope between switching and fuzzy is kept
        np.testing.assert_allclose(sg.slopes.switching / sg.slopes.kappa, now.switching / now.kappa, rtol=1e-12)
    else:  # sgn in the file: half each
        np.testing.assert_allclose(sg.slopes.switching, sg.slopes.fuzzy, rtol=1e-12)
    if design.fuzzy_law == "tanh":
        np.testing.assert_array_equal(sg.fuzzy["u_Fm"], design.fuzzy["u_Fm"])


# ------------------------------------------------------------------------------------------------ reaching time
def test_reaching_time_closed_forms(tmp_path: Path) -> None:
    """sgn without fuzzy term: |phi0| / (w g0). Tanh law with a layer: sigma [g x - a ln(g cosh x + a sinh x)] /
    (g^2 - a^2) between the edge and |phi0| (x = phi / sigma), the closed form of the integral of
    1 / (w (g + a tanh(phi / sigma)))."""
    relay = load_design(toy(tmp_path, 0.0))
    cb = float(relay.CB[0, 0])
    g0 = 0.4 / 0.8
    report = sampling.evaluate(relay, 0.01, s0=np.array([3.0]))
    assert report.reaching[0] == pytest.approx(abs(cb * 3.0) / (cb * cb * g0), rel=1e-9)
    a, sigma, edge = 0.3, 2.0, 0.1
    tanh = load_design(toy(tmp_path, edge, fuzzy=f'law = "tanh"\nu_Fm = [{a}]\nsigma_phi = [{sigma}]'))
    phi0 = abs(cb * 3.0)

    def primitive(phi: float) -> float:
        x = phi / sigma
        return sigma * (g0 * x - a * math.log(g0 * math.cosh(x) + a * math.sinh(x))) / (g0 * g0 - a * a)

    expected = (primitive(phi0) - primitive(edge)) / (cb * cb)
    assert sampling.evaluate(tanh, 0.01, s0=np.array([3.0])).reaching[0] == pytest.approx(expected, rel=1e-8)
    inside = sampling.evaluate(tanh, 0.01, s0=np.array([0.5 * edge / cb]))
    assert inside.reaching[0] == 0.0
    nothing = sampling.evaluate(load_design(toy(tmp_path, 0.0, law="known_plant", upsilon=0.0)), 0.01,
                                s0=np.array([1.0]))
    assert nothing.reaching[0] == math.inf


def test_reaching_time_takes_the_slowest_vertex(tmp_path: Path) -> None:
    """With the box, the slowest plant has the smallest input gain b = 2 (1 - 0.3): time ratio 2 / 1.4 to the
    nominal plant (sgn, no fuzzy term: the time is inversely proportional to the gain)."""
    report = sampling.evaluate(load_design(toy(tmp_path, 0.0, box=True)), 0.01, s0=np.array([2.0]))
    assert report.reaching[0] / report.reaching_nominal[0] == pytest.approx(2.0 / 1.4, rel=1e-9)


# ------------------------------------------------------------------------------------------------ the command
def test_command_prints_writes_json_and_exits_by_verdict(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "two_input.json"
    assert main(["design", str(DESIGNS / "two_input.toml"), "--period", "0.002", "--json", str(out),
                 "--suggest", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "sample period T = 0.002 s" in text and "verdict: every channel converges" in text
    assert "scenario two_input_step" in text and "suggested for margin 0.5" in text
    doc = json.loads(out.read_text())
    assert doc["period"] == 0.002 and doc["converging"] is True and len(doc["channels"]) == 2
    for channel in doc["channels"]:
        assert {"k_eff", "bound", "margin", "verdict", "reaching_time"} <= set(channel)
        assert channel["verdict"] == "converges" and channel["margin"] == pytest.approx(0.27)
        assert channel["reaching_time"] > 0
    assert [c["verdict"] for c in doc["suggestion"]["channels"]] == ["converges", "converges"]
    # ten times the period: margin 2.7, lambda = -4.4: oscillates, exit 1, the JSON written all the same
    assert main(["design", str(DESIGNS / "two_input.toml"), "--period", "0.02", "--json", str(out),
                 "--s0", "1,-1"]) == 1
    doc = json.loads(out.read_text())
    assert [c["verdict"] for c in doc["channels"]] == ["oscillates", "oscillates"] and doc["s0"] == [1.0, -1.0]
    assert "NOT converging: channel 1 oscillates, channel 2 oscillates" in capsys.readouterr().out


def test_excavator_json_has_nulls_for_the_sgn_channel(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "e.json"
    assert main(["design", str(DESIGNS / "excavator.toml"), "--period", "0.001", "--json", str(out)]) == 1
    channel = json.loads(out.read_text())["channels"][0]
    assert channel["sgn"] is True and channel["k_eff"] is None and channel["margin"] is None
    assert channel["verdict"] == "oscillates" and channel["plants_by_verdict"]["oscillates"] == 129
    assert "128 vertices of [uncertainty]" in capsys.readouterr().out


def run(args: list[str], capsys: pytest.CaptureFixture) -> tuple[int, str, str]:
    """main() in this process (argparse's errors exit through SystemExit): exit code, stdout, stderr."""
    try:
        code = main(args)
    except SystemExit as exc:
        code = int(exc.code)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("args, message", [
    (["--period", "0"], "--period: must be a positive, finite number of seconds"),
    (["--period=-1e-3"], "--period: must be a positive, finite number of seconds"),
    (["--period", "inf"], "--period: must be a positive, finite number of seconds"),
    (["--period", "nan"], "--period: must be a positive, finite number of seconds"),
    (["--period", "1ms"], "--period: '1ms' is not a number of seconds"),
    (["--period", "0.001", "--suggest", "0"], "MARGIN must lie in (0, 1]"),
    (["--period", "0.001", "--suggest", "1.5"], "MARGIN must lie in (0, 1]"),
    (["--period", "0.001", "--suggest", "nan"], "MARGIN must lie in (0, 1]"),
    (["--period", "0.001", "--s0", "1,2,3"], "--s0 '1,2,3': expected 2 finite comma-separated numbers"),
    (["--period", "0.001", "--s0", "1"], "--s0 '1': expected 2 finite"),
    (["--period", "0.001", "--s0", "1,x"], "--s0 '1,x': expected 2 comma-separated numbers"),
    (["--period", "0.001", "--s0", "1,inf"], "--s0 '1,inf': expected 2 finite"),
    (["--suggest", "0.5"], "--json needs --period T"),
    (["--s0", "1,2"], "--json needs --period T"),
])
def test_bad_options_are_one_line_exit_2_and_nothing_written(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                             args: list[str], message: str) -> None:
    out = tmp_path / "never.json"
    code, stdout, stderr = run(["design", str(DESIGNS / "two_input.toml"), *args, "--json", str(out)], capsys)
    assert code == 2, stderr
    assert stdout == "" and len(stderr.strip().splitlines()) == 1 and message in stderr, stderr
    assert not out.exists()


def test_options_need_period_each(capsys: pytest.CaptureFixture) -> None:
    for option, value in (("--suggest", "0.5"), ("--s0", "1,2"), ("--json", "x.json")):
        code, stdout, stderr = run(["design", str(DESIGNS / "two_input.toml"), option, value], capsys)
        assert (code, stdout) == (2, "") and stderr == f"error: {option} needs --period T (the sample period in " \
            "seconds)\n"


def test_json_into_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    code, stdout, stderr = run(["design", str(DESIGNS / "two_input.toml"), "--period", "0.001", "--json",
                                str(tmp_path)], capsys)
    assert (code, stdout, stderr) == (2, "", f"error: --json {tmp_path}: is a folder, not a file\n")
    assert list(tmp_path.iterdir()) == []


def test_bad_option_from_the_shell(tmp_path: Path) -> None:
    """The installed command: exit 2, one line on stderr, no traceback, no file."""
    out = tmp_path / "never.json"
    proc = subprocess.run([sys.executable, "-m", "harness", "design", str(DESIGNS / "two_input.toml"), "--period",
                           "0.001", "--s0", "1,2,3", "--json", str(out)], capture_output=True, text=True, cwd=ROOT,
                          timeout=120)
    assert proc.returncode == 2 and proc.stdout == "" and not out.exists()
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr and "--s0" in proc.stderr
