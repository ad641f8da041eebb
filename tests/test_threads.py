"""Many instances of both FMUs run at once in several Python threads (fmpy's ctypes calls release the GIL, so the C
code really runs concurrently) and give bit-identical results to running them one at a time."""
from __future__ import annotations

import math
import struct
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import pytest

from fmu_helpers import FMUInstance

STEP = 1e-3  # open loop
N_STEPS = 800
CL_STEP = 1e-4  # closed loop: at 1 ms the sampled law only chatters in place, a poor concurrency workload
CL_STEPS = 1500
N_PAIRS = 8

Rows = list[tuple[float, ...]]


def closed_loop(index: int, barrier: threading.Barrier | None = None) -> tuple[Rows, list[str]]:
    """Controller + plant pair `index`: the paper's step from x0 = 0.144 m to a pair-specific x_ref, a different
    fuzzy_mode and load per pair. Returns (u, s, x, v, p_L, a) per step and the instance names seen by the
    loggers."""
    x_ref = 0.070 + 0.02 * index
    load = 500.0 * index
    ctrl = FMUInstance("fsmc", instance_name=f"fsmc_{index}", logging_on=True)
    plant = FMUInstance("hydraulic_axis", instance_name=f"plant_{index}", logging_on=True)
    try:
        ctrl.initialize({"fuzzy_mode": index % 4, "phi_bl": 0.0 if index < 4 else 0.2, "x_ref": x_ref})
        plant.initialize({"F_ext": load})
        if barrier is not None:
            barrier.wait(timeout=30)
        rows: Rows = []
        for _ in range(CL_STEPS):
            x, v, a, p_l = plant.get_many(("x", "v", "a", "p_L"))
            ctrl.set(x_ref=x_ref, v_ref=0.0, a_ref=0.0, x=x, v=v, a=a)
            u, s = ctrl.get_many(("u", "s"))
            plant.set(u=u, F_ext=load)
            plant.do_step(CL_STEP)
            ctrl.do_step(CL_STEP)
            rows.append((u, s, x, v, p_l, a))
        assert not ctrl.errors() and not plant.errors()
        names = sorted({m.instance for m in ctrl.messages + plant.messages})
        return rows, names
    finally:
        ctrl.free()
        plant.free()


def open_loop(index: int, barrier: threading.Barrier | None = None) -> tuple[Rows, list[str]]:
    """A plant alone with an instance-specific chattering sine valve voltage."""
    plant = FMUInstance("hydraulic_axis", instance_name=f"open_{index}", logging_on=True)
    try:
        plant.initialize({"x0": 0.1 + 0.02 * index})
        if barrier is not None:
            barrier.wait(timeout=30)
        rows: Rows = []
        for k in range(N_STEPS):
            t = k * STEP
            plant.set(u=0.1 * math.sin(2 * math.pi * (1 + index) * t) + 0.05 * (-1.0) ** k)
            plant.do_step(STEP)
            rows.append(tuple(plant.get_many(("x", "v", "p_L", "a"))))
        assert not plant.errors()
        return rows, sorted({m.instance for m in plant.messages})
    finally:
        plant.free()


def bits(rows: Rows) -> bytes:
    """The exact bit patterns of a run."""
    return b"".join(struct.pack(f"<{len(r)}d", *r) for r in rows)


@pytest.mark.parametrize("scenario, count, workers", [(closed_loop, N_PAIRS, N_PAIRS), (open_loop, 8, 4)],
                         ids=["closed_loop_8_pairs_8_threads", "open_loop_8_plants_4_threads"])
def test_threads_bit_identical_to_sequential(scenario: Callable[..., tuple[Rows, list[str]]], count: int,
                                             workers: int) -> None:
    """Run every instance one at a time, then all at once in threads: results equal bit for bit; each instance's
    logger only ever saw its own instance name; and the instances really differ from one another."""
    sequential = [scenario(i) for i in range(count)]
    barrier = threading.Barrier(min(count, workers))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(scenario, i, barrier if i < workers else None) for i in range(count)]
        threaded = [f.result(timeout=120) for f in futures]
    for i, ((rows_seq, names_seq), (rows_thr, names_thr)) in enumerate(zip(sequential, threaded)):
        assert len(rows_thr) == len(rows_seq) > 0
        assert rows_thr == rows_seq and bits(rows_thr) == bits(rows_seq), f"instance {i} differs under threads"
        assert names_thr == names_seq and len(names_thr) >= 1
        assert all(str(i) in n for n in names_thr), names_thr
    assert len({bits(rows) for rows, _ in sequential}) == count, "instances must produce distinct runs"
    for rows, _ in sequential:  # a non-trivial workload: the piston moves and the voltage varies
        assert max(r[2] for r in rows) - min(r[2] for r in rows) > 5e-5
        assert len({r[0] for r in rows}) > len(rows) // 2
    assert all(math.isfinite(value) for rows, _ in threaded for row in rows for value in row)
