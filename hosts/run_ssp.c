/*
 * run_ssp: a C host for tremor-cosim's exported SSPs, on OSP libcosim's C API (libcosimc,
 * the library the libcosimpy wheel ships). It runs the whole loop of an .ssp archive (or an
 * unpacked SSP folder) with the step size and parameter bindings the SSP states, and
 * prints one CSV row per step: time and the requested Real variables. Only the CSV goes to
 * standard output: libcosim's log (warnings and worse) and the FMUs' messages go to
 * standard error.
 *
 *     run_ssp SSP N_STEPS INSTANCE.VARIABLE [INSTANCE.VARIABLE ...]
 *
 * Build and run: see README ("A C host"). The declarations below are the few libcosimc
 * functions used, as libcosimc's cosim.h declares them (the wheel ships no header).
 */
#define _POSIX_C_SOURCE 200809L /* dup, dup2, fdopen */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef struct cosim_execution_s cosim_execution;
typedef struct cosim_observer_s cosim_observer;
typedef int cosim_slave_index;
typedef uint32_t cosim_value_reference;
typedef int64_t cosim_time_point; /* ns */
#define SLAVE_NAME_MAX_SIZE 1024
typedef struct {
    char name[SLAVE_NAME_MAX_SIZE];
    cosim_slave_index index;
} cosim_slave_info;
typedef struct {
    char name[SLAVE_NAME_MAX_SIZE];
    cosim_value_reference reference;
    int type;      /* 0 real, 1 integer, 2 string, 3 boolean */
    int causality;
    int variability;
} cosim_variable_description;

void cosim_log_set_output_level(int level); /* 0 trace .. 3 warning .. 5 fatal */
cosim_execution *cosim_ssp_execution_create(const char *ssp_path, bool start_time_defined,
                                            cosim_time_point start_time);
int cosim_execution_destroy(cosim_execution *execution);
int cosim_execution_get_num_slaves(cosim_execution *execution);
int cosim_execution_get_slave_infos(cosim_execution *execution, cosim_slave_info infos[], size_t num_slaves);
int cosim_slave_get_num_variables(cosim_execution *execution, cosim_slave_index slave);
int cosim_slave_get_variables(cosim_execution *execution, cosim_slave_index slave,
                              cosim_variable_description variables[], size_t num_variables);
cosim_observer *cosim_last_value_observer_create(void);
int cosim_observer_destroy(cosim_observer *observer);
int cosim_execution_add_observer(cosim_execution *execution, cosim_observer *observer);
int cosim_execution_step(cosim_execution *execution, size_t num_steps);
int cosim_observer_slave_get_real(cosim_observer *observer, cosim_slave_index slave,
                                  const cosim_value_reference variables[], size_t nv, double values[]);
const char *cosim_last_error_message(void);

typedef struct {
    cosim_slave_index slave;
    cosim_value_reference reference;
} Signal;

static int die(const char *what) {
    fprintf(stderr, "run_ssp: %s: %s\n", what, cosim_last_error_message());
    return 1;
}

/* INSTANCE.VARIABLE -> slave index and value reference of a Real variable */
static int find_signal(cosim_execution *execution, const char *spec, Signal *out) {
    const char *dot = strchr(spec, '.');
    if (dot == NULL) {
        fprintf(stderr, "run_ssp: %s: expected INSTANCE.VARIABLE\n", spec);
        return 1;
    }
    int n = cosim_execution_get_num_slaves(execution);
    cosim_slave_info *infos = calloc((size_t)n, sizeof *infos);
    cosim_execution_get_slave_infos(execution, infos, (size_t)n);
    int found = 1;
    for (int i = 0; i < n && found; i++) {
        if (strlen(infos[i].name) != (size_t)(dot - spec) || strncmp(infos[i].name, spec, (size_t)(dot - spec)) != 0)
            continue;
        int nv = cosim_slave_get_num_variables(execution, infos[i].index);
        cosim_variable_description *vars = calloc((size_t)nv, sizeof *vars);
        cosim_slave_get_variables(execution, infos[i].index, vars, (size_t)nv);
        for (int j = 0; j < nv; j++) {
            if (vars[j].type == 0 && strcmp(vars[j].name, dot + 1) == 0) {
                out->slave = infos[i].index;
                out->reference = vars[j].reference;
                found = 0;
                break;
            }
        }
        free(vars);
    }
    free(infos);
    if (found) fprintf(stderr, "run_ssp: no Real variable %s in the SSP\n", spec);
    return found;
}

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: %s SSP N_STEPS INSTANCE.VARIABLE [INSTANCE.VARIABLE ...]\n", argv[0]);
        return 2;
    }
    long n_steps = strtol(argv[2], NULL, 10);
    /* the CSV on the original standard output; everything else printed there (libcosim's
     * console log, the FMUs' Python) moves to standard error */
    int csv_fd = dup(STDOUT_FILENO);
    FILE *csv = csv_fd < 0 ? NULL : fdopen(csv_fd, "w");
    if (csv == NULL || dup2(STDERR_FILENO, STDOUT_FILENO) < 0) {
        perror("run_ssp: standard output");
        return 1;
    }
    cosim_log_set_output_level(3);
    cosim_execution *execution = cosim_ssp_execution_create(argv[1], false, 0);
    if (execution == NULL) return die("cannot load the SSP");
    cosim_observer *observer = cosim_last_value_observer_create();
    if (observer == NULL || cosim_execution_add_observer(execution, observer) != 0) return die("observer");
    int n_signals = argc - 3;
    Signal *signals = calloc((size_t)n_signals, sizeof *signals);
    for (int i = 0; i < n_signals; i++)
        if (find_signal(execution, argv[3 + i], &signals[i])) return 1;
    fprintf(csv, "step");
    for (int i = 0; i < n_signals; i++) fprintf(csv, ",%s", argv[3 + i]);
    fprintf(csv, "\n");
    for (long k = 1; k <= n_steps; k++) {
        if (cosim_execution_step(execution, 1) != 0) return die("step failed");
        fprintf(csv, "%ld", k);
        for (int i = 0; i < n_signals; i++) {
            double value;
            cosim_observer_slave_get_real(observer, signals[i].slave, &signals[i].reference, 1, &value);
            fprintf(csv, ",%.17g", value);
        }
        fprintf(csv, "\n");
    }
    free(signals);
    cosim_observer_destroy(observer);
    cosim_execution_destroy(execution);
    return fclose(csv) == 0 ? 0 : 1;
}
