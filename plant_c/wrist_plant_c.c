/*
 * WristPlantC: the forearm-wrist plant as a C source FMU (FMI 2.0 co-simulation), the
 * non-Python counterpart of WristPlant.fmu with the same variables.
 *
 * Model (the default wrist kinematics of wrist_model: RUD about z of the wrist base frame W,
 * then FE about the rotated x axis, both through one joint centre; E the distal frame):
 *
 *     M(q) q'' = tau - c(q, q') - D q' + tau_g(q) + tau_stop(q, q')
 *
 * with the body angular velocity in E equal to J(q_fe) q', J = [[0, 1], [sin, 0], [cos, 0]],
 * M = J^T K J (K the hand inertia about the joint centre, in E), c the Coriolis torque from
 * dM/dq_fe, tau_g the gravity torque of the hand's centre of mass, D the viscous damping and
 * tau_stop the soft end stops (a spring-damper beyond each stop). tau = tau_exo + tau_user
 * + tau_tremor, the tremor torque held over a step (tremor_hold = "zero_order") or ramped with
 * dtau_tremor (tremor_hold = "first_order"; each internal step at its midpoint value). A
 * communication step is ceil(h / internal_step) RK4 steps of equal length, as the Exudyn
 * plant integrates. The hand presets (mass, centre of mass, inertia, wrist base frame) come
 * from wrist_model.hand through the generated header wrist_plant_c_presets.h.
 *
 * Standard behaviour: the outputs are values at the current communication point (no
 * direct feedthrough); a bad parameter is an fmi2Error at exitInitializationMode and a
 * non-finite input an fmi2Error at its setReal, each with a message; FMU state functions
 * are not supported and return fmi2Error.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "wrist_plant_c_presets.h"

enum {
    VR_TAU_EXO_RUD, VR_TAU_EXO_FE, VR_TAU_TREMOR_RUD, VR_TAU_TREMOR_FE, VR_TAU_USER_RUD,
    VR_TAU_USER_FE, VR_DTAU_TREMOR_RUD, VR_DTAU_TREMOR_FE,
    VR_Q_RUD, VR_Q_FE, VR_DQ_RUD, VR_DQ_FE,
    VR_MASS_SCALE, VR_DAMPING_RUD, VR_DAMPING_FE, VR_Q0_RUD, VR_Q0_FE, VR_DQ0_RUD, VR_DQ0_FE,
    VR_INTERNAL_STEP, VR_GRAVITY_X, VR_GRAVITY_Y, VR_GRAVITY_Z, VR_STOP_RUD_LOWER,
    VR_STOP_RUD_UPPER, VR_STOP_FE_LOWER, VR_STOP_FE_UPPER, VR_STOP_STIFFNESS, VR_STOP_DAMPING,
    N_REALS
};
enum { VB_END_STOPS, N_BOOLEANS };
enum { VS_HAND_PRESET, VS_TREMOR_HOLD, N_STRINGS };
#define N_INPUTS 8   /* value references 0..7 are the inputs, 8..11 the outputs */
#define FIRST_PARAMETER VR_MASS_SCALE

typedef enum { INSTANTIATED, INITIALIZING, STEPPING, FAILED } Phase;

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    int logging;
    Phase phase;
    double r[N_REALS];
    fmi2Boolean b[N_BOOLEANS];
    char s[N_STRINGS][32];
    /* derived at exitInitializationMode */
    double K[3][3], com[3], mg_W[3];
    int first_hold;
    double t0, h_last;
    long long k;             /* steps of h_last since t_base */
    double t_base, time;
} Plant;

static void logf_(Plant *p, fmi2Status status, const char *category, const char *format, ...) {
    char text[512];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    if (p->cb.logger == NULL || (status < fmi2Warning && !p->logging)) return;
    /* hand over the text as data: escape '%' (the host reads the message as a format) */
    char escaped[2 * sizeof text];
    size_t j = 0;
    for (size_t i = 0; text[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    p->cb.logger(p->cb.componentEnvironment, p->name, status, category, escaped);
}

#define FAIL(p, ...) (logf_((p), fmi2Error, "logStatusError", __VA_ARGS__), fmi2Error)

/* --- dynamics ---------------------------------------------------------------------------- */

static void derivatives(const Plant *p, const double x[4], const double tau[2], double dx[4]) {
    const double (*K)[3] = p->K;
    double q_rud = x[0], q_fe = x[1], dq1 = x[2], dq2 = x[3];
    double s = sin(q_fe), c = cos(q_fe), s2 = 2.0 * s * c, c2 = c * c - s * s;
    double m00 = K[1][1] * s * s + 2.0 * K[1][2] * s * c + K[2][2] * c * c;
    double m01 = K[1][0] * s + K[2][0] * c, m11 = K[0][0];
    double d00 = (K[1][1] - K[2][2]) * s2 + 2.0 * K[1][2] * c2;   /* dM00/dq_fe */
    double d01 = K[1][0] * c - K[2][0] * s;                       /* dM01/dq_fe */
    /* gravity: m g in the RUD-rotated frame, the centre of mass in that frame */
    double cz = cos(q_rud), sz = sin(q_rud);
    double g0 = cz * p->mg_W[0] + sz * p->mg_W[1], g1 = cz * p->mg_W[1] - sz * p->mg_W[0], g2 = p->mg_W[2];
    double v0 = p->com[0], v1 = c * p->com[1] - s * p->com[2], v2 = s * p->com[1] + c * p->com[2];
    double tg_rud = g1 * v0 - g0 * v1, tg_fe = g2 * v1 - g1 * v2;
    double b1 = tau[0] + tg_rud - (d00 * dq1 * dq2 + d01 * dq2 * dq2) - p->r[VR_DAMPING_RUD] * dq1;
    double b2 = tau[1] + tg_fe + 0.5 * d00 * dq1 * dq1 - p->r[VR_DAMPING_FE] * dq2;
    if (p->b[VB_END_STOPS]) {
        const double lower[2] = {p->r[VR_STOP_RUD_LOWER], p->r[VR_STOP_FE_LOWER]};
        const double upper[2] = {p->r[VR_STOP_RUD_UPPER], p->r[VR_STOP_FE_UPPER]};
        double *b[2] = {&b1, &b2};
        for (int i = 0; i < 2; i++) {
            double q = x[i], dq = x[2 + i], over = q > upper[i] ? q - upper[i] : (q < lower[i] ? q - lower[i] : 0.0);
            if (over != 0.0) *b[i] -= p->r[VR_STOP_STIFFNESS] * over + p->r[VR_STOP_DAMPING] * dq;
        }
    }
    double det = m00 * m11 - m01 * m01;
    dx[0] = dq1;
    dx[1] = dq2;
    dx[2] = (m11 * b1 - m01 * b2) / det;
    dx[3] = (-m01 * b1 + m00 * b2) / det;
}

static void rk4(const Plant *p, double x[4], const double tau[2], double dt) {
    double k1[4], k2[4], k3[4], k4[4], y[4];
    derivatives(p, x, tau, k1);
    for (int i = 0; i < 4; i++) y[i] = x[i] + 0.5 * dt * k1[i];
    derivatives(p, y, tau, k2);
    for (int i = 0; i < 4; i++) y[i] = x[i] + 0.5 * dt * k2[i];
    derivatives(p, y, tau, k3);
    for (int i = 0; i < 4; i++) y[i] = x[i] + dt * k3[i];
    derivatives(p, y, tau, k4);
    for (int i = 0; i < 4; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static void integrate(Plant *p, double h) {
    double *r = p->r;
    double x[4] = {r[VR_Q_RUD], r[VR_Q_FE], r[VR_DQ_RUD], r[VR_DQ_FE]};
    int n = (int)ceil(h / r[VR_INTERNAL_STEP] - 1e-9);
    if (n < 1) n = 1;
    double dt = h / n;
    double wrist[2] = {r[VR_TAU_TREMOR_RUD] + r[VR_TAU_USER_RUD], r[VR_TAU_TREMOR_FE] + r[VR_TAU_USER_FE]};
    double ramp[2] = {r[VR_DTAU_TREMOR_RUD], r[VR_DTAU_TREMOR_FE]};
    int ramped = p->first_hold && (ramp[0] != 0.0 || ramp[1] != 0.0);
    for (int j = 0; j < n; j++) {
        double at = ramped ? (j + 0.5) * dt : 0.0;
        double tau[2] = {wrist[0] + at * ramp[0] + r[VR_TAU_EXO_RUD], wrist[1] + at * ramp[1] + r[VR_TAU_EXO_FE]};
        rk4(p, x, tau, dt);
    }
    r[VR_Q_RUD] = x[0];
    r[VR_Q_FE] = x[1];
    r[VR_DQ_RUD] = x[2];
    r[VR_DQ_FE] = x[3];
}

/* --- parameters ---------------------------------------------------------------------------- */

static void set_defaults(Plant *p) {
    memcpy(p->r, WRIST_PLANT_C_REAL_STARTS, sizeof p->r);
    p->b[VB_END_STOPS] = WRIST_PLANT_C_END_STOPS_START;
    snprintf(p->s[VS_HAND_PRESET], sizeof p->s[0], "%s", WRIST_PLANT_C_PRESETS[0].name);
    snprintf(p->s[VS_TREMOR_HOLD], sizeof p->s[0], "zero_order");
}

static fmi2Status check_range(Plant *p, const char *name, double value, double low, double high, int low_open) {
    if (!isfinite(value) || value > high || value < low || (low_open && value == low)) {
        char text[200];
        snprintf(text, sizeof text, "%s must be in %s%g, %g] (SI units), got %g", name, low_open ? "(" : "[", low,
                 high, value);
        logf_(p, fmi2Error, "logStatusError", "%s", text);
        return fmi2Error;
    }
    return fmi2OK;
}

static fmi2Status derive(Plant *p) {
    double *r = p->r;
    fmi2Status status = fmi2OK;
    const WristPlantPreset *preset = NULL;
    for (int i = 0; i < WRIST_PLANT_C_N_PRESETS; i++)
        if (strcmp(p->s[VS_HAND_PRESET], WRIST_PLANT_C_PRESETS[i].name) == 0) preset = &WRIST_PLANT_C_PRESETS[i];
    if (preset == NULL) {
        logf_(p, fmi2Error, "logStatusError", "hand_preset must be one of %s, got '%s'", WRIST_PLANT_C_PRESET_NAMES,
              p->s[VS_HAND_PRESET]);
        status = fmi2Error;
    }
    if (strcmp(p->s[VS_TREMOR_HOLD], "zero_order") != 0 && strcmp(p->s[VS_TREMOR_HOLD], "first_order") != 0) {
        logf_(p, fmi2Error, "logStatusError", "tremor_hold must be one of zero_order, first_order, got '%s'", p->s[VS_TREMOR_HOLD]);
        status = fmi2Error;
    }
    struct { const char *name; int vr; double low, high; int low_open; } ranges[] = {
        {"mass_scale", VR_MASS_SCALE, 0.0, 10.0, 1}, {"damping_rud", VR_DAMPING_RUD, 0.0, 10.0, 0},
        {"damping_fe", VR_DAMPING_FE, 0.0, 10.0, 0}, {"dq0_rud", VR_DQ0_RUD, -50.0, 50.0, 0},
        {"dq0_fe", VR_DQ0_FE, -50.0, 50.0, 0}, {"internal_step", VR_INTERNAL_STEP, 0.0, 1e-3, 1},
        {"gravity_x", VR_GRAVITY_X, -100.0, 100.0, 0}, {"gravity_y", VR_GRAVITY_Y, -100.0, 100.0, 0},
        {"gravity_z", VR_GRAVITY_Z, -100.0, 100.0, 0}, {"stop_rud_lower", VR_STOP_RUD_LOWER, -M_PI, 0.0, 0},
        {"stop_rud_upper", VR_STOP_RUD_UPPER, 0.0, M_PI, 0}, {"stop_fe_lower", VR_STOP_FE_LOWER, -M_PI, 0.0, 0},
        {"stop_fe_upper", VR_STOP_FE_UPPER, 0.0, M_PI, 0}, {"stop_stiffness", VR_STOP_STIFFNESS, 0.0, 1e4, 1},
        {"stop_damping", VR_STOP_DAMPING, 0.0, 100.0, 0},
        {"q0_rud", VR_Q0_RUD, r[VR_STOP_RUD_LOWER], r[VR_STOP_RUD_UPPER], 0},
        {"q0_fe", VR_Q0_FE, r[VR_STOP_FE_LOWER], r[VR_STOP_FE_UPPER], 0},
    };
    for (size_t i = 0; i < sizeof ranges / sizeof ranges[0]; i++)
        if (check_range(p, ranges[i].name, r[ranges[i].vr], ranges[i].low, ranges[i].high, ranges[i].low_open))
            status = fmi2Error;
    if (status != fmi2OK) return status;
    double m = preset->mass * r[VR_MASS_SCALE];
    const double *c = preset->com_E;
    double cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
    for (int i = 0; i < 3; i++) {
        p->com[i] = c[i];
        for (int j = 0; j < 3; j++)  /* inertia about the joint centre (parallel axes) */
            p->K[i][j] = preset->inertia_E[i][j] * r[VR_MASS_SCALE] + m * ((i == j ? cc : 0.0) - c[i] * c[j]);
    }
    double g[3] = {r[VR_GRAVITY_X], r[VR_GRAVITY_Y], r[VR_GRAVITY_Z]};
    for (int i = 0; i < 3; i++)   /* m R_FW^T g */
        p->mg_W[i] = m * (preset->R_FW[0][i] * g[0] + preset->R_FW[1][i] * g[1] + preset->R_FW[2][i] * g[2]);
    p->first_hold = strcmp(p->s[VS_TREMOR_HOLD], "first_order") == 0;
    r[VR_Q_RUD] = r[VR_Q0_RUD];
    r[VR_Q_FE] = r[VR_Q0_FE];
    r[VR_DQ_RUD] = r[VR_DQ0_RUD];
    r[VR_DQ_FE] = r[VR_DQ0_FE];
    return fmi2OK;
}

/* --- FMI 2.0 ------------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) return NULL;
    Plant tmp = {.cb = *functions, .name = (char *)(instanceName ? instanceName : "")};
    if (fmuType != fmi2CoSimulation || fmuGUID == NULL || strcmp(fmuGUID, WRIST_PLANT_C_GUID) != 0) {
        logf_(&tmp, fmi2Error, "logStatusError", "WristPlantC is a co-simulation FMU with GUID %s, got %s",
              WRIST_PLANT_C_GUID, fmuGUID ? fmuGUID : "(null)");
        return NULL;
    }
    Plant *p = (Plant *)calloc(1, sizeof(Plant));
    if (p == NULL) return NULL;
    p->cb = *functions;
    p->name = strdup(tmp.name);
    p->logging = loggingOn;
    p->phase = INSTANTIATED;
    set_defaults(p);
    return p;
}

void fmi2FreeInstance(fmi2Component c) {
    Plant *p = (Plant *)c;
    if (p == NULL) return;
    free(p->name);
    free(p);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    (void)n;
    (void)categories;
    ((Plant *)c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    Plant *p = (Plant *)c;
    p->t0 = p->time = p->t_base = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ((Plant *)c)->phase = INITIALIZING;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Plant *p = (Plant *)c;
    if (derive(p) != fmi2OK) {
        p->phase = FAILED;
        return fmi2Error;
    }
    p->phase = STEPPING;
    p->h_last = 0.0;
    p->k = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Plant *p = (Plant *)c;
    p->phase = INSTANTIATED;
    set_defaults(p);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Plant *p = (Plant *)c;
    if (p->phase == INITIALIZING && derive(p) != fmi2OK) return fmi2Error;  /* initial outputs */
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS) return FAIL(p, "no Real variable with value reference %u", vr[i]);
        value[i] = p->r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Plant *p = (Plant *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS || (vr[i] >= N_INPUTS && vr[i] < FIRST_PARAMETER))
            return FAIL(p, "value reference %u is not a Real input or parameter", vr[i]);
        if (vr[i] >= FIRST_PARAMETER && p->phase == STEPPING)
            return FAIL(p, "parameters are fixed after initialisation (value reference %u)", vr[i]);
        if (!isfinite(value[i])) return FAIL(p, "input %u must be a finite number, got %g", vr[i], value[i]);
        p->r[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)value;
    return nvr ? FAIL((Plant *)c, "no Integer variable (value reference %u)", vr[0]) : fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)value;
    return nvr ? FAIL((Plant *)c, "no Integer variable (value reference %u)", vr[0]) : fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Plant *p = (Plant *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_BOOLEANS) return FAIL(p, "no Boolean variable with value reference %u", vr[i]);
        value[i] = p->b[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Plant *p = (Plant *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_BOOLEANS) return FAIL(p, "no Boolean variable with value reference %u", vr[i]);
        if (p->phase == STEPPING) return FAIL(p, "parameters are fixed after initialisation (value reference %u)", vr[i]);
        p->b[vr[i]] = value[i] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Plant *p = (Plant *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_STRINGS) return FAIL(p, "no String variable with value reference %u", vr[i]);
        value[i] = p->s[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Plant *p = (Plant *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_STRINGS) return FAIL(p, "no String variable with value reference %u", vr[i]);
        if (p->phase == STEPPING) return FAIL(p, "parameters are fixed after initialisation (value reference %u)", vr[i]);
        if (value[i] == NULL || strlen(value[i]) >= sizeof p->s[0])
            return FAIL(p, "%s must be a name of at most 31 characters",
                        vr[i] == VS_HAND_PRESET ? "hand_preset" : "tremor_hold");
        snprintf(p->s[vr[i]], sizeof p->s[0], "%s", value[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    Plant *p = (Plant *)c;
    if (p->phase != STEPPING) return FAIL(p, "doStep before exitInitializationMode or after an error (t = %g s)", t);
    if (!(h > 0.0) || !isfinite(h)) return FAIL(p, "communicationStepSize must be a finite number > 0 s, got %g", h);
    if (fabs(t - p->time) > 1e-9 * fmax(1.0, fabs(t)))
        return FAIL(p, "currentCommunicationPoint must equal the plant time %.9g s (no jumps), got %.9g s", p->time, t);
    if (h != p->h_last) {  /* integer step counter for each run of equal steps */
        p->t_base = p->time;
        p->k = 0;
        p->h_last = h;
    }
    integrate(p, h);
    p->k += 1;
    p->time = p->t_base + (double)p->k * h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return FAIL((Plant *)c, "fmi2CancelStep is not supported (doStep is synchronous)");
}

static fmi2Status unsupported(fmi2Component c, const char *function) {
    return FAIL((Plant *)c, "%s is not supported by this FMU", function);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return unsupported(c, "fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n;
    return unsupported(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)s; (void)b; (void)n;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[]) {
    (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Plant *p = (Plant *)c;
    if (s == fmi2LastSuccessfulTime) {
        *value = p->time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus (other than fmi2LastSuccessfulTime)");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
