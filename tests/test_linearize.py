"""`fsmc-harness linearize` on the hydraulic axis's Model Exchange FMU: the design-file skeleton's A and B are the
Jacobian of the model equations (tests/test_plant_me.py writes it out) at rest and at a moving operating point,
for FMI 2.0 and 3.0; the names and units come from the FMU; the skeleton is refused by `design` until its
placeholders are filled, and accepted once they are; `--vary` fills delta and epsilon by the matching check; bad
input is one line, exit 2, nothing written. About 6 s of CPU (each linearization is a few dozen derivative calls).
"""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from harness.cli.main import main
from tests.fmu_helpers import DIST
from tests.test_plant_me import BETA, G, A as AREA, jacobian_of_the_equations

FMUS = {2: DIST / "hydraulic_axis.fmu", 3: DIST / "fmi3" / "hydraulic_axis.fmu"}


def linearize(tmp_path: Path, *options: str, fmi: int = 2) -> tuple[int, Path]:
    out = tmp_path / "plant.toml"
    code = main(["linearize", str(FMUS[fmi]), "--states", "x,v,p_L", *options, "--out", str(out)])
    return code, out


def assert_jacobian(found: np.ndarray, exact: np.ndarray) -> None:
    """Entry by entry within 1e-6 relative; the exact zeros exactly zero."""
    assert np.all(found[exact == 0.0] == 0.0), found
    nonzero = exact != 0.0
    assert np.max(np.abs(found[nonzero] - exact[nonzero]) / np.abs(exact[nonzero])) <= 1e-6, (found, exact)


@pytest.mark.parametrize("fmi", [2, 3])
def test_skeleton_at_a_moving_point_is_the_jacobian(tmp_path: Path, fmi: int, capsys) -> None:
    """In the friction knee (v = 0.5 mm/s) with the valve open (u = 2 V, p_L = 3 MPa): A and B (u and F_ext) of the
    skeleton equal the analytic Jacobian to 1e-6; names and units from the FMU; every entry printed with its error
    estimate."""
    code, out = linearize(tmp_path, "--inputs", "u,F_ext", "--at", "x=0.2", "--at", "v=5e-4", "--at", "p_L=3e6",
                          "--at", "u=2", fmi=fmi)
    assert code == 0
    printed = capsys.readouterr().out
    assert "A[2,2] = d der(v)/d v = " in printed and "error estimate" in printed
    plant = tomllib.loads(out.read_text())["plant"]
    a, b = jacobian_of_the_equations(0.2, 5e-4, 3e6, 2.0)
    assert_jacobian(np.array(plant["A"]), a)
    assert_jacobian(np.array(plant["B"]), b)
    assert (plant["states"], plant["state_units"], plant["inputs"], plant["input_units"]) == (
        ["x", "v", "p_L"], ["m", "m/s", "Pa"], ["u", "F_ext"], ["V", "N"])


def test_skeleton_at_rest_reports_the_orifice_kink_and_becomes_a_design(tmp_path: Path, capsys) -> None:
    """At rest (x0 = 0.144 m and the pressure that holds it, the FMU's initial state; u = 0): A is the Jacobian;
    B's entry is the mean of the orifice's one-sided slopes, reported as a kink. `design` refuses the skeleton
    (naming [sliding] poles); with the placeholders filled with numbers the schema accepts it and the synthesis
    checks run: in SI units (entries from 4e-5 to 3e9) their PBH controllability test refuses this pair (smallest
    relative singular value about 1e-13), which a design in scaled units (p_L in MPa, say) avoids."""
    code, out = linearize(tmp_path, "--inputs", "u")
    assert code == 0
    assert "B[3,1] (d der(p_L)/d u): a kink, the one-sided slopes differ by 2.84e+06" in capsys.readouterr().out
    text = out.read_text()
    a, _ = jacobian_of_the_equations(0.144, 0.0, G * 0.144 / AREA, 0.0)
    assert_jacobian(np.array(tomllib.loads(text)["plant"]["A"]), a)
    assert "#   states x = 0.144 m, v = 0.0 m/s, p_L = 11076.923076923076 Pa" in text
    point = tomllib.loads(text)["operating_point"]  # the design file's table: the design is about this point
    assert point["x"] == [0.144, 0.0, 11076.923076923076] and point["u"] == [0.0]
    assert main(["design", str(out)]) == 2
    assert "[sliding.poles" in capsys.readouterr().err
    filled = (text.replace('["FILL IN: 2 poles of the sliding motion, in the open left half plane"]', "[-10.0, -10.0]")
              .replace('["FILL IN: 3 bounds delta_i >= 0 of (3a)"]', "[0.0, 0.0, 0.0]")
              .replace('"FILL IN: 0 <= epsilon < 1 of (3b)"', "0.3")
              .replace('["FILL IN: 1 bounds upsilon_j >= 0 of (3c)"]', "[0.1]")
              .replace('["FILL IN: 1 boundary-layer widths >= 0 of (15)"]', "[0.0]")
              .replace('["FILL IN: 1 saturation levels > 0"]', "[10.0]")
              .replace("FILL IN: ", ""))
    out.write_text(filled)
    assert main(["design", str(out)]) == 2
    assert "[plant] A, B: (A, B) is not controllable (PBH test" in capsys.readouterr().err


def test_vary_fills_delta_and_epsilon(tmp_path: Path) -> None:
    """beta in [2.4e8, 4.5e8] scales the pressure row (4 beta / (A_p L)) and with it b: the matching check at the
    two vertices gives epsilon = 4.5e8 / 3.45e8 - 1 and delta_2 = max |Delta A_32| / b = |A_32| (1 - 2.4e8 / 3.45e8)
    / b (the pressure row is the input's row: matched)."""
    code, out = linearize(tmp_path, "--inputs", "u", "--at", "v=0.05", "--at", "u=1", "--at", "p_L=2e6",
                          "--vary", "beta=2.4e8..4.5e8")
    assert code == 0
    data = tomllib.loads(out.read_text())
    b_nominal = data["plant"]["B"][2][0]
    a_32 = data["plant"]["A"][2][1]
    assert data["bounds"]["epsilon"] == pytest.approx(4.5e8 / BETA - 1, rel=1e-6)
    assert data["bounds"]["delta"][1] == pytest.approx(abs(a_32) * (1 - 2.4e8 / BETA) / abs(b_nominal), rel=1e-6)
    assert "unmatched part of Delta A" in out.read_text()


@pytest.mark.parametrize("options, message", [
    (["--inputs", "u", "--states", "x,v,a"], "--states a: not a continuous state"),
    (["--inputs", "x"], "--inputs x: not a Real input"),
    (["--inputs", "u", "--at", "nothing=1"], "--at nothing: not a Real variable"),
    (["--inputs", "u", "--at", "M=-1"], "below the variable's min"),
    (["--inputs", "u", "--at", "valve_zeta=11"], "above the variable's max"),
    (["--inputs", "u", "--at", "a=1"], "not a state, input or parameter"),
    (["--inputs", "u", "--at", "v_s=1e-8"], "central differences with steps h and h/2 differ"),
    (["--inputs", "u", "--vary", "u=0..1"], "--vary u: not a Real parameter"),
])
def test_bad_input_is_one_line_and_nothing_written(tmp_path: Path, capsys, options: list[str], message: str) -> None:
    out = tmp_path / "plant.toml"
    states = [] if "--states" in options else ["--states", "x,v,p_L"]
    assert main(["linearize", str(FMUS[2]), *states, *options, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists()


def test_co_simulation_only_fmu_from_short_simulations(tmp_path: Path, capsys) -> None:
    """A Co-Simulation-only FMU whose states are set by parameters: the two-mass drive's plant FMU (x(0) = x0, an
    exact discretization inside), from 1 ms simulations: A and B of designs/two_mass_drive.toml within 1e-12 of
    their largest entry (measured: 8.2e-13 absolute on entries up to 384.6, from logm)."""
    out = tmp_path / "drive.toml"
    states = ",".join(f"x[{i}]" for i in range(1, 5))
    setters = ",".join(f"x[{i}]=x0[{i}]" for i in range(1, 5))
    assert main(["linearize", str(DIST / "two_mass_drive_plant.fmu"), "--states", states, "--inputs", "u[1]",
                 "--state-start", setters, "--out", str(out)]) == 0
    found = tomllib.loads(out.read_text())["plant"]
    design = tomllib.loads((Path(__file__).parent.parent / "designs" / "two_mass_drive.toml").read_text())["plant"]
    for key in ("A", "B"):
        exact = np.array(design[key])
        assert np.abs(np.array(found[key]) - exact).max() <= 1e-12 * np.abs(exact).max(), key
    assert "short simulations of 0.001 s" in out.read_text()


def test_an_fmu_without_model_exchange_or_settable_states_is_refused(tmp_path: Path, capsys) -> None:
    """The controller FMU (Co-Simulation only): without --state-start nothing to linearize; a state that
    --state-start does not set, or sets through an unknown variable, is refused."""
    out = tmp_path / "plant.toml"
    fsmc = str(DIST / "fsmc.fmu")
    assert main(["linearize", fsmc, "--states", "u", "--inputs", "x", "--out", str(out)]) == 2
    assert "no Model Exchange interface" in capsys.readouterr().err
    assert main(["linearize", fsmc, "--states", "u,s", "--inputs", "x", "--state-start", "u=c1", "--out",
                 str(out)]) == 2
    assert "--states s: not settable" in capsys.readouterr().err
    assert main(["linearize", fsmc, "--states", "u", "--inputs", "x", "--state-start", "u=nothing", "--out",
                 str(out)]) == 2
    assert "nothing is not a Real parameter or input" in capsys.readouterr().err
    assert not out.exists()


def test_directional_derivatives_are_used_where_the_fmu_declares_them(tmp_path: Path, monkeypatch, capsys) -> None:
    """The route for an FMU that declares directional derivatives (the hydraulic axis declares none): MEPlant is
    made to claim them and answers fmi2GetDirectionalDerivative's question (d derivatives / d one known, in the order
    of the value references asked for) by its own central differences, as such an FMU would with exact ones; the
    skeleton says which method made it and its A, B are the analytic Jacobian to 1e-6, as by the default route. The
    fmpy calls themselves (FMU2Model/FMU3Model.getDirectionalDerivative) take unknowns, knowns and seeds as
    harness/simulation/me_plant.py passes them (fmpy 0.3.32)."""
    from fmpy import read_model_description

    from harness.simulation import me_plant

    description = read_model_description(str(FMUS[2]))
    derivative_vrs = [d.variable.valueReference for d in description.derivatives]  # the FMU's state order
    original_init, original_derivatives = me_plant.MEPlant.__init__, me_plant.MEPlant.derivatives
    asked: list[int] = []

    def init(self, *args, **kwargs) -> None:
        original_init(self, *args, **kwargs)
        self.directional = True

    def derivatives(self, x, input_vrs, u):
        self.last = (np.array(x, dtype=float), list(input_vrs), np.array(u, dtype=float))
        return original_derivatives(self, x, input_vrs, u)

    def directional(self, unknown_vrs, known_vr):
        asked.append(known_vr)
        x, input_vrs, u = self.last
        state_vrs = [d.variable.derivative.valueReference for d in description.derivatives]

        def f(delta: float) -> np.ndarray:
            xs, us = x.copy(), u.copy()
            if known_vr in state_vrs:
                k = state_vrs.index(known_vr)
                xs[k] += delta
            else:
                us[input_vrs.index(known_vr)] += delta
            return original_derivatives(self, xs, input_vrs, us)

        value = x[state_vrs.index(known_vr)] if known_vr in state_vrs else u[input_vrs.index(known_vr)]
        h = 1e-6 * max(1.0, abs(value))
        column = (f(h) - f(-h)) / (2 * h)
        original_derivatives(self, x, input_vrs, u)  # back at the operating point
        return column[[derivative_vrs.index(vr) for vr in unknown_vrs]]

    monkeypatch.setattr(me_plant.MEPlant, "__init__", init)
    monkeypatch.setattr(me_plant.MEPlant, "derivatives", derivatives)
    monkeypatch.setattr(me_plant.MEPlant, "directional_derivative", directional)
    code, out = linearize(tmp_path, "--inputs", "u,F_ext", "--at", "x=0.2", "--at", "v=5e-4", "--at", "p_L=3e6",
                          "--at", "u=2")
    assert code == 0 and len(asked) == 5  # one call per state and per input
    assert "directional derivatives" in out.read_text()
    plant = tomllib.loads(out.read_text())["plant"]
    a, b = jacobian_of_the_equations(0.2, 5e-4, 3e6, 2.0)
    assert np.allclose(plant["A"], a, rtol=1e-6, atol=0) and np.allclose(plant["B"], b, rtol=1e-6, atol=0)
