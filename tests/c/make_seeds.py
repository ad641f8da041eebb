#!/usr/bin/env python3
"""Write the seed corpus tests/c/corpus/<model>/ for fuzz_fmi.c (run once; the seeds are committed).

Each seed is a program in fuzz_fmi.c's encoding: an opcode byte (low 5 bits: the operation, bit 7: instance slot 1)
followed by the operation's argument bytes. The seeds reach every operation with plausible arguments, so that the
fuzzer starts from deep states (initialized instances, stepped models, saved and serialized states).
"""
from pathlib import Path

HERE = Path(__file__).resolve().parent

INST, FREE, SETUP, ENTER, EXIT, TERM, RESET = 0, 1, 2, 3, 4, 5, 6
SET_R, SET_I, GET_R, GET_I, BOOLSTR, STEP, STATE, DESER, STATUS, MISC, START, OTHER_STATE, ME, NULLC = (
    7, 9, 10, 12, 13, 14, 18, 22, 24, 25, 26, 27, 28, 31)
ME_MODELS = ("hydraulic_axis",)  # the models with Model Exchange: op 28 runs their ME functions
V_START, V_SCALED, V_NAN, V_ZERO, V_MAX = 13, 18, 4, 0, 7   # pick_value selectors
H_1MS, H_1US, H_10MS, H_1S, H_ZERO = 3, 0, 6, 8, 9          # pick_step selectors
T_NOW, T_OFF = 3, 0                                          # communication point selectors

N_VARS = {"fsmc": 30, "hydraulic_axis": 20, "axis_sensors": 21}
# Indices (in modelDescription.xml order) of each model's outputs and of one parameter the "errors" seed sets to 0.
OUTPUTS = {"fsmc": [6, 7, 8, 9, 10], "hydraulic_axis": [2, 3, 4, 5], "axis_sensors": [4, 5, 6, 7]}
PARAM = {"fsmc": 11 + 18, "hydraulic_axis": 11, "axis_sensors": 16}  # fuzzy_mode (Integer), M, M


def inst(slot=0, how=0, guid=0, flags=0):
    return [INST, slot, how, guid, flags]


def step(n, h=H_1MS):
    return [STEP, T_NOW, h] * n


def set_real(pairs, nulls=0):
    out = [SET_R, len(pairs), nulls]
    for var_index, value_sel, *extra in pairs:
        out += [var_index, value_sel, *extra]
    return out


def get_real(indices):
    return [GET_R, len(indices), 0, *indices]


def seeds(model):
    n = N_VARS[model]
    outputs = OUTPUTS[model]
    param = PARAM[model]
    loop = []
    for k in range(8):
        loop += set_real([(0, V_SCALED, (k * 37) % 256)]) + step(1)
    me = {}
    if model in ME_MODELS:  # an ME instance: event mode, continuous-time mode, states, derivatives, an event
        me["model_exchange"] = (inst(flags=1) + [START] + [ME, 7, 0] + [ME, 8, 0] + [ME, 0, 0, V_SCALED, 5]
                                + [ME, 1, 3, V_START, V_SCALED, 9, V_ZERO] + [ME, 2, 3] + [ME, 3, 2] + [ME, 9, 0]
                                + [ME, 6, 0] + [ME, 7, 0] + [ME, 4, 3] + [ME, 5, 3] + [STATE, 0, 0] + [ME, 2, 4])
    return me | {
        "basic": inst() + [START] + loop + get_real(outputs),
        "states": inst() + [START] + step(3) + [STATE, 0, 0] + [STATE, 3, 0, 0] + step(3)
        + [DESER, 0, 1, 0] + [STATE, 1, 1] + step(3) + get_real(outputs) + [STATE, 2, 1],
        "errors": inst() + set_real([(param, V_ZERO)]) + [START] + [STEP, T_NOW, H_ZERO] + step(1)
        + [RESET] + set_real([(n - 1, V_NAN)]) + [START] + step(2, H_10MS) + [GET_I, 1, 0, param]
        + [STATUS, 0, 0] + [MISC, 0, 0, 0, 1, 0, 1] + [BOOLSTR, 0, 0] + [TERM] + get_real(outputs) + [NULLC, 0],
        "forged": inst() + [START] + step(2) + [STATE, 0, 0] + [STATE, 3, 0, 0]
        + [DESER, 3, 1, 0, 0, 72, 2, 0xFF, 0xFF] + [DESER, 2, 1, 0, 1, 0, 1, 7, 2, 0, 3] + [DESER, 1, 1, 0, 50]
        + [DESER, 5, 2, 0, 16, *b"FMUSTATE", 1, 0, 0, 0, 0, 0, 0, 0] + [RESET] + [START] + step(2),
        "two_instances": inst(0) + inst(1) + [START, START | 0x80] + step(2) + [STEP | 0x80, T_NOW, H_1S]
        + [OTHER_STATE, 2] + [STATE | 0x80, 1, 2] + [STEP | 0x80, T_OFF, H_1US] + [STATE, 0, 3, STATE, 3, 3, 1]
        + [DESER | 0x80, 0, 0, 1] + [FREE | 0x80] + step(1),
    }


def main():
    for model in N_VARS:
        folder = HERE / "corpus" / model
        folder.mkdir(parents=True, exist_ok=True)
        for name, program in seeds(model).items():
            (folder / name).write_bytes(bytes(program))
            print(f"{folder.relative_to(HERE)}/{name}: {len(program)} bytes")


if __name__ == "__main__":
    main()
