/* crosscheck_driver: step one Co-Simulation FMU binary with recorded inputs (FMI 2.0 or 3.0).
 *
 *   crosscheck_driver LIBRARY FMI_VERSION TOKEN RESOURCES PLAN IN_CSV OUT_CSV
 *
 * The same C file is built for linux64 (gcc, dlopen) and win64 (mingw-w64, LoadLibrary; run under
 * wine), so that the two platforms' binaries of an FMU are stepped by the same code with the same
 * inputs (quadfmi.crosscheck writes the files; docs/interop.md).
 *
 * LIBRARY      the FMU's unpacked binary (binaries/<platform>/<modelIdentifier>.so or .dll)
 * FMI_VERSION  2 or 3
 * TOKEN        the guid (FMI 2.0) or instantiationToken (FMI 3.0)
 * RESOURCES    the resources location: a file: URI (FMI 2.0) or a folder path (FMI 3.0)
 * PLAN         one directive a line, value references resolved from the model description:
 *                experiment START STOP STEP
 *                parameter r|i|b VR VALUE   set after instantiation, before initialization
 *                input r VR                 one per IN_CSV column after time, in that order
 *                output r|b VR NAME         the OUT_CSV columns after time, in that order
 * IN_CSV       the FMI cross-check input file: a header line, then `time,u1,u2,...` rows. The
 *              inputs of a step at t are the last row whose time is <= t; a time given twice (a
 *              discontinuity) gives its first row to the initialization, its last to the step.
 * OUT_CSV      written: `time,NAME...`, one row per communication point, %.17g (bitwise).
 *
 * Exit status 0, or 1 with one line on stderr naming the FMI function or the file that failed.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#ifdef _WIN32
#include <windows.h>
static void* open_library(const char* path) { return (void*)LoadLibraryA(path); }
static void* symbol(void* lib, const char* name) { return (void*)GetProcAddress((HMODULE)lib, name); }
#else
#include <dlfcn.h>
static void* open_library(const char* path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void* symbol(void* lib, const char* name) { return dlsym(lib, name); }
#endif

#define MAX_VARS 512

typedef struct { char type; unsigned vr; double value; char name[128]; } Var;

typedef struct {
    double start, stop, step;
    Var params[MAX_VARS], inputs[MAX_VARS], outputs[MAX_VARS];
    int n_params, n_inputs, n_outputs;
    double* rows;        /* n_rows x (1 + n_inputs) */
    int n_rows;
} Plan;

static void die(const char* fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fputs("crosscheck_driver: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    exit(1);
}

static void read_plan(const char* path, Plan* p) {
    FILE* f = fopen(path, "r");
    char line[512], kind[32];
    int n = 0;
    if (!f) die("cannot open the plan %s", path);
    while (fgets(line, sizeof line, f)) {
        Var v = {0};
        n++;
        if (sscanf(line, "%31s", kind) != 1 || kind[0] == '#') continue;
        if (!strcmp(kind, "experiment")) {
            if (sscanf(line, "%*s %lf %lf %lf", &p->start, &p->stop, &p->step) != 3 || !(p->step > 0))
                die("%s:%d: bad experiment line", path, n);
            continue;
        }
        int ok = !strcmp(kind, "parameter") ? sscanf(line, "%*s %c %u %lf", &v.type, &v.vr, &v.value) == 3
               : !strcmp(kind, "input") ? sscanf(line, "%*s %c %u", &v.type, &v.vr) == 2 && v.type == 'r'
               : !strcmp(kind, "output") ? sscanf(line, "%*s %c %u %127s", &v.type, &v.vr, v.name) == 3
               : 0;
        if (!ok || !strchr("rib", v.type)) die("%s:%d: bad line: %s", path, n, line);
        Var* list = kind[0] == 'p' ? p->params : kind[0] == 'i' ? p->inputs : p->outputs;
        int* count = kind[0] == 'p' ? &p->n_params : kind[0] == 'i' ? &p->n_inputs : &p->n_outputs;
        if (*count == MAX_VARS) die("%s: more than %d %s lines", path, MAX_VARS, kind);
        list[(*count)++] = v;
    }
    fclose(f);
    if (!(p->step > 0)) die("%s: no experiment line", path);
}

static void read_inputs(const char* path, Plan* p) {
    FILE* f = fopen(path, "r");
    static char line[1 << 16];
    int width = 1 + p->n_inputs, capacity = 1024, n = 1;
    if (!f) die("cannot open the input file %s", path);
    if (!fgets(line, sizeof line, f)) die("%s: no header line", path);
    p->rows = malloc(sizeof(double) * (size_t)capacity * width);
    while (fgets(line, sizeof line, f)) {
        char* s = line;
        n++;
        if (p->n_rows == capacity) {
            capacity *= 2;
            p->rows = realloc(p->rows, sizeof(double) * (size_t)capacity * width);
        }
        if (!p->rows) die("out of memory reading %s", path);
        for (int j = 0; j < width; j++) {
            char* end;
            double x = strtod(s, &end);
            if (end == s || !isfinite(x)) die("%s:%d: column %d is not a finite number", path, n, j + 1);
            p->rows[(size_t)p->n_rows * width + j] = x;
            s = end + (*end == ',');
        }
        if (*s != '\n' && *s != '\r' && *s != '\0') die("%s:%d: more than %d columns", path, n, width);
        p->n_rows++;
    }
    fclose(f);
    if (p->n_rows == 0 && p->n_inputs > 0) die("%s: no rows", path);
}

/* the row of a step at time t: the last whose time is <= t (within a millionth of a step) */
static int row_at(const Plan* p, int from, double t) {
    int width = 1 + p->n_inputs;
    while (from + 1 < p->n_rows && p->rows[(size_t)(from + 1) * width] <= t + 1e-6 * p->step) from++;
    return from;
}

/* ---- the two standards' calls, behind one small interface ---------------------------------- */
typedef struct {
    int version;
    void* instance;
    void* fn[16];
} Fmu;

enum { F_SET_REAL, F_SET_INT, F_SET_BOOL, F_GET_REAL, F_GET_BOOL, F_ENTER, F_EXIT, F_STEP, F_TERM, F_FREE };

static void check(int status, const char* function, double t) {
    if (status > 1) die("%s returned status %d at t = %g", function, status, t);
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                    fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s] %d %s: %s\n", name, (int)status, category, message);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "%d %s: %s\n", (int)status, category, message);
}

static void* need(void* lib, const char* name) {
    void* f = symbol(lib, name);
    if (!f) die("the library exports no %s", name);
    return f;
}

static void load(Fmu* m, void* lib, const char* token, const char* resources, const Plan* p) {
    static const char* names2[] = {"fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2GetReal",
        "fmi2GetBoolean", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2DoStep",
        "fmi2Terminate", "fmi2FreeInstance"};
    static const char* names3[] = {"fmi3SetFloat64", "fmi3SetInt32", "fmi3SetBoolean", "fmi3GetFloat64",
        "fmi3GetBoolean", "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3DoStep",
        "fmi3Terminate", "fmi3FreeInstance"};
    for (int i = 0; i <= F_FREE; i++) m->fn[i] = need(lib, (m->version == 2 ? names2 : names3)[i]);
    if (m->version == 2) {
        static fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};
        fmi2InstantiateTYPE* inst = (fmi2InstantiateTYPE*)need(lib, "fmi2Instantiate");
        m->instance = inst("crosscheck", fmi2CoSimulation, token, resources, &cb, fmi2False, fmi2False);
        if (!m->instance) die("fmi2Instantiate returned NULL");
        check(((fmi2SetupExperimentTYPE*)need(lib, "fmi2SetupExperiment"))(
                  m->instance, fmi2False, 0.0, p->start, fmi2True, p->stop), "fmi2SetupExperiment", p->start);
    } else {
        fmi3InstantiateCoSimulationTYPE* inst =
            (fmi3InstantiateCoSimulationTYPE*)need(lib, "fmi3InstantiateCoSimulation");
        m->instance = inst("crosscheck", token, resources, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                           NULL, logger3, NULL);
        if (!m->instance) die("fmi3InstantiateCoSimulation returned NULL");
    }
}

/* set one variable (r, i or b) */
static void set_value(Fmu* m, const Var* v, double x, double t) {
    const unsigned vr = v->vr;
    if (m->version == 2) {
        fmi2ValueReference r = vr;
        if (v->type == 'r') { fmi2Real y = x; check(((fmi2SetRealTYPE*)m->fn[F_SET_REAL])(m->instance, &r, 1, &y), "fmi2SetReal", t); }
        if (v->type == 'i') { fmi2Integer y = (fmi2Integer)x; check(((fmi2SetIntegerTYPE*)m->fn[F_SET_INT])(m->instance, &r, 1, &y), "fmi2SetInteger", t); }
        if (v->type == 'b') { fmi2Boolean y = x != 0; check(((fmi2SetBooleanTYPE*)m->fn[F_SET_BOOL])(m->instance, &r, 1, &y), "fmi2SetBoolean", t); }
    } else {
        fmi3ValueReference r = vr;
        if (v->type == 'r') { fmi3Float64 y = x; check(((fmi3SetFloat64TYPE*)m->fn[F_SET_REAL])(m->instance, &r, 1, &y, 1), "fmi3SetFloat64", t); }
        if (v->type == 'i') { fmi3Int32 y = (fmi3Int32)x; check(((fmi3SetInt32TYPE*)m->fn[F_SET_INT])(m->instance, &r, 1, &y, 1), "fmi3SetInt32", t); }
        if (v->type == 'b') { fmi3Boolean y = x != 0; check(((fmi3SetBooleanTYPE*)m->fn[F_SET_BOOL])(m->instance, &r, 1, &y, 1), "fmi3SetBoolean", t); }
    }
}

static double get_value(Fmu* m, const Var* v, double t) {
    if (m->version == 2) {
        fmi2ValueReference r = v->vr;
        if (v->type == 'b') { fmi2Boolean y; check(((fmi2GetBooleanTYPE*)m->fn[F_GET_BOOL])(m->instance, &r, 1, &y), "fmi2GetBoolean", t); return y; }
        fmi2Real y; check(((fmi2GetRealTYPE*)m->fn[F_GET_REAL])(m->instance, &r, 1, &y), "fmi2GetReal", t); return y;
    }
    fmi3ValueReference r = v->vr;
    if (v->type == 'b') { fmi3Boolean y; check(((fmi3GetBooleanTYPE*)m->fn[F_GET_BOOL])(m->instance, &r, 1, &y, 1), "fmi3GetBoolean", t); return y; }
    fmi3Float64 y; check(((fmi3GetFloat64TYPE*)m->fn[F_GET_REAL])(m->instance, &r, 1, &y, 1), "fmi3GetFloat64", t); return y;
}

static void set_inputs(Fmu* m, const Plan* p, int row, double t) {
    const double* values = p->rows + (size_t)row * (1 + p->n_inputs) + 1;
    for (int j = 0; j < p->n_inputs; j++) set_value(m, &p->inputs[j], values[j], t);
}

static void write_row(FILE* out, Fmu* m, const Plan* p, double t) {
    fprintf(out, "%.17g", t);
    for (int j = 0; j < p->n_outputs; j++) fprintf(out, ",%.17g", get_value(m, &p->outputs[j], t));
    fputc('\n', out);
}

static void initialize(Fmu* m, const Plan* p) {
    for (int j = 0; j < p->n_params; j++) set_value(m, &p->params[j], p->params[j].value, p->start);
    if (m->version == 2)
        check(((fmi2EnterInitializationModeTYPE*)m->fn[F_ENTER])(m->instance), "fmi2EnterInitializationMode", p->start);
    else
        check(((fmi3EnterInitializationModeTYPE*)m->fn[F_ENTER])(m->instance, fmi3False, 0.0, p->start, fmi3True, p->stop),
              "fmi3EnterInitializationMode", p->start);
    if (p->n_inputs) set_inputs(m, p, 0, p->start);
    check(m->version == 2 ? ((fmi2ExitInitializationModeTYPE*)m->fn[F_EXIT])(m->instance)
                          : ((fmi3ExitInitializationModeTYPE*)m->fn[F_EXIT])(m->instance),
          m->version == 2 ? "fmi2ExitInitializationMode" : "fmi3ExitInitializationMode", p->start);
}

static void do_step(Fmu* m, double t, double h) {
    if (m->version == 2) {
        check(((fmi2DoStepTYPE*)m->fn[F_STEP])(m->instance, t, h, fmi2True), "fmi2DoStep", t);
        return;
    }
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = t;
    check(((fmi3DoStepTYPE*)m->fn[F_STEP])(m->instance, t, h, fmi3True, &event, &terminate, &early, &last),
          "fmi3DoStep", t);
    if (terminate) die("fmi3DoStep asked to terminate at t = %g", t);
}

int main(int argc, char** argv) {
    static Plan p;
    Fmu m = {0};
    if (argc != 8) die("usage: crosscheck_driver LIBRARY FMI_VERSION TOKEN RESOURCES PLAN IN_CSV OUT_CSV");
    m.version = atoi(argv[2]);
    if (m.version != 2 && m.version != 3) die("FMI_VERSION must be 2 or 3, not %s", argv[2]);
    read_plan(argv[5], &p);
    read_inputs(argv[6], &p);
    void* lib = open_library(argv[1]);
    if (!lib) die("cannot load %s", argv[1]);
    FILE* out = fopen(argv[7], "w");
    if (!out) die("cannot write %s", argv[7]);
    load(&m, lib, argv[3], argv[4], &p);
    initialize(&m, &p);
    fprintf(out, "time");
    for (int j = 0; j < p.n_outputs; j++) fprintf(out, ",%s", p.outputs[j].name);
    fputc('\n', out);
    write_row(out, &m, &p, p.start);
    /* time in whole steps (t_k = start + k h), as the master counts it */
    long n_steps = lround((p.stop - p.start) / p.step);
    int row = 0;
    for (long k = 0; k < n_steps; k++) {
        double t = p.start + (double)k * p.step;
        if (p.n_inputs) {
            row = row_at(&p, row, t);
            set_inputs(&m, &p, row, t);
        }
        do_step(&m, t, p.step);
        write_row(out, &m, &p, p.start + (double)(k + 1) * p.step);
    }
    check(m.version == 2 ? ((fmi2TerminateTYPE*)m.fn[F_TERM])(m.instance) : ((fmi3TerminateTYPE*)m.fn[F_TERM])(m.instance),
          "Terminate", p.stop);
    if (m.version == 2) ((fmi2FreeInstanceTYPE*)m.fn[F_FREE])(m.instance);
    else ((fmi3FreeInstanceTYPE*)m.fn[F_FREE])(m.instance);
    if (fclose(out) != 0) die("cannot write %s", argv[7]);
    return 0;
}
