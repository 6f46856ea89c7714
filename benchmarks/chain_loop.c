#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
/* The lower bound for the cheap chain: a plain C loop over N instances of one FMU binary (dlopen),
 * chained output -> input (instance i's output feeds instance i+1's input; instance 0's input is a
 * constant), stepped by fixed-step Jacobi with the FMI calls every master here makes at least:
 * per macro step and instance fmi2SetReal of its input, fmi2DoStep, then, after all have stepped,
 * fmi2GetReal of its output. Compiled by bench.py.
 *
 * usage: chain_loop BINARY.so GUID N STEPS STEP_SIZE VR_IN VR_OUT INPUT_VALUE
 * prints the microseconds per FMU-step (per instance and macro step) of the loop alone (instantiation,
 * initialization and freeing are outside the clock) and the last instance's output. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "native_fmi2.h"

#define MAX_N 256

int main(int argc, char **argv) {
    fmi2Component c[MAX_N];
    fmi2Real value[MAX_N + 1]; /* value[0]: the constant input; value[i + 1]: instance i's output */
    char name[32];
    int i;
    long k;
    if (argc != 9) { fprintf(stderr, "usage: chain_loop BINARY GUID N STEPS STEP VR_IN VR_OUT INPUT\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    int n = atoi(argv[3]);
    long steps = atol(argv[4]);
    double h = atof(argv[5]);
    fmi2ValueReference vr_in = (fmi2ValueReference)atol(argv[6]), vr_out = (fmi2ValueReference)atol(argv[7]);
    if (n < 1 || n > MAX_N) return 2;
    value[0] = atof(argv[8]);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    for (i = 0; i < n; i++) {
        snprintf(name, sizeof name, "f%d", i);
        c[i] = fmi2Instantiate(name, fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (!c[i]) return 3;
        fmi2SetupExperiment(c[i], fmi2False, 0.0, 0.0, fmi2False, 0.0);
        fmi2EnterInitializationMode(c[i]);
        fmi2ExitInitializationMode(c[i]);
        if (fmi2GetReal(c[i], &vr_out, 1, &value[i + 1]) > fmi2Warning) return 4;
    }
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < steps; k++) {
        for (i = 0; i < n; i++) {
            if (fmi2SetReal(c[i], &vr_in, 1, &value[i]) > fmi2Warning) return 4;
            if (fmi2DoStep(c[i], (double)k * h, h, fmi2True) > fmi2Warning) return 4;
        }
        for (i = 0; i < n; i++)
            if (fmi2GetReal(c[i], &vr_out, 1, &value[i + 1]) > fmi2Warning) return 4;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double seconds = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    printf("%.6f %.17g\n", 1e6 * seconds / ((double)steps * (double)n), value[n]);
    for (i = 0; i < n; i++) {
        fmi2Terminate(c[i]);
        fmi2FreeInstance(c[i]);
    }
    return 0;
}
