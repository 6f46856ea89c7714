#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
/* The lower bound for one FMU: a plain C loop over the FMU's own binary (dlopen), setting the inputs,
 * stepping and reading the outputs every macro step, as a master must. Compiled by bench.py.
 * usage: native_loop BINARY.so GUID STEPS STEP_SIZE VR_IN1 VALUE1 [VR_IN2 VALUE2] -- VR_OUT...   */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "native_fmi2.h"

int main(int argc, char **argv) {
    fmi2ValueReference vr_in[8], vr_out[16];
    fmi2Real in[8], out[16];
    size_t n_in = 0, n_out = 0;
    int a = 5, k;
    if (argc < 6) return 2;
    void *lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    long steps = atol(argv[3]);
    double h = atof(argv[4]);
    while (a < argc && strcmp(argv[a], "--") != 0) { vr_in[n_in] = (fmi2ValueReference)atoi(argv[a]); in[n_in++] = atof(argv[a + 1]); a += 2; }
    for (a++; a < argc; a++) vr_out[n_out++] = (fmi2ValueReference)atoi(argv[a]);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("native", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
    if (!c) return 3;
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    fmi2SetReal(c, vr_in, n_in, in);
    fmi2ExitInitializationMode(c);
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < steps; k++) {
        if (fmi2SetReal(c, vr_in, n_in, in) > fmi2Warning) return 4;
        if (fmi2DoStep(c, k * h, h, fmi2True) > fmi2Warning) return 4;
        if (fmi2GetReal(c, vr_out, n_out, out) > fmi2Warning) return 4;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double seconds = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    printf("%.6f\n", 1e6 * seconds / (double)steps);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    return 0;
}
