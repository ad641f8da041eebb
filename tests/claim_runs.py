"""What the claims evaluation (harness.reproduction.claims.evaluate_all) reads, computed as `fsmc-harness validate` computes
it, and nothing else: every scenario run of validate (harness.reproduction.validate.run_keys: each paper scenario, parameter set
and controller, by the Python master, metrics by harness.analysis.metrics.compute_metrics) and the robustness sweep of the
FSMC for each parameter set (harness.analysis.sweep.run_sweep with the scenario's runs and seed, the native engine, as
validate runs it). Not computed: the SMC sweeps, figures, sensing table, design examples and acceptance checks,
which no claim reads. Used by the session fixture `claims_validation` (tests/conftest.py) and by
tests/test_claim_verdicts.py when it rewrites its table."""
from __future__ import annotations

from harness.reproduction import validate
from harness.simulation.excavator import ClosedLoop
from harness.analysis.metrics import compute_metrics
from harness.inputs.scenarios import load_scenario
from harness.analysis.sweep import run_sweep


def claims_validation_inputs() -> validate.Validation:
    """A Validation with metrics and frames of every run of validate.run_keys() and the sweeps (variant, "fsmc") of
    validate.SWEEP_SCENARIO; AssertionError naming the run if one does not complete (validate reports it as
    incomplete and evaluates no claim on it)."""
    val = validate.Validation()
    with ClosedLoop() as loop:
        for key in validate.run_keys():
            name, variant, controller = key
            result = loop.run(load_scenario(name), controller, controller_params=validate.VARIANTS[variant])
            assert result.complete, f"{name}/{variant}/{controller}: {result.error}"
            val.metrics[key] = compute_metrics(result.frame)
            val.frames[key] = result.frame
    scenario = load_scenario(validate.SWEEP_SCENARIO)
    for variant, params in validate.VARIANTS.items():
        val.sweeps[(variant, "fsmc")] = run_sweep(scenario, "fsmc", controller_params=params, progress=False,
                                                  label=variant)
    return val
