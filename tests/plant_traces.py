"""Deterministic plant traces for the valve-stage regression test (tests/test_valve_stage.py): the hydraulic_axis
FMU open loop (a chattering valve voltage and a varying load; a drive into the upper end stop) and closed loop with
the fsmc FMU on the paper's free-motion step 0.144 -> 0.070 m (FSMC at 1 ms, SMC at 10 ms).

    python tests/plant_traces.py --record     # writes tests/reference/plant_traces.json from dist/ as built now

The recorded file holds, per case, every row (x, v, a, p_L after each step) as hex floats (exact), one row per line,
and the SHA-256 of their little-endian float64 bit patterns; and, once for the file, the compiler and C library the
FMUs were built and run with (`recorded_with`: the first line of `cc --version` and of `ldd --version`, the build
flags). The test compares each value to within ULPS units in the last place of that output's largest magnitude in
the case (a per-value ulp would mean nothing where v and a cross zero or rest at 0 on the end stop): a different
compiler or libm may move the last bits, while a change of the plant's numerics moves them by far more.

The traces were first recorded with the plant as it was before the optional servo-valve stage existed, so that
valve_wn = 0 can be checked to be that model; they were stored as digests then, and the values stored now have
those digests (the same bits).
"""
from __future__ import annotations

import hashlib
import json
import math
import platform
import shlex
import struct
import subprocess
import sys
from pathlib import Path
from typing import Callable

from fmu_helpers import FMUInstance

REFERENCE = Path(__file__).resolve().parent / "reference" / "plant_traces.json"
PLANT_OUTPUTS = ("x", "v", "a", "p_L")
#: The tolerance of the comparison: this many units in the last place of each output's largest |value| in the case.
ULPS = 4
Rows = list[tuple[float, ...]]


def open_loop(u: Callable[[int], float], f_ext: Callable[[int], float], steps: int, h: float,
              params: dict[str, float]) -> Rows:
    """The plant alone under u(k), F_ext(k): its outputs after each step."""
    rows = []
    with FMUInstance("hydraulic_axis") as plant:
        plant.initialize(params)
        for k in range(steps):
            plant.set(u=u(k), F_ext=f_ext(k))
            plant.do_step(h)
            rows.append(tuple(plant.get_many(PLANT_OUTPUTS)))
    return rows


def closed_loop(controller: dict[str, float], steps: int, h: float, params: dict[str, float],
                sensors: dict[str, float] | None = None, ratio: int = 1) -> Rows:
    """fsmc and the plant, sampled every ratio plant steps of h; the plant's outputs after each plant step.

    Without sensors the controller sees the plant's x, v, a at each sample. With sensors (start values of
    axis_sensors.fmu, stepped at the controller period) the order at a sample t_n is: read the plant's x, v, a, p_L;
    set them as the sensor block's inputs and read x_meas, v_est, a_est (so delay_samples = 0 means the controller
    sees this sample); set those as the controller's x, v, a and read u; step the sensors and the controller by
    ratio*h; set the plant's u (held until the next sample) and step the plant ratio times."""
    rows = []
    with FMUInstance("hydraulic_axis") as plant, FMUInstance("fsmc") as law, \
            FMUInstance("axis_sensors") as block:
        plant.initialize(params)
        law.initialize(controller)
        block.initialize(sensors or {})
        for _ in range(steps):
            x, v, a, p_L = plant.get_many(PLANT_OUTPUTS)
            if sensors is not None:
                block.set(x=x, v=v, a=a, p_L=p_L)
                x, v, a = block.get_many(("x_meas", "v_est", "a_est"))
            law.set(x=x, v=v, a=a)
            u = law.get("u")
            law.do_step(ratio * h)
            if sensors is not None:
                block.do_step(ratio * h)
            plant.set(u=u)
            for _ in range(ratio):
                plant.do_step(h)
                rows.append(tuple(plant.get_many(PLANT_OUTPUTS)))
    return rows


def cases(params: dict[str, float] | None = None) -> dict[str, Rows]:
    """Every case, with extra plant start values (e.g. the valve's) added to each."""
    extra = dict(params or {})
    return {
        "open_loop_chattering_1ms": open_loop(lambda k: 0.15 * math.sin(2 * math.pi * k * 1e-3) + 0.1 * (-1.0) ** k,
                                              lambda k: 1500.0 + 1000.0 * math.sin(3e-3 * k), 2000, 1e-3,
                                              {"x0": 0.2, **extra}),
        "open_loop_end_stop_1ms": open_loop(lambda k: 2.0 if k < 400 else -0.5, lambda k: 0.0, 700, 1e-3,
                                            {"x0": 0.35, **extra}),
        "free_motion_fsmc_1ms": closed_loop({"fuzzy_mode": 1}, 1500, 1e-3, extra),
        "free_motion_smc_10ms": closed_loop({"fuzzy_mode": 0}, 300, 1e-2, extra),
    }


def digest(rows: Rows) -> str:
    """SHA-256 of the rows' little-endian float64 bit patterns, row after row."""
    return hashlib.sha256(b"".join(struct.pack(f"<{len(r)}d", *r) for r in rows)).hexdigest()


def encode(rows: Rows) -> list[str]:
    """Each row as one line of space-separated hex floats (float.hex: exact, and compact enough)."""
    return [" ".join(v.hex() for v in row) for row in rows]


def decode(lines: list[str]) -> Rows:
    """The rows back from encode()'s lines."""
    return [tuple(float.fromhex(v) for v in line.split()) for line in lines]


def ulp(value: float) -> float:
    """The spacing of doubles at |value| (math.ulp)."""
    return math.ulp(abs(value))


def differences(rows: Rows, reference: Rows) -> list[tuple[float, int, str, float, float]]:
    """Per output, the largest |rows - reference| in units of ulp(max |reference| of that output): a list of
    (that number of ulp, row index, output name, value, reference value), one per output."""
    worst = []
    for column, name in enumerate(PLANT_OUTPUTS):
        unit = ulp(max(abs(r[column]) for r in reference))
        ulps, k = max((abs(row[column] - ref[column]) / unit, k) for k, (row, ref) in enumerate(zip(rows, reference)))
        worst.append((ulps, k, name, rows[k][column], reference[k][column]))
    return worst


def first_line(command: list[str]) -> str:
    """The first line a command prints, or why there is none."""
    try:
        out = subprocess.run(command, capture_output=True, text=True, timeout=30)
    except OSError as exc:
        return f"({shlex.join(command)}: {exc})"
    text = (out.stdout or out.stderr).strip()
    return text.splitlines()[0] if text else f"({shlex.join(command)} printed nothing)"


def toolchain() -> dict[str, str]:
    """What the traces depend on besides the sources: the compiler build_fmu.py uses, its flags, the C library."""
    import build_fmu

    compiler = build_fmu.find_compiler()
    return {"compiler": first_line([*compiler, "--version"]), "compiler_command": shlex.join(compiler),
            "cflags": " ".join(build_fmu.CFLAGS), "libc_and_libm": first_line(["ldd", "--version"]),
            "machine": f"{platform.system()} {platform.machine()}"}


def record(path: Path = REFERENCE) -> None:
    """Write every case, with the toolchain, to path."""
    traces = {name: {"rows": len(rows), "sha256": digest(rows), "outputs": list(PLANT_OUTPUTS),
                     "values": encode(rows)} for name, rows in cases().items()}
    document = {"about": "tests/plant_traces.py: the plant's outputs after each step, hex floats; compared to "
                         f"within {ULPS} ulp of each output's largest magnitude",
                "recorded_with": toolchain(), "ulps": ULPS, "cases": traces}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        print("usage: python tests/plant_traces.py --record", file=sys.stderr)
        sys.exit(2)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # build_fmu, for the toolchain
    record()
    print(f"wrote {REFERENCE}")
