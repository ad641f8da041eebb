/* The FMI-version-independent core of every FMU of this project, shared by the FMI 2.0 glue (fmu_glue.c) and the
 * FMI 3.0 glue (fmu3_glue.c): start values, value-reference lookup through the generated tables, bounds and
 * causality checks, getting and setting values, initialization, the communication step, FMU-state snapshots and
 * their serialization. The core never logs: a failing core function returns nonzero and writes one sentence into
 * msg, which the glue logs after the name of the FMI function. No global mutable state.
 */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <stdarg.h>
#include <stddef.h>

#include "fmu_glue.h"

/* The life-cycle states. FMI 3.0's Step Mode is MODE_STEP_COMPLETE; MODE_STEP_FAILED is only reached in FMI 2.0.
 * Co-Simulation instances use MODE_STEP_*, Model Exchange instances MODE_EVENT and MODE_CONTINUOUS. */
typedef enum {
    MODE_INSTANTIATED = 1 << 0,
    MODE_INIT = 1 << 1,
    MODE_STEP_COMPLETE = 1 << 2,
    MODE_STEP_FAILED = 1 << 3,
    MODE_TERMINATED = 1 << 4,
    MODE_ERROR = 1 << 5,
    MODE_EVENT = 1 << 6,
    MODE_CONTINUOUS = 1 << 7
} Mode;

#define MODES_ALL (MODE_INSTANTIATED | MODE_INIT | MODE_STEP_COMPLETE | MODE_STEP_FAILED | MODE_TERMINATED | \
                   MODE_ERROR | MODE_EVENT | MODE_CONTINUOUS)
#define MODES_HEALTHY (MODES_ALL & ~MODE_ERROR)
#define MODES_GET (MODE_INIT | MODE_STEP_COMPLETE | MODE_STEP_FAILED | MODE_TERMINATED | MODE_ERROR | MODE_EVENT | \
                   MODE_CONTINUOUS)
#define MODES_SET (MODE_INSTANTIATED | MODE_INIT | MODE_STEP_COMPLETE | MODE_EVENT | MODE_CONTINUOUS)
/* Model Exchange: where the derivatives, event indicators and states may be read */
#define MODES_ME_GET (MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED | MODE_ERROR)
#define MODES_STATUS (MODE_STEP_COMPLETE | MODE_STEP_FAILED | MODE_TERMINATED)

#define SNAPSHOT_MAGIC 0x534e4150u /* "SNAP" */
#define TAG_GUID_LEN 40u
/* Length of the core's message buffers (a model hook's message and some context) and of a formatted log message. */
#define CORE_MSG_LEN 384
#define CORE_LOG_LEN 512

/* First member of every Instance and Snapshot: the magic says what the object is (each glue has its own instance
 * magic), the GUID which model it belongs to. Several FMUs built from this code can live in one process; their
 * Instance and Snapshot structs differ in size, so an object of another model must be recognised before anything
 * past the tag is read. */
typedef struct {
    unsigned int magic;
    const void *model;       /* this library's variable table: a cheap identity test for the common case */
    char guid[TAG_GUID_LEN]; /* MODEL_GUID, NUL-padded: the identity that holds across copies of the library */
} Tag;

/* Everything that determines the continuation of a run: values only, no pointers. */
typedef struct {
    Mode mode;
    double time;
    double stop_time;
    int stop_defined;
    ModelData data;
} CoreState;

/* The core's part of an instance. */
typedef struct {
    CoreState s;
    int model_exchange; /* instantiated for Model Exchange (kept by reset and by restoring a state) */
    int outputs_dirty;
    const VarInfo *nonfinite; /* the first non-finite output of the last output calculation, or NULL */
} Core;

/* An FMU state (fmi2FMUstate / fmi3FMUState). */
typedef struct {
    Tag tag;
    CoreState s;
} Snapshot;

/* How value references address variables: FMI 2.0 has one value reference per scalar (an array variable of
 * model.toml is flattened into consecutive scalars), FMI 3.0 one per variable, scalar or array. */
typedef enum { ADDR_FMI2 = 2, ADDR_FMI3 = 3 } Addressing;

#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility push(hidden) /* see fmu_glue.h */
#endif

void core_set_tag(Tag *tag, unsigned int magic);
/* 1 if the tag names this model (the caller has checked the magic). */
int core_tag_is_ours(const Tag *tag);

/* The name of a mode in the words of the FMI version, for messages. */
const char *core_mode_name(Addressing addr, Mode mode);

/* Formats a log message into text; '%' becomes '#' (the host may treat the message as a format string). */
void core_format(char text[CORE_LOG_LEN], const char *fmt, va_list ap);

/* Start values of every variable and internal state, time 0, no stop time; the mode is left to the caller. */
void core_reset(Core *core);

/* Checks that the values addressed by vr[0..nvr) may be set now (variable exists, type, causality rules of the
 * mode, finite, within bounds) and sets them; a tunable parameter changed in step mode must also pass
 * model_validate, else nothing is changed. nvalues is the length of the value array. */
int core_set(Core *core, Addressing addr, VarType type, const unsigned int vr[], size_t nvr, const double real[],
             const int integer[], size_t nvalues, char msg[CORE_MSG_LEN]);

/* Brings the outputs up to date and copies the values addressed by vr[0..nvr); fails on an unknown or mistyped
 * value reference and on a non-finite output. */
int core_get(Core *core, Addressing addr, VarType type, const unsigned int vr[], size_t nvr, double real[],
             int integer[], size_t nvalues, char msg[CORE_MSG_LEN]);

/* 1 if vr is a value reference of a Real variable that is an output; count receives its number of elements. */
int core_is_real_output(Addressing addr, unsigned int vr, size_t *count);

/* Leaves initialization: states from the final parameters, model_validate, outputs, their finiteness. */
int core_exit_initialization(Core *core, char msg[CORE_MSG_LEN]);

/* Checks the arguments of a communication step from t to t + h and performs it. */
int core_do_step(Core *core, double t, double h, char msg[CORE_MSG_LEN]);

/* Model Exchange (N_CONTINUOUS_STATES continuous states, N_EVENT_INDICATORS indicators; every n is checked against them):
 * the time, the states, the derivatives, the event indicators, the nominals, Event Mode's update of the discrete
 * states (*states_changed: the continuous states were reset), and the check on leaving initialization. */
int core_set_time(Core *core, double time, char msg[CORE_MSG_LEN]);
int core_set_states(Core *core, const double x[], size_t n, char msg[CORE_MSG_LEN]);
int core_get_states(Core *core, double x[], size_t n, char msg[CORE_MSG_LEN]);
int core_get_derivatives(Core *core, double dx[], size_t n, char msg[CORE_MSG_LEN]);
int core_get_event_indicators(Core *core, double z[], size_t n, char msg[CORE_MSG_LEN]);
int core_get_nominals(double nominals[], size_t n, char msg[CORE_MSG_LEN]);
int core_event_update(Core *core, int *states_changed, char msg[CORE_MSG_LEN]);
int core_check_model_exchange(const Core *core, char msg[CORE_MSG_LEN]);
/* Nonzero (with a message) if a state of mode may not be restored into this instance: a Co-Simulation state into
 * a Model Exchange instance or the reverse. */
int core_check_snapshot_kind(const Core *core, const void *p, char msg[CORE_MSG_LEN]);

/* Checks that p is an FMU state of this model; msg completes "<argument> ...". */
int core_check_snapshot(const void *p, char msg[CORE_MSG_LEN]);
void core_take_snapshot(const Core *core, Snapshot *snap);
void core_restore_snapshot(Core *core, const Snapshot *snap);

/* The serialized FMU state: its size, encoding, and validating decoding (nonzero and a message on any defect). */
size_t core_serialized_size(void);
void core_encode(const Snapshot *snap, unsigned char *buf);
int core_decode(const unsigned char *buf, size_t size, Snapshot *snap, char msg[CORE_MSG_LEN]);

#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility pop
#endif

#endif
