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
    """The switching function s = C x (4): C given, designed from n - m sliding poles, or by quadratic
    minimization (method = 'lq' with Q): exactly one of the three."""

    poles: list[float | list[float]] | None = Field(
        default=None, description="n - m sliding eigenvalues; a real pole is a number, a complex pair [re, im] "
        "(re +- i im, counted as two); K_E places them and m eigenvalues at 0 (Remark 2)")
    C: Matrix | None = Field(default=None, description="m x n switching-function matrix, given instead of poles")
    method: Literal["lq"] | None = Field(default=None, description="'lq': C by quadratic minimization (Utkin and "
                                         "Young 1978) of int x^T Q x dt over the sliding motion, instead of poles "
                                         "or C (needs Q)")
    Q: Matrix | None = Field(default=None, description="n x n symmetric positive definite weight of method 'lq'")


class Bounds(Strict):
    """The matching-condition bounds of (3)."""

    delta: list[float] = Field(description="n bounds delta_i >= 0 of (3a): |D_ji| <= delta_i")
    epsilon: float = Field(description="bound 0 <= epsilon < 1 of (3b): |E_jj| <= epsilon")
    upsilon: list[float] = Field(description="m bounds upsilon_j >= 0 of (3c): |v_j| <= upsilon_j")


class Switching(Strict):
    """The switching control: the paper's (14)/(16), or a reaching law on s = C e (docs/designs.md). The keys of the
    reaching laws may be given for any law (the FMU carries them all, so a tool can switch switching_mode); those
    not given take their defaults: eta, k, k1, k2, q, eps 0, alpha 0.5, T_s 0.001."""

    law: Literal["robust", "known_plant", "constant_rate", "exponential_rate", "power_rate", "super_twisting",
                 "discrete"] = Field(
        description="'robust': (14); 'known_plant': (16); 'constant_rate': h_j = -eta_j sw(s_j); "
        "'exponential_rate': h_j = -eta_j sw(s_j) - k_j s_j; 'power_rate': h_j = -k_j |s_j|^alpha_j sw(s_j); "
        "'super_twisting': h_j = -k1_j |s_j|^(1/2) sw(s_j) + v_j, v_j' = -k2_j sw(s_j); 'discrete': the "
        "discrete-time reaching law s_k+1 = (1 - q T_s) s_k - eps T_s sw(s_k); u_sw = (CB)^-1 h for the reaching laws")
    phi_bl: list[float] = Field(description="m boundary-layer widths: for (14)/(16) on phi_j (15), for the reaching "
                                "laws on s_j; 0 is sgn, > 0 is sat(phi_j / phi_bl_j) or sat(s_j / phi_bl_j)")
    eta: list[float] | None = Field(default=None, description="m rates eta_j >= 0 of 'constant_rate' and "
                                    "'exponential_rate' (needed there)")
    k: list[float] | None = Field(default=None, description="m gains k_j >= 0 of 'exponential_rate' and 'power_rate' "
                                  "(needed there)")
    alpha: list[float] | None = Field(default=None, description="m exponents 0 < alpha_j < 1 of 'power_rate' "
                                      "(needed there)")
    k1: list[float] | None = Field(default=None, description="m super-twisting gains k1_j >= 0 (with k2, or L)")
    k2: list[float] | None = Field(default=None, description="m super-twisting gains k2_j >= 0 (with k1, or L)")
    L: list[float] | None = Field(default=None, description="m bounds L_j > 0 on the rate of the matched "
                                  "disturbance |d_j'| <= L_j, instead of k1, k2: k1 = 1.5 sqrt(L), k2 = 1.1 L")
    q: list[float] | None = Field(default=None, description="m rates q_j of 'discrete', 0 < q_j T_s < 1 "
                                  "(needed there)")
    eps: list[float] | None = Field(default=None, description="m switching rates eps_j > 0 of 'discrete' "
                                    "(needed there)")
    T_s: float | None = Field(default=None, description="controller period T_s > 0 of 'discrete' (needed there); "
                              "every doStep of the controller FMU must have this size")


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


class Tracking(Strict):
    """What the controller tracks (optional; default mode 'state')."""

    mode: Literal["state", "output", "model"] = Field(
        description="'state': x_ref, dx_ref are the FMU's inputs; 'output': the FMU takes r (m values) for y = C_y x "
        "and tracks the equilibrium x_ref of [A B; C_y 0] [x_ref; u_ref] = [0; r], dx_ref = 0; 'model': a reference "
        "model x_m' = A_m x_m + B_m r inside the FMU, A_m = A - B K_m (K_m placing model_poles), B_m = B N (unit DC "
        "gain from r to C_y x_m), x_ref = x_m, dx_ref = A_m x_m + B_m r")
    C_y: Matrix | None = Field(default=None, description="m x n output matrix of y = C_y x ('output', 'model')")
    model_poles: list[float | list[float]] | None = Field(
        default=None, description="n eigenvalues of A_m ('model'); a complex pair as [re, im]")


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
    tracking: Tracking | None = None
    operating_point: OperatingPoint | None = None
    uncertainty: Uncertainty | None = None
