/* The closed loop controller -> plant in C, through the FMI 2.0 API of two FMU binaries, for comparing platforms:
 * the same program runs natively against binaries/linux64/<id>.so and, cross-compiled with MinGW-w64, under Wine
 * against binaries/win64/<id>.dll (tests/test_win64.py).
 *
 *   closed_loop CTRL_LIB CTRL_GUID PLANT_LIB PLANT_GUID --wire VRS --ref XR,VR,AR --steps N --h H
 *               [--c VR=VALUE]... [--ci VR=VALUE]... [--p VR=VALUE]... [--save K FILE | --restore FILE]
 *
 * --wire lists 11 value references: plant x, v, a; controller x_ref, v_ref, a_ref, x, v, a; controller u; plant u.
 * --c / --ci / --p set a controller Real / controller Integer / plant Real start value before initialization.
 * The master is the harness's (harness/simulation/excavator.py): at each communication point t_k = k h the plant outputs x, v, a
 * and the constant reference go to the controller, its u to the plant, then both step by h.
 * --save K FILE: after the outputs at t_K are printed, both FMU states are serialized into FILE (and the run goes
 * on). --restore FILE: after initialization both states are deserialized from FILE and the run continues at step K.
 * Output: one line "k x v a u" per communication point, every number with 17 significant digits.
 * Exit status 0 if every FMI call returned fmi2OK, 1 otherwise (the failing call is printed on stderr).
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynlib.h"
#include "fmi2FunctionTypes.h"

typedef struct {
    DynLib lib;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2GetRealTYPE *GetReal;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2DoStepTYPE *DoStep;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2Component c;
} Fmu;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s %d %s] %s\n", name, (int)status, category, message);
}

static int must(fmi2Status status, const char *what) {
    if (status == fmi2OK) return 1;
    fprintf(stderr, "closed_loop: %s returned status %d\n", what, (int)status);
    exit(1);
}

#define LOAD(fmu, fn)                                                                               \
    if (dynlib_symbol((fmu)->lib, "fmi2" #fn, (void *)&(fmu)->fn, sizeof (fmu)->fn) == NULL) {     \
        fprintf(stderr, "closed_loop: fmi2%s not found in %s\n", #fn, path);                        \
        exit(1);                                                                                    \
    }

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void load(Fmu *fmu, const char *path, const char *guid, const char *name) {
    char err[64];
    memset(fmu, 0, sizeof *fmu);
    fmu->lib = dynlib_open(path);
    if (fmu->lib == NULL) {
        fprintf(stderr, "closed_loop: cannot load %s: %s\n", path, dynlib_error(err));
        exit(1);
    }
    LOAD(fmu, Instantiate) LOAD(fmu, FreeInstance) LOAD(fmu, SetupExperiment) LOAD(fmu, EnterInitializationMode)
    LOAD(fmu, ExitInitializationMode) LOAD(fmu, GetReal) LOAD(fmu, SetReal) LOAD(fmu, SetInteger) LOAD(fmu, DoStep)
    LOAD(fmu, GetFMUstate) LOAD(fmu, SetFMUstate) LOAD(fmu, FreeFMUstate) LOAD(fmu, SerializedFMUstateSize)
    LOAD(fmu, SerializeFMUstate) LOAD(fmu, DeSerializeFMUstate)
    fmu->c = fmu->Instantiate(name, fmi2CoSimulation, guid, "", &callbacks, fmi2False, fmi2False);
    if (fmu->c == NULL) {
        fprintf(stderr, "closed_loop: fmi2Instantiate of %s failed\n", path);
        exit(1);
    }
}

/* Parses "VR=VALUE". */
static void assignment(const char *text, fmi2ValueReference *vr, double *value) {
    char *end;
    *vr = (fmi2ValueReference)strtoul(text, &end, 10);
    if (*end != '=') {
        fprintf(stderr, "closed_loop: expected VR=VALUE, got %s\n", text);
        exit(2);
    }
    *value = strtod(end + 1, NULL);
}

/* Parses n comma-separated numbers. */
static void numbers(const char *text, double *out, int n) {
    int k;
    char *end;
    for (k = 0; k < n; k++) {
        out[k] = strtod(text, &end);
        if (end == text || (k < n - 1 && *end != ',')) {
            fprintf(stderr, "closed_loop: expected %d comma-separated numbers, got %s\n", n, text);
            exit(2);
        }
        text = end + 1;
    }
}

static void write_state(FILE *f, Fmu *fmu) {
    fmi2FMUstate state = NULL;
    size_t size;
    unsigned char *buf;
    uint32_t n;
    must(fmu->GetFMUstate(fmu->c, &state), "fmi2GetFMUstate");
    must(fmu->SerializedFMUstateSize(fmu->c, state, &size), "fmi2SerializedFMUstateSize");
    buf = (unsigned char *)malloc(size);
    if (buf == NULL) exit(1);
    must(fmu->SerializeFMUstate(fmu->c, state, (fmi2Byte *)buf, size), "fmi2SerializeFMUstate");
    n = (uint32_t)size;
    fwrite(&n, sizeof n, 1, f);
    fwrite(buf, 1, size, f);
    free(buf);
    must(fmu->FreeFMUstate(fmu->c, &state), "fmi2FreeFMUstate");
}

static void read_state(FILE *f, Fmu *fmu) {
    fmi2FMUstate state = NULL;
    unsigned char *buf;
    uint32_t n;
    if (fread(&n, sizeof n, 1, f) != 1 || n > (1u << 20)) exit(1);
    buf = (unsigned char *)malloc(n);
    if (buf == NULL || fread(buf, 1, n, f) != n) exit(1);
    must(fmu->DeSerializeFMUstate(fmu->c, (const fmi2Byte *)buf, n, &state), "fmi2DeSerializeFMUstate");
    must(fmu->SetFMUstate(fmu->c, state), "fmi2SetFMUstate");
    must(fmu->FreeFMUstate(fmu->c, &state), "fmi2FreeFMUstate");
    free(buf);
}

int main(int argc, char **argv) {
    Fmu ctrl, plant;
    fmi2ValueReference wire[11], vr, c_in[6], p_out[3];
    double ref[3], value, h = 1e-3, wires[11], in[6], out[3], u;
    long steps = 0, k, k0 = 0, save_at = -1;
    const char *save_file = NULL, *restore_file = NULL;
    int i, have_wire = 0, have_ref = 0;
    if (argc < 5) {
        fprintf(stderr, "usage: closed_loop CTRL_LIB CTRL_GUID PLANT_LIB PLANT_GUID --wire VRS --ref XR,VR,AR "
                        "--steps N --h H [--c VR=V] [--ci VR=V] [--p VR=V] [--save K FILE | --restore FILE]\n");
        return 2;
    }
    load(&ctrl, argv[1], argv[2], "controller");
    load(&plant, argv[3], argv[4], "plant");
    for (i = 5; i < argc; i++) {
        const char *opt = argv[i], *arg = i + 1 < argc ? argv[i + 1] : NULL;
        if (arg == NULL) { fprintf(stderr, "closed_loop: %s needs an argument\n", opt); return 2; }
        i++;
        if (strcmp(opt, "--wire") == 0) { numbers(arg, wires, 11); have_wire = 1; }
        else if (strcmp(opt, "--ref") == 0) { numbers(arg, ref, 3); have_ref = 1; }
        else if (strcmp(opt, "--steps") == 0) steps = strtol(arg, NULL, 10);
        else if (strcmp(opt, "--h") == 0) h = strtod(arg, NULL);
        else if (strcmp(opt, "--c") == 0) { assignment(arg, &vr, &value); must(ctrl.SetReal(ctrl.c, &vr, 1, &value), "controller fmi2SetReal"); }
        else if (strcmp(opt, "--ci") == 0) {
            fmi2Integer iv;
            assignment(arg, &vr, &value);
            iv = (fmi2Integer)value;
            must(ctrl.SetInteger(ctrl.c, &vr, 1, &iv), "controller fmi2SetInteger");
        }
        else if (strcmp(opt, "--p") == 0) { assignment(arg, &vr, &value); must(plant.SetReal(plant.c, &vr, 1, &value), "plant fmi2SetReal"); }
        else if (strcmp(opt, "--save") == 0 && i + 1 < argc) { save_at = strtol(arg, NULL, 10); save_file = argv[++i]; }
        else if (strcmp(opt, "--restore") == 0) restore_file = arg;
        else { fprintf(stderr, "closed_loop: unknown option %s\n", opt); return 2; }
    }
    if (!have_wire || !have_ref || steps <= 0 || !(h > 0)) {
        fprintf(stderr, "closed_loop: --wire, --ref, --steps > 0 and --h > 0 are required\n");
        return 2;
    }
    for (i = 0; i < 11; i++) wire[i] = (fmi2ValueReference)wires[i];
    memcpy(p_out, wire, sizeof p_out);
    memcpy(c_in, wire + 3, sizeof c_in);
    for (i = 0; i < 2; i++) {
        Fmu *f = i == 0 ? &plant : &ctrl;
        must(f->SetupExperiment(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
        must(f->EnterInitializationMode(f->c), "fmi2EnterInitializationMode");
        must(f->ExitInitializationMode(f->c), "fmi2ExitInitializationMode");
    }
    if (restore_file != NULL) {
        FILE *f = fopen(restore_file, "rb");
        int32_t at;
        if (f == NULL || fread(&at, sizeof at, 1, f) != 1) { fprintf(stderr, "closed_loop: cannot read %s\n", restore_file); return 1; }
        read_state(f, &plant);
        read_state(f, &ctrl);
        fclose(f);
        k0 = at;
    }
    for (k = k0; k <= steps; k++) {
        double t = (double)k * h;
        must(plant.GetReal(plant.c, p_out, 3, out), "plant fmi2GetReal");
        in[0] = ref[0], in[1] = ref[1], in[2] = ref[2], in[3] = out[0], in[4] = out[1], in[5] = out[2];
        must(ctrl.SetReal(ctrl.c, c_in, 6, in), "controller fmi2SetReal");
        must(ctrl.GetReal(ctrl.c, &wire[9], 1, &u), "controller fmi2GetReal");
        printf("%ld %.17g %.17g %.17g %.17g\n", k, out[0], out[1], out[2], u);
        if (k == save_at) {
            FILE *f = fopen(save_file, "wb");
            int32_t at = (int32_t)k;
            if (f == NULL) { fprintf(stderr, "closed_loop: cannot write %s\n", save_file); return 1; }
            fwrite(&at, sizeof at, 1, f);
            write_state(f, &plant);
            write_state(f, &ctrl);
            fclose(f);
        }
        if (k == steps) break;
        must(ctrl.DoStep(ctrl.c, t, h, fmi2True), "controller fmi2DoStep");
        must(plant.SetReal(plant.c, &wire[10], 1, &u), "plant fmi2SetReal(u)");
        must(plant.DoStep(plant.c, t, h, fmi2True), "plant fmi2DoStep");
    }
    plant.FreeInstance(plant.c);
    ctrl.FreeInstance(ctrl.c);
    dynlib_close(plant.lib);
    dynlib_close(ctrl.lib);
    return 0;
}
