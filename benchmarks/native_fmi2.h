/* What the native contenders (native_loop.c, chain_loop.c) share: a logger that prints errors only, and
 * LOAD(f), which looks fmi2 function f up in the dlopen-ed binary `lib` (main returns 2 when it is missing). */
#ifndef NATIVE_FMI2_H
#define NATIVE_FMI2_H

#include <dlfcn.h>
#include <stdio.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)category;
    if (status > fmi2Warning) fprintf(stderr, "[%s] %s\n", name, message);
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) { fprintf(stderr, "no %s\n", #name); return 2; }

#endif
