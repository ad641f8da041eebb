"""FMU state: fmi2GetFMUstate/fmi2SetFMUstate and (de)serialization reproduce trajectories bit for bit, in the same
instance and in a fresh one; truncated, corrupted and foreign serialized states are rejected with fmi2Error."""
from __future__ import annotations

import math
import struct
import zlib
from typing import Callable

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime

from fmu_helpers import FMI2_ERROR, FMU_NAMES, FMUInstance

STEP = 1e-3
WARMUP = 150  # steps before the snapshot
CONTINUE = 250  # steps compared after it
SER_GUID_OFFSET, SER_GUID_LEN = 16, 40  # serialized layout documented in fmu_glue.c

Trajectory = list[tuple[float, ...]]


def fsmc_inputs(k: int) -> dict[str, float]:
    """A deterministic, non-trivial input sequence for the controller (a decaying oscillation around x_ref)."""
    t = k * STEP
    return {"x_ref": 0.07, "v_ref": 0.0, "a_ref": 0.0,
            "x": 0.07 + 0.074 * math.exp(-3 * t) * math.cos(25 * t),
            "v": -0.074 * math.exp(-3 * t) * 25 * math.sin(25 * t) + 1e-3 * math.sin(400 * t),
            "a": -46.0 * math.exp(-3 * t) * math.cos(25 * t) + 0.5 * math.sin(900 * t)}


def plant_inputs(k: int) -> dict[str, float]:
    """A chattering valve voltage around a sine, and a varying load."""
    t = k * STEP
    return {"u": 0.15 * math.sin(2 * math.pi * t) + 0.1 * (-1.0) ** k, "F_ext": 1500.0 + 1000.0 * math.sin(3 * t)}


def design_controller_inputs(k: int) -> dict[str, float]:
    """The controller inputs of fsmc_inputs in the excavator design's coordinates (x = (x, v, a))."""
    fsmc = fsmc_inputs(k)
    return {"x[1]": fsmc["x"], "x[2]": fsmc["v"], "x[3]": fsmc["a"], "x_ref[1]": fsmc["x_ref"]}


def design_plant_inputs(k: int) -> dict[str, float]:
    """A chattering input and a varying disturbance for the excavator design's linear plant."""
    t = k * STEP
    return {"u[1]": 1e-6 * math.sin(2 * math.pi * t) + 1e-7 * (-1.0) ** k, "w[3]": 0.1 * math.sin(3 * t)}


def load_frequency_inputs(k: int) -> dict[str, float]:
    """A chattering load-reference setting around a sine and a load step, for the load-frequency plant (whose
    rate limit and backlash, both on by default, carry memory across steps)."""
    t = k * STEP
    return {"dP_ref": 0.05 * math.sin(2 * math.pi * t) + 0.01 * (-1.0) ** k, "dP_L": 0.1 if k >= 20 else 0.0}


def sensor_inputs(k: int) -> dict[str, float]:
    """A moving piston and a varying load pressure for the sensor block."""
    t = k * STEP
    return {"x": 0.2 + 0.05 * math.sin(3 * t) + 2e-4 * math.sin(700 * t), "v": 0.15 * math.cos(3 * t),
            "a": -0.45 * math.sin(3 * t), "p_L": 2e5 + 1e6 * math.sin(5 * t)}


DRIVERS: dict[str, tuple[dict[str, float], Callable[[int], dict[str, float]], tuple[str, ...]]] = {
    # name: (start values, inputs at step k, outputs to record)
    "fsmc": ({"fuzzy_mode": 2, "phi_bl": 0.0}, fsmc_inputs, ("u", "u_eq", "u_sw", "u_fuzzy", "s")),
    "hydraulic_axis": ({"x0": 0.2}, plant_inputs, ("x", "v", "p_L", "a")),
    "excavator": ({"fuzzy_mode": 2}, design_controller_inputs,
                  ("u[1]", "u_eq[1]", "u_sw[1]", "u_fuzzy[1]", "s[1]", "phi[1]")),
    "excavator_plant": ({"x0[1]": 0.2}, design_plant_inputs, ("x[1]", "x[2]", "x[3]", "dx[3]")),
    # the sensor block with every kind of memory: observer, noise generator, delay line
    "axis_sensors": ({"estimator": 3, "x_resolution": 1e-4, "p_noise_std": 2e4, "p_resolution": 100.0,
                      "delay_samples": 2, "seed": 11}, sensor_inputs, ("x_meas", "v_est", "a_est", "p_L_meas")),
    "load_frequency_area": ({"backlash": 0.002}, load_frequency_inputs,
                            ("d_omega", "dP_m", "dP_V", "int_d_omega", "P_V_t")),
}


def run(fmu: FMUInstance, name: str, first: int, count: int) -> Trajectory:
    """Steps first .. first+count-1: set inputs, read outputs, doStep; then read the outputs after the step."""
    _, inputs, outputs = DRIVERS[name]
    traj: Trajectory = []
    for k in range(first, first + count):
        fmu.set(**inputs(k))
        before = tuple(fmu.get_many(outputs))
        fmu.do_step(STEP)
        traj.append(before + tuple(fmu.get_many(outputs)))
    return traj


def bits(traj: Trajectory) -> bytes:
    """The exact IEEE-754 bit patterns of a trajectory."""
    return b"".join(struct.pack(f"<{len(row)}d", *row) for row in traj)


def assert_bit_identical(a: Trajectory, b: Trajectory) -> None:
    """Equal with ==, and equal bit patterns (distinguishes -0.0 from 0.0)."""
    assert len(a) == len(b) > 0
    assert a == b, "trajectories differ"
    assert bits(a) == bits(b), "trajectories differ in their bit patterns"


def started(name: str) -> FMUInstance:
    """A fresh, initialized instance advanced by WARMUP steps."""
    start, _, _ = DRIVERS[name]
    fmu = FMUInstance(name, logging_on=False).initialize(start)
    run(fmu, name, 0, WARMUP)
    return fmu


def snapshot_time() -> float:
    """The FMU time after WARMUP steps (accumulated as the FMU accumulates it)."""
    t = 0.0
    for _ in range(WARMUP):
        t = t + STEP
    return t


@pytest.fixture(params=list(DRIVERS))  # the models and the excavator design's two FMUs (one template each)
def name(request: pytest.FixtureRequest) -> str:
    """Each FMU."""
    return request.param


def test_get_set_state_rewinds_bit_for_bit(name: str) -> None:
    """getFMUstate, continue, setFMUstate, continue again: the same trajectory, bit for bit; also after
    changing a tunable parameter in between (the state includes the parameters)."""
    with started(name) as fmu:
        state = fmu.slave.getFMUstate()
        t_snap = fmu.time
        first = run(fmu, name, WARMUP, CONTINUE)
        assert len(set(first)) > CONTINUE // 2, "the trajectory must not be constant"
        fmu.slave.setFMUstate(state)
        assert fmu.slave.getRealStatus(fmi2LastSuccessfulTime) == t_snap
        fmu.time = t_snap
        assert_bit_identical(first, run(fmu, name, WARMUP, CONTINUE))
        # a tunable change after the snapshot is undone by restoring it
        if name == "fsmc":
            fmu.slave.setFMUstate(state)
            fmu.time = t_snap
            fmu.set(fuzzy_mode=0, u_Fm=0.1)
            changed = run(fmu, name, WARMUP, CONTINUE)
            assert changed != first
            fmu.slave.setFMUstate(state)
            fmu.time = t_snap
            assert fmu.get("fuzzy_mode") == 2
            assert_bit_identical(first, run(fmu, name, WARMUP, CONTINUE))
        fmu.slave.freeFMUstate(state)
        assert not fmu.errors(), fmu.errors()


def test_serialized_state_rewinds_same_instance(name: str) -> None:
    """serialize -> deserialize -> setFMUstate in the same instance reproduces the trajectory bit for bit."""
    with started(name) as fmu:
        state = fmu.slave.getFMUstate()
        t_snap = fmu.time
        blob = fmu.slave.serializeFMUstate(state)
        fmu.slave.freeFMUstate(state)
        first = run(fmu, name, WARMUP, CONTINUE)
        restored = fmu.slave.deSerializeFMUstate(blob)
        assert fmu.slave.serializeFMUstate(restored) == blob, "deserialize + serialize must be the identity"
        fmu.slave.setFMUstate(restored)
        fmu.slave.freeFMUstate(restored)
        fmu.time = t_snap
        assert_bit_identical(first, run(fmu, name, WARMUP, CONTINUE))
        assert not fmu.errors()


def test_serialized_state_restores_into_fresh_instance(name: str) -> None:
    """A state serialized by one instance (then freed) and deserialized into a freshly instantiated one continues
    exactly like the original; the reference run is an uninterrupted instance."""
    reference = started(name)
    reference_traj = run(reference, name, WARMUP, CONTINUE)
    reference.free()

    original = started(name)
    state = original.slave.getFMUstate()
    blob = original.slave.serializeFMUstate(state)
    original.slave.freeFMUstate(state)
    original.free()

    with FMUInstance(name, instance_name="fresh") as fresh:  # only instantiated: no setup, no initialization
        restored = fresh.slave.deSerializeFMUstate(blob)
        fresh.slave.setFMUstate(restored)
        fresh.slave.freeFMUstate(restored)
        fresh.time = snapshot_time()
        assert fresh.slave.getRealStatus(fmi2LastSuccessfulTime) == fresh.time
        assert_bit_identical(reference_traj, run(fresh, name, WARMUP, CONTINUE))
        assert not fresh.errors()


def serialized(name: str) -> bytes:
    """A serialized state of an initialized, stepped instance of one FMU."""
    with started(name) as fmu:
        state = fmu.slave.getFMUstate()
        blob = fmu.slave.serializeFMUstate(state)
        fmu.slave.freeFMUstate(state)
    return blob


def flip(blob: bytes, offset: int) -> bytes:
    """blob with all bits of one byte inverted."""
    data = bytearray(blob)
    data[offset] ^= 0xFF
    return bytes(data)


def forged_guid(blob: bytes, other: bytes) -> bytes:
    """blob carrying other's GUID, with a valid CRC-32 recomputed: only the GUID check can reject it."""
    data = bytearray(blob)
    data[SER_GUID_OFFSET:SER_GUID_OFFSET + SER_GUID_LEN] = other[SER_GUID_OFFSET:SER_GUID_OFFSET + SER_GUID_LEN]
    data[-4:] = struct.pack("<I", zlib.crc32(bytes(data[:-4])))
    return bytes(data)


def bad_buffers(name: str) -> dict[str, bytes]:
    """Truncated, extended, corrupted (one byte flipped in each region) and foreign buffers."""
    own = serialized(name)
    other = serialized(next(n for n in FMU_NAMES if n != name))
    assert len(own) != len(other) or own[16:56] != other[16:56]
    n = len(own)
    cases = {
        "truncated_by_1": own[:-1],
        "truncated_to_header": own[:96],
        "extended_by_1": own + b"\0",
        "foreign": other,
        "foreign_guid_valid_crc": forged_guid(own, other),
    }
    for label, offset in {"magic": 0, "version": 8, "guid": 20, "mode": 68, "time": 75, "data_first": 96,
                          "data_middle": 96 + (n - 100) // 2, "data_last": n - 5, "crc": n - 1}.items():
        cases[f"flipped_{label}"] = flip(own, offset)
    # the CRC really is CRC-32/IEEE over everything before it: the forged case above relies on it
    assert struct.unpack("<I", own[-4:])[0] == zlib.crc32(own[:-4])
    return cases


@pytest.mark.parametrize("case", ["truncated_by_1", "truncated_to_header", "extended_by_1", "foreign",
                                  "foreign_guid_valid_crc", "flipped_magic", "flipped_version", "flipped_guid",
                                  "flipped_mode", "flipped_time", "flipped_data_first", "flipped_data_middle",
                                  "flipped_data_last", "flipped_crc"])
def test_bad_serialized_state_is_rejected(name: str, case: str) -> None:
    """fmi2DeSerializeFMUstate returns fmi2Error (fmpy raises FMICallException) and logs why."""
    blob = bad_buffers(name)[case]
    with started(name) as fmu:
        before = len(fmu.messages)
        with pytest.raises(FMICallException) as info:
            fmu.slave.deSerializeFMUstate(blob)
        assert info.value.status == FMI2_ERROR
        assert info.value.function == "fmi2DeSerializeFMUstate"
        logged = [m for m in fmu.messages[before:] if m.status == FMI2_ERROR]
        assert logged, "the rejection must be logged"
        assert "fmi2DeSerializeFMUstate" in logged[0].message and logged[0].category == "logStatusError"
        assert logged[0].instance == name
        if case == "foreign_guid_valid_crc":  # only the GUID check can catch this one
            assert "GUID" in logged[0].message


def test_good_buffer_still_accepted_after_checks(name: str) -> None:
    """Control for the rejection tests: the unmodified buffer is accepted by a fresh initialized instance."""
    blob = serialized(name)
    with started(name) as fmu:
        state = fmu.slave.deSerializeFMUstate(blob)
        fmu.slave.setFMUstate(state)
        fmu.slave.freeFMUstate(state)
        values = np.array(fmu.get_many(DRIVERS[name][2]))
        assert np.isfinite(values).all()
        assert not fmu.errors()
