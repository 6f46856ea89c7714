#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
/* Drive one FMI 2.0 Co-Simulation FMU alone from a file of input values, natively (dlopen of its binary):
 * the FMU's own cost per doStep without any Python in the loop, and its outputs for an accuracy study.
 * Compiled and run by scripts/numerics_study.py. C99.
 *
 * usage: step_driver BINARY.so GUID STEP_SIZE N_STEPS INPUTS.bin OUTPUTS.bin
 *                    [r|i|b VR VALUE]... -- IN_VR... -- OUT_VR...
 *   r/i/b VR VALUE : a Real, Integer or Boolean parameter set before initialization
 *   INPUTS.bin   : N_STEPS rows of the IN_VR values (doubles, native byte order), held over each step
 *   OUTPUTS.bin  : N_STEPS + 1 rows of the OUT_VR values, at t = 0 and after every step
 * prints the mean time of one doStep [us] (only fmi2DoStep is timed, not the set and get around it) */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define MAX_VR 32

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    (void)category;
    if (status > fmi2Warning) fprintf(stderr, "[%s] %s\n", name, message);
}

static double seconds_between(const struct timespec *a, const struct timespec *b) {
    return (double)(b->tv_sec - a->tv_sec) + 1e-9 * (double)(b->tv_nsec - a->tv_nsec);
}

#define LOAD(name)                                                 \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);            \
    if (!name) {                                                   \
        fprintf(stderr, "no %s\n", #name);                         \
        return 2;                                                  \
    }

int main(int argc, char **argv) {
    fmi2ValueReference vr_in[MAX_VR], vr_out[MAX_VR], vr_real[MAX_VR], vr_int[MAX_VR];
    fmi2Real in[MAX_VR], out[MAX_VR], real_values[MAX_VR];
    fmi2ValueReference vr_bool[MAX_VR];
    fmi2Integer int_values[MAX_VR];
    fmi2Boolean bool_values[MAX_VR];
    size_t n_in = 0, n_out = 0, n_real = 0, n_int = 0, n_bool = 0;
    double timed = 0.0, h;
    long steps, k;
    int a = 7;
    FILE *inputs, *outputs;
    void *lib;
    if (argc < 9) return 2;
    lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) {
        fprintf(stderr, "%s\n", dlerror());
        return 2;
    }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2SetInteger) LOAD(fmi2SetBoolean) LOAD(fmi2GetReal) LOAD(fmi2DoStep)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    h = atof(argv[3]);
    steps = atol(argv[4]);
    while (a + 2 < argc && strcmp(argv[a], "--") != 0 && n_real < MAX_VR && n_int < MAX_VR && n_bool < MAX_VR) {
        if (argv[a][0] == 'r') {
            vr_real[n_real] = (fmi2ValueReference)atoi(argv[a + 1]);
            real_values[n_real++] = atof(argv[a + 2]);
        } else if (argv[a][0] == 'b') {
            vr_bool[n_bool] = (fmi2ValueReference)atoi(argv[a + 1]);
            bool_values[n_bool++] = atoi(argv[a + 2]) != 0;
        } else {
            vr_int[n_int] = (fmi2ValueReference)atoi(argv[a + 1]);
            int_values[n_int++] = atoi(argv[a + 2]);
        }
        a += 3;
    }
    for (a++; a < argc && strcmp(argv[a], "--") != 0 && n_in < MAX_VR; a++) vr_in[n_in++] = (fmi2ValueReference)atoi(argv[a]);
    for (a++; a < argc && n_out < MAX_VR; a++) vr_out[n_out++] = (fmi2ValueReference)atoi(argv[a]);
    inputs = fopen(argv[5], "rb");
    outputs = fopen(argv[6], "wb");
    if (!inputs || !outputs) return 2;
    {
        fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
        fmi2Component c = fmi2Instantiate("driver", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (!c) return 3;
        fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        fmi2EnterInitializationMode(c);
        if (n_real && fmi2SetReal(c, vr_real, n_real, real_values) > fmi2Warning) return 4;
        if (n_int && fmi2SetInteger(c, vr_int, n_int, int_values) > fmi2Warning) return 4;
        if (n_bool && fmi2SetBoolean(c, vr_bool, n_bool, bool_values) > fmi2Warning) return 4;
        if (fread(in, sizeof(double), n_in, inputs) != n_in) return 5;
        if (fmi2SetReal(c, vr_in, n_in, in) > fmi2Warning) return 4;
        if (fmi2ExitInitializationMode(c) > fmi2Warning) return 4;
        if (fmi2GetReal(c, vr_out, n_out, out) > fmi2Warning) return 4;
        fwrite(out, sizeof(double), n_out, outputs);
        for (k = 0; k < steps; k++) {
            struct timespec t0, t1;
            if (k > 0 && fread(in, sizeof(double), n_in, inputs) != n_in) return 5;
            if (fmi2SetReal(c, vr_in, n_in, in) > fmi2Warning) return 4;
            clock_gettime(CLOCK_MONOTONIC, &t0);
            if (fmi2DoStep(c, (double)k * h, h, fmi2True) > fmi2Warning) {
                fprintf(stderr, "doStep failed at step %ld\n", k);
                return 6;
            }
            clock_gettime(CLOCK_MONOTONIC, &t1);
            timed += seconds_between(&t0, &t1);
            if (fmi2GetReal(c, vr_out, n_out, out) > fmi2Warning) return 4;
            fwrite(out, sizeof(double), n_out, outputs);
        }
        printf("%.6f\n", 1e6 * timed / (double)steps);
        fmi2Terminate(c);
        fmi2FreeInstance(c);
    }
    fclose(inputs);
    fclose(outputs);
    return 0;
}
