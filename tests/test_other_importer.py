"""A second, independent FMI 2.0 co-simulation master: libcosim (Open Simulation Platform) through libcosimpy.

libcosim is C++ with its own FMU loader (FMI Library), its own SSP reader (boost::property_tree) and its own
fixed-step master (Jacobi: every FMU steps, then outputs are copied to inputs; before the first step the initial
outputs are propagated through the connections). This file runs in it

* each standalone FMU (plant: a valve-voltage step; controller: a measured ramp) and compares with
  fmpy.simulate_fmu;
* the closed loop assembled from the two standalone FMUs, compared with a replica of libcosim's coupling on
  fmpy's FMU2Slave, with the sequential master and with fmpy's SSP master;
* the SSP package itself (its free_motion_* variants: libcosim does not accept the default variant's system
  connectors), checking the parameter binding is applied and that it is the same loop.

The whole module is skipped, saying why, only when libcosimpy cannot be imported (pip install libcosimpy==0.0.6;
it ships manylinux x86_64 wheels with libcosim inside).
"""
from __future__ import annotations

import importlib.util
import shutil
import sys
import zipfile
from pathlib import Path
from types import ModuleType
from typing import Mapping

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.ssp.simulation import simulate_ssp
from fmu_helpers import Slave, load_packaging  # noqa: E402
from tools import missing

try:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    from libcosimpy.__about__ import __version__ as LIBCOSIMPY_VERSION
except ImportError as exc:  # pragma: no cover - depends on the environment
    missing(f"libcosimpy cannot be imported ({exc}); it is the second FMI master of these tests: "
            "`pip install libcosimpy==0.0.6` (requirements.txt)")

ROOT = Path(__file__).resolve().parents[1]
DIST = ROOT / "dist"
H = 1e-3
H_NS = 1_000_000  # libcosim counts time in integer nanoseconds
T = 2.0
N = int(round(T / H))
X0, X_REF = 0.144, 0.070
FEEDBACK = ("x", "v", "a")



pk = load_packaging()
log_output_level(CosimLogLevel.ERROR)


def test_libcosimpy_version_is_the_one_pinned() -> None:
    assert LIBCOSIMPY_VERSION == "0.0.6"


@pytest.fixture(scope="module")
def products(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The two FMUs of dist/, the SSP built from them, and the SSP extracted under ssp/."""
    out = tmp_path_factory.mktemp("other_importer")
    for name in (pk.CONTROLLER_FMU, pk.PLANT_FMU):
        shutil.copyfile(DIST / name, out / name)
    pk.build_ssp(out)
    with zipfile.ZipFile(out / pk.SSP_FILE) as archive:
        archive.extractall(out / "ssp")
    return out


# ------------------------------------------------------------------------------------------------ libcosim side


class Cosim:
    """A libcosim execution with name-based access to its slaves' variables and a time-series observer."""

    def __init__(self, execution: CosimExecution) -> None:
        self.execution = execution
        self.index = {info.name.decode(): info.index for info in execution.slave_infos()}
        self.refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
                     for name, i in self.index.items()}
        self.observer = CosimObserver.create_time_series()
        execution.add_observer(self.observer)
        self.manipulator = CosimManipulator.create_override()
        execution.add_manipulator(self.manipulator)

    @classmethod
    def from_fmus(cls, fmus: Mapping[str, Path]) -> "Cosim":
        execution = CosimExecution.from_step_size(H_NS)
        for name, path in fmus.items():
            execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name=name))
        return cls(execution)

    def connect(self, source: str, output: str, target: str, input_: str) -> None:
        status = self.execution.connect_real_variables(self.index[source], self.refs[source][output],
                                                       self.index[target], self.refs[target][input_])
        assert status == 0, f"libcosim refused {source}.{output} -> {target}.{input_}"

    def initial(self, slave: str, **values: float) -> None:
        for name, value in values.items():
            if name == "fuzzy_mode":
                assert self.execution.integer_initial_value(self.index[slave], self.refs[slave][name], int(value))
            else:
                assert self.execution.real_initial_value(self.index[slave], self.refs[slave][name], float(value))

    def observe(self, slave: str, name: str, kind: CosimVariableType = CosimVariableType.REAL) -> None:
        assert self.observer.start_time_series(self.index[slave], self.refs[slave][name], kind)

    def override(self, slave: str, **values: float) -> None:
        refs = [self.refs[slave][n] for n in values]
        assert self.manipulator.slave_real_values(self.index[slave], refs, list(values.values()))

    def samples(self, slave: str, name: str, count: int) -> np.ndarray:
        """Values after steps 1..count (libcosimpy 0.0.6 drops a sample when asked from step 0: it counts the
        step number 0 as an unfilled slot)."""
        _, steps, values = self.observer.time_series_real_samples(self.index[slave], self.refs[slave][name],
                                                                  from_step=1, sample_count=count)
        assert list(steps) == list(range(1, count + 1))
        return np.asarray(values)

    def integer_sample(self, slave: str, name: str) -> int:
        _, _, values = self.observer.time_series_integer_samples(self.index[slave], self.refs[slave][name],
                                                                 from_step=1, sample_count=1)
        return int(values[0])


def cosim_loop(cosim: Cosim, params: Mapping[str, float], steps: int = N) -> tuple[np.ndarray, int]:
    """Run a closed-loop execution; x at t_0..t_steps and the fuzzy_mode the controller actually used."""
    cosim.initial(pk.CONTROLLER, **params)
    cosim.observe(pk.PLANT, "x")
    cosim.observe(pk.CONTROLLER, "fuzzy_mode", CosimVariableType.INTEGER)
    assert cosim.execution.step(steps)
    return np.concatenate([[X0], cosim.samples(pk.PLANT, "x", steps)]), cosim.integer_sample(pk.CONTROLLER,
                                                                                              "fuzzy_mode")


def cosim_closed_loop_from_fmus(products: Path) -> Cosim:
    cosim = Cosim.from_fmus({pk.CONTROLLER: products / pk.CONTROLLER_FMU, pk.PLANT: products / pk.PLANT_FMU})
    for name in FEEDBACK:
        cosim.connect(pk.PLANT, name, pk.CONTROLLER, name)
    cosim.connect(pk.CONTROLLER, "u", pk.PLANT, "u")
    return cosim


# ------------------------------------------------------------------------------------------------ fmpy side


def fmpy_loop(products: Path, params: Mapping[str, float], coupling: str) -> np.ndarray:
    """x at t_0..t_N of the closed loop on fmpy's FMU2Slave.

    "jacobi_init": libcosim's coupling -- initial outputs propagated through the connections, then each step
    both FMUs step with the inputs of the previous transfer and the outputs are transferred after it (the plant
    gets, over [t_k, t_k+1], the u the controller computed from x_k-1; the first two steps get u(x_0)).
    "sequential": the controller's u(x_k) drives the plant over [t_k, t_k+1].
    """
    controller = Slave(products / pk.CONTROLLER_FMU, pk.CONTROLLER)
    plant = Slave(products / pk.PLANT_FMU, pk.PLANT)
    try:
        controller.set(**params)
        for slave in (controller, plant):
            slave.fmu.enterInitializationMode()
        y = plant.get(*FEEDBACK)
        controller.set(**dict(zip(FEEDBACK, y)))
        u = controller.get("u")[0]
        for slave in (controller, plant):
            slave.fmu.exitInitializationMode()
        x = np.empty(N + 1)
        x[0] = y[0]
        for k in range(N):
            t = k * H
            controller.set(**dict(zip(FEEDBACK, y)))
            if coupling == "sequential":
                u = controller.get("u")[0]
            plant.set(u=u)
            controller.fmu.doStep(t, H)
            plant.fmu.doStep(t, H)
            if coupling == "jacobi_init":
                u = controller.get("u")[0]
            y = plant.get(*FEEDBACK)
            x[k + 1] = y[0]
        return x
    finally:
        controller.close()
        plant.close()


def fmpy_ssp(products: Path, name: str, overrides: Mapping[str, float]) -> np.ndarray:
    """x at t_0..t_N from fmpy.ssp.simulate_ssp on the default variant (system inputs: the free-motion step)."""
    ssp = products / pk.SSP_FILE
    result = simulate_ssp(str(ssp), stop_time=T, step_size=H, parameter_set=pk.fmpy_parameter_set(ssp, name, overrides),
                          input={"x_ref": lambda t: X_REF, "v_ref": lambda t: 0.0, "a_ref": lambda t: 0.0,
                                 "F_ext": lambda t: 0.0})
    return np.concatenate([[X0], result["plant.x"][:N]])


# ------------------------------------------------------------------------------------------------ tests


def test_plant_alone_libcosim_vs_fmpy(products: Path) -> None:
    """Valve step -0.3 V -> +0.3 V at 0.25 s, no load. Measured: max |x_libcosim - x_fmpy| = 2.5e-16 m (the two
    masters pass the communication point as differently rounded doubles, k*1e6 ns vs t += h, and the plant's
    last integrator substep ends at t + h); the same holds for v and p_L to the last few ulps."""
    cosim = Cosim.from_fmus({pk.PLANT: products / pk.PLANT_FMU})
    for name in ("x", "v", "p_L"):
        cosim.observe(pk.PLANT, name)
    cosim.initial(pk.PLANT, u=-0.3)
    assert cosim.execution.step(250)
    cosim.override(pk.PLANT, u=0.3)
    assert cosim.execution.step(250)

    table = np.array([(0.0, -0.3), (0.25, -0.3), (0.25, 0.3), (0.5, 0.3)], dtype=[("time", "f8"), ("u", "f8")])
    reference = simulate_fmu(str(products / pk.PLANT_FMU), stop_time=0.5, step_size=H, output_interval=H,
                             input=table, output=["x", "v", "p_L"])
    for name, scale in (("x", 1.0), ("v", 1.0), ("p_L", 1e7)):
        ours = cosim.samples(pk.PLANT, name, 500)
        theirs = reference[name][1:]
        assert np.abs(ours - theirs).max() <= 1e-12 * scale, name
    x = cosim.samples(pk.PLANT, "x", 500)
    assert x[249] < X0 - 1e-3 and x[-1] > x[249] + 1e-3  # it did move both ways


def test_controller_alone_libcosim_vs_fmpy(products: Path) -> None:
    """The controller fed a measured ramp x: 0.144 -> 0.070 m in 1 s at -0.074 m/s (a = 0), x_ref = 0.070:
    u, u_eq, u_sw, u_fuzzy and s from libcosim equal fmpy.simulate_fmu's (measured: bit for bit)."""
    steps = 1000
    times = np.arange(steps + 1) * H
    ramp = X0 + (X_REF - X0) * times / (steps * H)
    outputs = ("u", "u_eq", "u_sw", "u_fuzzy", "s")
    cosim = Cosim.from_fmus({pk.CONTROLLER: products / pk.CONTROLLER_FMU})
    for name in outputs:
        cosim.observe(pk.CONTROLLER, name)
    cosim.initial(pk.CONTROLLER, x=ramp[0], v=-0.074)
    for k in range(steps):
        cosim.override(pk.CONTROLLER, x=float(ramp[k]), v=-0.074)
        assert cosim.execution.step(1)

    table = np.array([(t, x, -0.074) for t, x in zip(times, ramp)], dtype=[("time", "f8"), ("x", "f8"), ("v", "f8")])
    reference = simulate_fmu(str(products / pk.CONTROLLER_FMU), stop_time=steps * H, step_size=H,
                             output_interval=H, input=table, output=list(outputs))
    for name in outputs:
        ours = cosim.samples(pk.CONTROLLER, name, steps)
        # both record after the step to t_k+1 the outputs computed from the inputs applied at t_k
        assert np.array_equal(ours, reference[name][1:]), name
    assert np.ptp(cosim.samples(pk.CONTROLLER, "u", steps)) > 0.1


CASES = [("FSMC", {}), ("SMC", {}), ("SMC", {"phi_bl": 50.0})]


@pytest.mark.parametrize("name, overrides", CASES, ids=["FSMC", "SMC", "SMC-phi50"])
def test_closed_loop_libcosim_vs_fmpy(products: Path, name: str, overrides: Mapping[str, float]) -> None:
    """The closed loop assembled in libcosim from the two standalone FMUs.

    Measured (2 s, 1 ms, free-motion step): libcosim vs the replica of its coupling on fmpy: <= 7e-14 m (time
    rounding, see the plant test); libcosim vs fmpy's SSP master (also Jacobi, but zero-initialised connectors,
    so its loop starts two steps later): 0.42 mm (FSMC), 0.34 mm (SMC), 0.47 mm (SMC, phi_bl = 50); libcosim vs
    the sequential master: 0.142 m, 0.122 m (the paper's constants: the coupling decides the orbit at 1 ms) and
    0.89 mm (phi_bl = 50, well-posed).
    """
    params = {"fuzzy_mode": pk.PARAMETER_SETS[name]["fuzzy_mode"], **overrides}
    x_cosim, used_mode = cosim_loop(cosim_closed_loop_from_fmus(products), params)
    assert used_mode == params["fuzzy_mode"]
    x_replica = fmpy_loop(products, params, "jacobi_init")
    x_seq = fmpy_loop(products, params, "sequential")
    x_ssp = fmpy_ssp(products, name, overrides)
    assert np.abs(x_cosim - x_replica).max() < 1e-9
    assert 1e-4 < np.abs(x_cosim - x_ssp).max() < 1e-3  # two Jacobi masters: only the start differs
    to_sequential = np.abs(x_cosim - x_seq).max()
    if overrides:
        assert 5e-4 < to_sequential < 1.5e-3
        assert abs(x_cosim[-1] - X_REF) < 1e-3
    else:
        assert to_sequential > 0.1


@pytest.mark.parametrize("name, overrides", CASES, ids=["FSMC", "SMC", "SMC-phi50"])
def test_ssp_package_in_libcosim(products: Path, name: str, overrides: Mapping[str, float]) -> None:
    """libcosim loads the SSP's free_motion_<name>.ssd (FMUs and SSV from the package's resources/), applies the
    bound parameter set (fuzzy_mode read back from the running controller) and gives the same trajectory as the
    loop it was given by hand, bit for bit; an initial value set after loading overrides the SSV (phi_bl)."""
    ssd = products / "ssp" / f"free_motion_{name}.ssd"
    x_ssp, used_mode = cosim_loop(Cosim(CosimExecution.from_ssp_file(str(ssd))), overrides)
    assert used_mode == pk.PARAMETER_SETS[name]["fuzzy_mode"]
    params = {"fuzzy_mode": used_mode, **overrides}
    x_hand, _ = cosim_loop(cosim_closed_loop_from_fmus(products), params)
    assert np.array_equal(x_ssp, x_hand)


def test_libcosim_rejects_the_default_variant(products: Path) -> None:
    """Why the package has free_motion_* variants: libcosim's SSP reader requires a startElement and an endElement
    on every connection, so the default variant's system inputs/outputs make it refuse the file."""
    with pytest.raises(AssertionError):
        CosimExecution.from_ssp_file(str(products / "ssp" / "SystemStructure.ssd"))
