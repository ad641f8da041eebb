"""The design file `designs/NAME.toml`: its schema (the tables and keys of Section II's design inputs).

Every table forbids unknown keys (harness.inputs.schema.Strict); shapes and values that need the whole file (n, m,
which fuzzy parameters a law uses) are checked in harness.design.synthesis, which names the file and key too.
"""
from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from harness.inputs.schema import Strict

Matrix = list[list[float]]


class DesignHead(Strict):
    """What the design is and where every number comes from."""

    name: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]{0,63}$",
                      description="the controller FMU's modelIdentifier (the plant FMU is NAME_plant)")
    description: str = Field(min_length=1, description="one sentence: what plant, what the controller does")
    source: str = Field(min_length=1, description="the citation of every number in the file; our choices said so")


class Plant(Strict):
    """The nominal model (1): x' = A x + B u (+ the uncertainties that (3) bounds)."""

    A: Matrix = Field(description="n x n nominal plant matrix, row-major (a list of n rows)")
    B: Matrix = Field(description="n x m nominal input matrix, row-major (a list of n rows of m entries)")
    states: list[str] | None = Field(default=None, description="n names of the states x[1..n] (default x1, x2, "
                                     "...): letters, digits and _, starting with a letter, all different")
    state_units: list[str] | None = Field(default=None, description="n units of the states (default: unit-less); "
                                          "free text such as 'rad', 'rad/s', 'A'")
    inputs: list[str] | None = Field(default=None, description="m names of the inputs u[1..m] (default u1, u2, ...)")
    input_units: list[str] | None = Field(default=None, description="m units of the inputs (default: unit-less)")


class Sliding(Strict):
    """The switching function s = C x (4): C given, or designed from n - m sliding poles."""

    poles: list[float | list[float]] | None = Field(
        default=None, description="n - m sliding eigenvalues; a real pole is a number, a complex pair [re, im] "
        "(re +- i im, counted as two); K_E places them and m eigenvalues at 0 (Remark 2)")
    C: Matrix | None = Field(default=None, description="m x n switching-function matrix, given instead of poles")


class Bounds(Strict):
    """The matching-condition bounds of (3)."""

    delta: list[float] = Field(description="n bounds delta_i >= 0 of (3a): |D_ji| <= delta_i")
    epsilon: float = Field(description="bound 0 <= epsilon < 1 of (3b): |E_jj| <= epsilon")
    upsilon: list[float] = Field(description="m bounds upsilon_j >= 0 of (3c): |v_j| <= upsilon_j")


class Switching(Strict):
    """The switching control."""

    law: Literal["robust", "known_plant"] = Field(description="'robust': (14); 'known_plant': (16)")
    phi_bl: list[float] = Field(description="m boundary-layer widths on phi_j (15): 0 is sgn(phi_j), > 0 is "
                                "sat(phi_j / phi_bl_j)")


class Fuzzy(Strict):
    """The fuzzy control term, per channel j."""

    law: Literal["none", "tanh", "gamma_delta", "gamma"] = Field(
        description="'none'; 'tanh': (27); 'gamma_delta': (21) with gamma from (24); 'gamma': (21) with (25)")
    u_Fm: list[float] | None = Field(default=None, description="m peak values u_Fm,j of (27) (law 'tanh')")
    sigma_phi: list[float] | None = Field(default=None, description="m widths sigma_phi,j > 0 of (27) (law 'tanh')")
    gamma_m: list[float] | None = Field(default=None, description="m scales gamma_m,j of (24)/(25)")
    sigma_s: list[float] | None = Field(default=None, description="m widths sigma_s,j > 0 of (22a)/(24)/(25)")
    sigma_ds: list[float] | None = Field(default=None, description="m widths sigma_ds,j > 0 of (24) on Delta s_j "
                                         "(law 'gamma_delta')")


class Limits(Strict):
    """Actuator limits."""

    u_max: list[float] = Field(description="m saturation levels u_max,j > 0: |u_j| <= u_max,j bounds the absolute "
                               "input (an actuator limit), also about an operating point")


class OperatingPoint(Strict):
    """Optional: the operating point (x_op, u_op) the linear model (1) was made about. A and B describe the
    deviations x - x_op, u - u_op; the controller's inputs x, x_ref and its output u stay absolute."""

    x: list[float] | None = Field(default=None, description="n values of the state at the operating point "
                                  "(default 0), in the units of the states")
    u: list[float] | None = Field(default=None, description="m values of the input that holds the operating point "
                                  "(default 0); |u_j| < u_max,j, since u_max bounds the absolute u")


class Uncertainty(Strict):
    """Optional: a physical model A(p), B(p) with parameter ranges, from which the design tool checks the matching
    conditions (3) at the vertices of the parameter box and derives delta and epsilon."""

    parameters: dict[str, list[float]] = Field(
        description="name = [low, high] for every uncertain physical parameter")
    nominal: dict[str, float] = Field(description="name = nominal value for every parameter the expressions use")
    A: list[list[str]] = Field(description="n x n expressions of A(p) in the parameters (+ - * / ** sqrt exp)")
    B: list[list[str]] = Field(description="n x m expressions of B(p)")

    @field_validator("parameters")
    @classmethod
    def _ranges(cls, value: dict[str, list[float]]) -> dict[str, list[float]]:
        for name, pair in value.items():
            if len(pair) != 2 or not pair[0] <= pair[1]:
                raise ValueError(f"parameter '{name}' needs [low, high] with low <= high")
        return value


class DesignFile(Strict):
    """A design file: the FSMC of Section II for one linear plant, everything the controller FMU needs."""

    design: DesignHead
    plant: Plant
    sliding: Sliding
    bounds: Bounds
    switching: Switching
    fuzzy: Fuzzy
    limits: Limits
    operating_point: OperatingPoint | None = None
    uncertainty: Uncertainty | None = None
