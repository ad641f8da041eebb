"""Acceptance checks of a design FMU against its design file (`fsmc-harness accept --design FILE`):

* interface contract: the controller FMU declares, for the design's n and m, the inputs x[i], x_ref[i], dx_ref[i],
  the outputs u[j], u_eq[j], u_sw[j], u_fuzzy[j], s[j], phi[j], the parameters and the calculated K_E[j,i]; the
  plant FMU the inputs u[j], w[i] and the outputs x[i]; both the parameters x_op[i], u_op[j] for a design with a
  non-zero [operating_point], the controller the inputs r[j] and the parameter tracking_mode for a design that
  tracks outputs ([tracking] mode 'output' or 'model') (FMI 2.0 names; an FMI 3.0 FMU's arrays by their elements);
* law vs oracle: for a seeded sequence of random inputs (stepped, so that Delta s of (24) is exercised), every
  output equals the independent oracle's law (reference_data/design_oracle.py, with the design's C) to 1e-9 of its
  own scale (output_scales: the largest term of (28) for u and its terms, the magnitudes of the terms of s and
  phi for those), in every fuzzy mode; a design that tracks outputs is also given a random r (and random x_ref,
  dx_ref, which it must ignore), the oracle making x_ref, dx_ref from r (its equilibrium solve, or its own exact
  discretisation of the reference model, x_m from 0);
* closed loop vs oracle: every design scenario of the design (design_scenarios_of: those of designs/scenarios/ that
  name it, and those in the design file's own folder whose [scenario] design is that file; not one that runs a
  plant FMU of its own, [plant] fmu, which the oracle's linear plant cannot follow), run on the two FMUs by the
  generic master, sample by sample: the controller's u equals the oracle's law at the loop's own state (and at
  the oracle's x_ref of the scenario's r, for a design that tracks outputs), and the plant's next state the
  oracle's exact discretisation (of the deviation model about the design's operating point, x_op and u_op as the
  oracle reads them from the design file), to 1e-9 (relative).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from harness.reproduction.oracle_checks import CheckResult
from harness.simulation.fmi3_elements import scalar_variables
from harness.simulation.fmu import Fmu, read_fmu_description
from harness.design.scenario import SCENARIOS, DesignScenario, load_design_scenario, run_design_scenario
from harness.design.synthesis import Design, load_design

OUTPUTS = ("u", "u_eq", "u_sw", "u_fuzzy", "s", "phi")
TOLERANCE = 1e-9


def _oracle():
    """reference_data/design_oracle.py, loaded by path from the project root (harness.paths: a checkout's, or the
    installed package's copy), so that it needs neither the checkout on sys.path nor a top-level package."""
    import importlib.util
    import sys

    from harness import paths

    name = "fsmc_reference_design_oracle"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, paths.REFERENCE_DIR / "design_oracle.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def _channel(values: dict, key: str, default: np.ndarray, m: int) -> np.ndarray:
    return np.array([values.get(f"{key}[{j + 1}]", default[j]) for j in range(m)])


def oracle_design(design: Design, fuzzy_mode: int, controller: dict | None = None):
    """The oracle's Design for this design file, with our C (C is not unique for m > 1, Remark 2), the fuzzy law
    of fuzzy_mode, our K_m of the reference model (not unique for m > 1 either; the oracle checks nothing of it but
    uses it as the FMU does) and any controller start-value overrides of phi_bl and sigma_phi."""
    oracle, controller = _oracle(), dict(controller or {})
    law = {0: "none", 1: "tanh", 2: "gamma_delta", 3: "gamma"}[fuzzy_mode]
    model = oracle.load_design(design.path)
    return dataclasses.replace(model, C=design.C, fuzzy=law, K_m=design.K_m,
                               phi_bl=_channel(controller, "phi_bl", design.phi_bl, design.m),
                               sigma_phi=_channel(controller, "sigma_phi", design.fuzzy["sigma_phi"], design.m))


def check_contract(controller: Path, plant: Path, design: Design) -> CheckResult:
    """The two FMUs declare the design interface for n, m (one line listing what is missing or wrong)."""
    n, m = design.n, design.m
    want = {("input", f"{name}[{i}]") for name in ("x", "x_ref", "dx_ref") for i in range(1, n + 1)}
    want |= {("output", f"{name}[{j}]") for name in OUTPUTS for j in range(1, m + 1)}
    want |= {("calculatedParameter", f"K_E[{j},{i}]") for j in range(1, m + 1) for i in range(1, n + 1)}
    want |= {("parameter", name) for name in ("fuzzy_mode", "switching_mode", "epsilon")}
    plant_want = {("input", f"u[{j}]") for j in range(1, m + 1)} | {("input", f"w[{i}]") for i in range(1, n + 1)}
    plant_want |= {("output", f"x[{i}]") for i in range(1, n + 1)}
    if np.any(design.x_op) or np.any(design.u_op):  # a design about an operating point needs the FMUs to know it
        op = {("parameter", f"x_op[{i}]") for i in range(1, n + 1)} | {("parameter", f"u_op[{j}]")
                                                                          for j in range(1, m + 1)}
        want, plant_want = want | op, plant_want | op
    if design.tracking_mode != "state":
        want |= {("input", f"r[{j}]") for j in range(1, m + 1)} | {("parameter", "tracking_mode")}
    problems = []
    for fmu, wanted in ((controller, want), (plant, plant_want)):
        declared = {(v.causality, name) for name, v in scalar_variables(read_fmu_description(fmu), fmu.name).items()}
        missing = sorted(wanted - declared, key=lambda cv: cv[1])
        if missing:
            problems.append(f"{fmu.name} lacks {len(missing)} variables, e.g. {missing[0][0]} '{missing[0][1]}'")
    summary = (f"{controller.name} and {plant.name} declare the interface of design '{design.name}' (n = {n}, m = {m})"
               if not problems else "; ".join(problems))
    return CheckResult(f"interface contract (design {design.name})", not problems, summary)


def output_scales(design: Design, law, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """The magnitude each of the law's outputs (in OUTPUTS order, m values each) is compared with, in its own unit:
    the largest control term (u_eq, u_sw, u_fuzzy) for u and the terms; for s = C (x - x_ref) the sum of its terms'
    magnitudes |C| |x - x_ref| (what its rounding is relative to); for phi = (CB)^T s of (15) the same through
    |CB|^T. A scale is never below 1e-300."""
    m = design.m
    control = max(np.abs(np.concatenate([law.u_eq, law.u_sw, law.u_fuzzy])).max(), 1e-300)
    s_scale = np.abs(design.C) @ np.abs(x - x_ref)
    phi_scale = np.abs(design.C @ design.B).T @ s_scale
    return np.maximum(np.concatenate([np.full(4 * m, control), s_scale, phi_scale]), 1e-300)


def check_law(controller: Path, design: Design, samples: int = 300, seed: int = 2001) -> CheckResult:
    """The FMU's outputs against the oracle's law for identical inputs, every fuzzy mode: the largest difference of
    any output relative to its own scale (output_scales). Steps of 1 ms (of T_s for the discrete reaching law); the
    super-twisting term v is advanced by the oracle from s as the FMU advances it. A design that tracks outputs gets
    a random r each sample; the oracle's x_ref, dx_ref come from r (references), the FMU's x_ref, dx_ref inputs get
    other random values, which it must ignore."""
    oracle, rng = _oracle(), np.random.default_rng(seed)
    n, m = design.n, design.m
    h = design.T_s if design.switching_law == "discrete" else 1e-3
    worst = 0.0
    for mode in range(4):
        model = oracle_design(design, mode)
        fmu = Fmu(controller, f"law_{mode}")
        try:
            fmu.initialize({"fuzzy_mode": mode})
            s_prev, names, v = None, [f"{name}[{j + 1}]" for name in OUTPUTS for j in range(m)], np.zeros(m)
            reference = references(model, design, h)
            for k in range(samples):
                x, x_ref, dx_ref = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
                x, x_ref = design.x_op + x, design.x_op + x_ref  # about the operating point (absolute inputs)
                given = {f"x_ref[{i + 1}]": x_ref[i] for i in range(n)}
                given.update({f"dx_ref[{i + 1}]": dx_ref[i] for i in range(n)})
                if reference is not None:  # the FMU makes its own x_ref from r and must ignore its x_ref inputs
                    r = rng.normal(size=m)
                    given.update({f"r[{j + 1}]": r[j] for j in range(m)})
                    x_ref, dx_ref = reference(r)
                if rng.random() < 0.3:  # near the surface, where sgn/sat and the fuzzy terms switch
                    x = x_ref + 1e-4 * rng.normal(size=n)
                fmu.set_values({**{f"x[{i + 1}]": x[i] for i in range(n)}, **given})
                got = fmu.get_values(names)
                law = oracle.control(model, x, x_ref, dx_ref, s_prev, v)
                expected = np.concatenate([getattr(law, name) for name in OUTPUTS])
                scale = output_scales(design, law, x, x_ref)
                worst = max(worst, float((np.abs(np.asarray(got) - expected) / scale).max()))
                fmu.call("doStep", k * h, h)
                s_prev, v = law.s, advance_twisting(model, v, law.s, h)
        finally:
            fmu.close()
    return CheckResult(f"law vs oracle (design {design.name})", worst <= TOLERANCE,
                       f"max |output_FMU - output_oracle| / its scale = {worst:.2e} over {samples} samples x 4 "
                       f"fuzzy modes (tolerance {TOLERANCE:g})")


def references(model, design: Design, h: float):
    """None for a design in [tracking] mode 'state'; else a function of r (m values) giving the oracle's (x_ref,
    dx_ref) at this controller sample and advancing it over the step h that follows: mode 'output' the
    equilibrium of r, dx_ref = 0; mode 'model' the oracle's reference model (x_m from 0, exact over h with r
    held)."""
    oracle = _oracle()
    if design.tracking_mode == "state":
        return None
    if design.tracking_mode == "output":
        return lambda r: (oracle.equilibrium_reference(model, r), np.zeros(design.n))
    ref_model = oracle.ReferenceModel(model, h)

    def step(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = ref_model.reference(r)
        ref_model.advance(r)
        return out
    return step


def advance_twisting(model, v: np.ndarray, s: np.ndarray, h: float) -> np.ndarray:
    """The super-twisting term after a step of h from s: v - h k2 sw(s) (the oracle's rule); v itself for any other
    law."""
    if model.switching != "super_twisting":
        return v
    return v - h * model.k2 * _oracle().reaching_direction(model, s)


def sample_by_sample(scenario: DesignScenario, dist: Path, controller: dict | None = None) -> tuple[float, float]:
    """Run the scenario on the FMUs in dist and return the largest relative difference of (the controller's u from
    the oracle's law at the loop's own state, the plant's next state from the oracle's exact step)."""
    oracle = _oracle()
    design = scenario.design
    overrides = {**scenario.raw.controller, **(controller or {})}
    rec = run_design_scenario(scenario, dist, controller)
    if not rec.complete:
        raise RuntimeError(rec.error)
    model = oracle_design(design, int(overrides.get("fuzzy_mode", {"none": 0, "tanh": 1, "gamma_delta": 2,
                                                                   "gamma": 3}[design.fuzzy_law])), overrides)
    times, signals = scenario.times(), scenario.signals(scenario.times())
    n, m, ratio = design.n, design.m, scenario.ratio
    T = scenario.raw.scenario.plant_step * ratio
    N = (len(times) - 1) // ratio
    x = np.column_stack([rec.columns[f"x[{i + 1}]"][::ratio][:N + 1] for i in range(n)])
    u = np.column_stack([rec.columns[f"u[{j + 1}]"][::ratio][:N] for j in range(m)])
    s = np.column_stack([rec.columns[f"s[{j + 1}]"][::ratio][:N] for j in range(m)])
    ref = np.column_stack([signals[f"x_ref[{i + 1}]"][::ratio][:N] for i in range(n)])
    dref = np.zeros((N, n))
    reference = references(model, design, T)
    if reference is not None:  # the oracle's x_ref, dx_ref of the scenario's r
        r = np.column_stack([signals[f"r[{j + 1}]"][::ratio][:N] for j in range(m)])
        ref, dref = (np.array(v) for v in zip(*(reference(r[k]) for k in range(N))))
    w = np.column_stack([signals[f"w[{i + 1}]"][::ratio][:N] for i in range(n)])
    A = scenario.A
    Phi, Gamma, _ = oracle.discretise(A, np.eye(n), T)
    x_scale, u_scale = np.abs(x).max(axis=0) + 1e-300, np.abs(u).max() + 1e-300
    worst_law = worst_step = 0.0
    v = np.zeros(m)
    for k in range(N):
        law = oracle.control(model, x[k], ref[k], dref[k], s[k - 1] if k > 0 else None, v)
        v = advance_twisting(model, v, s[k], T)
        worst_law = max(worst_law, float(np.abs(law.u - u[k]).max() / u_scale))
        # the deviation model about the operating point: x+ = x_op + Phi (x - x_op) + Gamma (B (u - u_op) + w)
        predicted = model.x_op + Phi @ (x[k] - model.x_op) + Gamma @ (scenario.B @ (u[k] - model.u_op) + w[k])
        worst_step = max(worst_step, float((np.abs(predicted - x[k + 1]) / x_scale).max()))
    return worst_law, worst_step


def _names_design(path: Path, design_file: Path) -> dict | None:
    """The TOML of the file at `path` if it is a design scenario whose [scenario] design is the file `design_file` (a
    path relative to the scenario), else None (also for a file that is not TOML or has no [scenario] design)."""
    import tomllib

    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    table = raw.get("scenario")
    named = table.get("design") if isinstance(table, dict) else None
    if not isinstance(named, str) or not named.endswith(".toml"):
        return None
    return raw if (path.parent / named).resolve() == design_file.resolve() else None


def design_scenarios_of(design: Design) -> tuple[list[DesignScenario], list[str]]:
    """The design scenarios the closed-loop check runs for `design`: those of designs/scenarios/ whose design has its
    name, then those in the folder of its design file that name that file; and the files left out because they run
    a plant FMU of their own ([plant] fmu; not loaded, so that an FMU not built yet is no error here)."""
    found: dict[Path, DesignScenario] = {}
    own_plant: list[str] = []
    for path in sorted(SCENARIOS.glob("*.toml")):
        scenario = load_design_scenario(path)
        if scenario.design.name == design.name:
            found[path.resolve()] = scenario
    for path in sorted(Path(design.path).parent.glob("*.toml")):
        raw = None if path.resolve() in found else _names_design(path, Path(design.path))
        if raw is None:
            continue
        plant = raw.get("plant")
        if isinstance(plant, dict) and "fmu" in plant:
            own_plant.append(path.name)
            continue
        found[path.resolve()] = load_design_scenario(path)
    return [sc for sc in found.values() if sc.plant_fmu is None], own_plant


def check_closed_loop(dist: Path, design: Design) -> CheckResult:
    """Every design scenario of this design (design_scenarios_of), with plain SMC and with the design's law, sample by
    sample."""
    scenarios, own_plant = design_scenarios_of(design)
    skipped = (f"; left out, running a plant FMU of their own: {', '.join(own_plant)}" if own_plant else "")
    if not scenarios:
        return CheckResult(f"closed loop vs oracle (design {design.name})", True,
                           f"no design scenario of design '{design.name}' in designs/scenarios/ or beside its file "
                           f"{design.path}: nothing to run" + skipped)
    worst, parts = 0.0, []
    for scenario in scenarios:
        for overrides in ({"fuzzy_mode": 0}, {}):
            law, step = sample_by_sample(scenario, dist, overrides)
            worst = max(worst, law, step)
            parts.append(f"{scenario.name}{' smc' if overrides else ''} {max(law, step):.1e}")
    return CheckResult(f"closed loop vs oracle (design {design.name})", worst <= TOLERANCE,
                       f"max relative difference, law and plant step, sample by sample = {worst:.2e} "
                       f"(tolerance {TOLERANCE:g}): " + ", ".join(parts) + skipped)


def run_design_acceptance(controller: Path, plant: Path, design_file: Path) -> list[CheckResult]:
    """The three checks of the module docstring (the loop checks run only if the contract holds)."""
    import shutil
    import tempfile

    design = load_design(design_file)
    results = [check_contract(Path(controller), Path(plant), design)]
    if not results[0].passed:
        return results + [CheckResult(name, False, "not run: the interface contract check failed")
                          for name in (f"law vs oracle (design {design.name})",
                                       f"closed loop vs oracle (design {design.name})")]
    results.append(check_law(Path(controller), design))
    stage = Path(tempfile.mkdtemp(prefix="fsmc-accept-design-"))
    try:  # the master's file names: dist/NAME.fmu and dist/NAME_plant.fmu
        shutil.copyfile(controller, stage / f"{design.name}.fmu")
        shutil.copyfile(plant, stage / f"{design.name}_plant.fmu")
        results.append(check_closed_loop(stage, design))
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return results
