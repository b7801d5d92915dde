/*
 * FMI 2.0 status shim for PythonFMU co-simulation FMUs (tremor-cosim).
 *
 * Why: the stock PythonFMU binary reports every Python exception as fmi2Fatal (and frees
 * the Python instance), and a do_step that returns False as fmi2Discard. The FMI standard
 * wants fmi2Error for "this instance cannot go on" (bad input, bad parameter). Our Python
 * facades never raise: they log the problem with status fmi2Error and return False. This
 * shim exports the FMI 2.0 functions, forwards each call to the stock binary (renamed
 * pythonfmu-export.so beside this library) and returns the worse of the call's own
 * status and the worst status logged during the call, with fmi2Discard promoted to
 * fmi2Error when an error was logged. It also keeps the inner logger always on, so error
 * messages reach the host even when debug logging is off (FMI 2.0 section 2.1.5).
 *
 * Log messages are data. The stock binary hands the facade's text to the logger as the
 * message argument with no variadic arguments, so the text is never used as a format here
 * (a '%s' in a parameter value would read a missing argument); it reaches the host with
 * each '%' doubled, the form of a printf format without arguments that FMI 2.0 asks for.
 *
 * Process exit: the stock binary holds its Python state in a static std::shared_ptr whose
 * destructor runs among the exit handlers, and an ELF destructor of the same library then
 * resets that already destroyed shared_ptr (releasing its control block a second time: an
 * invalid read, and heap corruption in some runs). The library never unloads (its unique
 * symbols pin it), so both always run at exit. The shim therefore pins itself too, and
 * registers, right after loading the stock binary, an exit handler that calls the binary's
 * finalizePythonInterpreter(): exit handlers run in reverse order of registration, so the
 * state is released once, while the shared_ptr is alive, and both later resets see null.
 *
 * GUID: the stock binary ignores the GUID it is handed. The build compiles this FMU's GUID
 * into the shim (FMU_GUID), and fmi2Instantiate refuses a host whose modelDescription.xml is
 * of another build (FMI 2.0 section 2.1.5: the GUID ties the binary to its description).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef int fmi2Status; /* fmi2OK .. fmi2Pending */
typedef int fmi2Type;
typedef int fmi2StatusKind;

enum { fmi2OK = 0, fmi2Warning = 1, fmi2Discard = 2, fmi2Error = 3, fmi2Fatal = 4, fmi2Pending = 5 };

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* One wrapped instance: the inner component and the logging state of the current call. */
struct Shim {
    fmi2Component inner;
    fmi2CallbackFunctions host;   /* the importer's callbacks */
    fmi2CallbackFunctions mine;   /* handed to the inner binary; must outlive the instance */
    char *instance_name;
    char *resource_location;      /* the location handed to the inner binary (kept while it lives) */
    int host_debug_logging;
    int worst_logged;             /* worst status logged during the current call */
};

static void *inner_lib = NULL;
static void (*inner_finalize)(void) = NULL;
static pthread_once_t inner_once = PTHREAD_ONCE_INIT;

static void finalize_inner_interpreter(void) {
    if (inner_finalize != NULL) inner_finalize();
    inner_finalize = NULL;
}

static void load_inner(void) {
    Dl_info info;
    char path[4096];
    if (dladdr((void *)&load_inner, &info) == 0 || info.dli_fname == NULL) return;
    /* pinned: our exit handler must stay mapped until exit, like the stock binary */
    dlopen(info.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash == NULL) return;
    snprintf(slash + 1, sizeof path - (size_t)(slash + 1 - path), "pythonfmu-export.so");
    inner_lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (inner_lib == NULL) return;
    inner_finalize = (void (*)(void))dlsym(inner_lib, "finalizePythonInterpreter");
    if (inner_finalize != NULL) atexit(finalize_inner_interpreter);
}

static void *inner_symbol(const char *name) {
    pthread_once(&inner_once, load_inner);
    return inner_lib == NULL ? NULL : dlsym(inner_lib, name);
}

/* The instances alive in this library: a call with any other component (freed twice, never
   instantiated) is refused instead of touching freed memory. */
typedef struct Shim Shim;
static Shim **live = NULL;
static size_t n_live = 0, live_capacity = 0;
static pthread_mutex_t live_mutex = PTHREAD_MUTEX_INITIALIZER;

static int add_live(Shim *s) {
    int ok = 1;
    pthread_mutex_lock(&live_mutex);
    if (n_live == live_capacity) {
        size_t capacity = live_capacity ? 2 * live_capacity : 8;
        Shim **grown = (Shim **)realloc(live, capacity * sizeof *grown);
        if (grown == NULL) ok = 0;
        else { live = grown; live_capacity = capacity; }
    }
    if (ok) live[n_live++] = s;
    pthread_mutex_unlock(&live_mutex);
    return ok;
}

static int is_live(const void *c, int remove) {
    int found = 0;
    pthread_mutex_lock(&live_mutex);
    for (size_t i = 0; i < n_live; i++) {
        if (live[i] == c) {
            found = 1;
            if (remove) live[i] = live[--n_live];
            break;
        }
    }
    pthread_mutex_unlock(&live_mutex);
    return found;
}

/* The message as FMI 2.0 hands it on: a printf format without arguments ('%' doubled). */
static void log_to_host(const fmi2CallbackFunctions *host, fmi2String instance, fmi2Status status,
                        fmi2String category, const char *text) {
    if (host == NULL || host->logger == NULL) return;
    size_t n = strlen(text), percents = 0;
    for (size_t i = 0; i < n; i++) percents += text[i] == '%';
    char *escaped = (char *)malloc(n + percents + 1);
    if (escaped == NULL) return;
    size_t j = 0;
    for (size_t i = 0; i < n; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    host->logger(host->componentEnvironment, instance, status, category ? category : "", escaped);
    free(escaped);
}

static void shim_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Shim *s = (Shim *)env;
    if (status > s->worst_logged) s->worst_logged = status;
    if (status >= fmi2Warning || s->host_debug_logging)
        log_to_host(&s->host, instance, status, category, message ? message : "");
}

static fmi2Status merged(Shim *s, fmi2Status status) {
    int logged = s->worst_logged;
    s->worst_logged = fmi2OK;
    if (status == fmi2Fatal || status == fmi2Pending) return status;
    if (logged >= fmi2Error) return fmi2Error;      /* includes Discard from do_step False */
    return logged > status ? logged : status;
}

/* The resource URI as the stock binary reads it. The FMI standard hands a file URI whose path
   is percent-encoded (RFC 3986: '#' as %23, UTF-8 bytes such as "\xc3\xbc" as %C3%BC); the stock
   binary decodes only %20 and crashes on anything else. Decode the whole path, then write it
   back with only the space encoded, which is all the stock binary undoes. Returns a malloc'd
   string (the caller frees it), or NULL to pass the location on unchanged (not a file URI). */
static int hex_value(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

static char *stock_resource_uri(const char *uri) {
    if (uri == NULL || strncmp(uri, "file:", 5) != 0) return NULL;
    const char *path = uri + 5;
    if (strncmp(path, "//", 2) == 0) {            /* file://authority/path */
        path += 2;
        if (strncmp(path, "localhost/", 10) == 0) path += 9;
        else if (*path != '/') return NULL;       /* another host: not ours to rewrite */
    }
    size_t n = strlen(path);
    char *decoded = (char *)malloc(n + 1);
    if (decoded == NULL) return NULL;
    size_t j = 0;
    for (size_t i = 0; i < n; i++) {
        int hi, lo;
        if (path[i] == '%' && i + 2 < n && (hi = hex_value(path[i + 1])) >= 0 &&
            (lo = hex_value(path[i + 2])) >= 0) {
            decoded[j++] = (char)(hi * 16 + lo);
            i += 2;
        } else {
            decoded[j++] = path[i];
        }
    }
    decoded[j] = '\0';
    size_t spaces = 0;
    for (size_t i = 0; i < j; i++) spaces += decoded[i] == ' ';
    char *out = (char *)malloc(strlen("file://") + j + 2 * spaces + 1);
    if (out == NULL) {
        free(decoded);
        return NULL;
    }
    char *w = out + sprintf(out, "file://");
    for (size_t i = 0; i < j; i++) {
        if (decoded[i] == ' ') {
            memcpy(w, "%20", 3);
            w += 3;
        } else {
            *w++ = decoded[i];
        }
    }
    *w = '\0';
    free(decoded);
    return out;
}

#define INNER(name) ((name##_t)inner_symbol(#name))
#define BEGIN(c)                          \
    if (!is_live((c), 0)) return fmi2Error; \
    Shim *s = (Shim *)(c);                \
    s->worst_logged = fmi2OK

typedef const char *(*fmi2GetTypesPlatform_t)(void);
typedef const char *(*fmi2GetVersion_t)(void);
typedef fmi2Component (*fmi2Instantiate_t)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                           const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef void (*fmi2FreeInstance_t)(fmi2Component);
typedef fmi2Status (*fmi2SetDebugLogging_t)(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);

const char *fmi2GetTypesPlatform(void) { return "default"; }
const char *fmi2GetVersion(void) { return "2.0"; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              fmi2String resourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    fmi2Instantiate_t instantiate = INNER(fmi2Instantiate);
    if (instantiate == NULL || functions == NULL) {
        char text[4608];
        const char *why = dlerror();
        snprintf(text, sizeof text, "cannot load pythonfmu-export.so beside the FMU binary: %s",
                 why ? why : "not found");
        log_to_host(functions, instanceName, fmi2Fatal, "logStatusFatal", text);
        return NULL;
    }
#ifdef FMU_GUID
    if (guid == NULL || strcmp(guid, FMU_GUID) != 0) {
        char text[512];
        snprintf(text, sizeof text, "fmi2Instantiate: GUID %.80s does not match this FMU's %s "
                 "(the modelDescription.xml read by the host belongs to another build)",
                 guid ? guid : "(null)", FMU_GUID);
        log_to_host(functions, instanceName, fmi2Error, "logStatusError", text);
        return NULL;
    }
#endif
    Shim *s = (Shim *)calloc(1, sizeof(Shim));
    if (s == NULL) return NULL;
    s->host = *functions;
    s->mine = *functions;
    s->mine.logger = shim_logger;
    s->mine.componentEnvironment = s;
    s->host_debug_logging = loggingOn;
    s->instance_name = strdup(instanceName ? instanceName : "");
    /* the inner logger stays on: it is how errors are detected and reported */
    s->resource_location = stock_resource_uri(resourceLocation);
    s->inner = instantiate(instanceName, fmuType, guid,
                           s->resource_location ? s->resource_location : resourceLocation, &s->mine, visible, 1);
    if (s->inner == NULL) {
        free(s->instance_name);
        free(s->resource_location);
        free(s);
        return NULL;
    }
    s->worst_logged = fmi2OK;
    if (!add_live(s)) {
        fmi2FreeInstance_t free_instance = INNER(fmi2FreeInstance);
        if (free_instance != NULL) free_instance(s->inner);
        free(s->instance_name);
        free(s);
        return NULL;
    }
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    if (c == NULL || !is_live(c, 1)) return;
    Shim *s = (Shim *)c;
    fmi2FreeInstance_t free_instance = INNER(fmi2FreeInstance);
    if (free_instance != NULL) free_instance(s->inner);
    free(s->instance_name);
    free(s->resource_location);
    free(s);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN(c);
    (void)nCategories;
    (void)categories;
    s->host_debug_logging = loggingOn;
    return merged(s, INNER(fmi2SetDebugLogging)(s->inner, 1, 0, NULL));
}

/* Forwarders: every other FMI 2.0 function takes the component first and returns a status. */
#define FORWARD(name, params, args)                                    \
    typedef fmi2Status(*name##_t) params;                              \
    fmi2Status name params {                                           \
        BEGIN(c);                                                      \
        name##_t f = INNER(name);                                      \
        if (f == NULL) return fmi2Error;                               \
        return merged(s, f args);                                      \
    }

FORWARD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
        fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime),
        (s->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (s->inner))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (s->inner))
FORWARD(fmi2Terminate, (fmi2Component c), (s->inner))
FORWARD(fmi2Reset, (fmi2Component c), (s->inner))
FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]),
        (s->inner, vr, nvr, value))
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]),
        (s->inner, vr, nvr, value))
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]),
        (s->inner, vr, nvr, value))
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]),
        (s->inner, vr, nvr, value))
FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]),
        (s->inner, vr, nvr, value))
FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]),
        (s->inner, vr, nvr, value))
FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]),
        (s->inner, vr, nvr, value))
FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]),
        (s->inner, vr, nvr, value))
/* What the model description declares unsupported (canGetAndSetFMUstate, canSerializeFMUstate,
   providesDirectionalDerivative, canInterpolateInputs and maxOutputDerivativeOrder: false or
   0) returns fmi2Error with a message; the stock binary would return fmi2OK for a state that
   holds only the variables, not the Python core behind them. */
static fmi2Status unsupported(fmi2Component c, const char *function, const char *capability) {
    Shim *s = (Shim *)c;
    char text[256]; /* formatted here: hosts such as FMPy read no variadic arguments */
    snprintf(text, sizeof text, "%s is not supported by this FMU (%s)", function, capability);
    if (s != NULL && s->host.logger != NULL)
        s->host.logger(s->host.componentEnvironment, s->instance_name, fmi2Error, "logStatusError", text);
    return fmi2Error;
}

#define UNSUPPORTED(name, capability, params)                          \
    fmi2Status name params { return unsupported(c, #name, capability); }

UNSUPPORTED(fmi2GetFMUstate, "canGetAndSetFMUstate=false", (fmi2Component c, fmi2FMUstate *state))
UNSUPPORTED(fmi2SetFMUstate, "canGetAndSetFMUstate=false", (fmi2Component c, fmi2FMUstate state))
UNSUPPORTED(fmi2FreeFMUstate, "canGetAndSetFMUstate=false", (fmi2Component c, fmi2FMUstate *state))
UNSUPPORTED(fmi2SerializedFMUstateSize, "canSerializeFMUstate=false",
            (fmi2Component c, fmi2FMUstate state, size_t *size))
UNSUPPORTED(fmi2SerializeFMUstate, "canSerializeFMUstate=false",
            (fmi2Component c, fmi2FMUstate state, fmi2Byte serialized[], size_t size))
UNSUPPORTED(fmi2DeSerializeFMUstate, "canSerializeFMUstate=false",
            (fmi2Component c, const fmi2Byte serialized[], size_t size, fmi2FMUstate *state))
UNSUPPORTED(fmi2GetDirectionalDerivative, "providesDirectionalDerivative=false",
            (fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown,
             const fmi2ValueReference vKnown[], size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]))
UNSUPPORTED(fmi2SetRealInputDerivatives, "canInterpolateInputs=false",
            (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
             const fmi2Real value[]))
UNSUPPORTED(fmi2GetRealOutputDerivatives, "maxOutputDerivativeOrder=0",
            (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
             fmi2Real value[]))
FORWARD(fmi2DoStep, (fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
        fmi2Boolean noSetFMUStatePriorToCurrentPoint),
        (s->inner, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint))
FORWARD(fmi2CancelStep, (fmi2Component c), (s->inner))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Status *value), (s->inner, kind, value))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Real *value), (s->inner, kind, value))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value),
        (s->inner, kind, value))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Boolean *value),
        (s->inner, kind, value))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2String *value),
        (s->inner, kind, value))
