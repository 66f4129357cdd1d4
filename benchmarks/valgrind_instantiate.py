"""Leak check of the FMUs' life cycle under valgrind.

A small C driver dlopens an FMU's binary and runs N cycles of

    instantiate -> (setupExperiment) -> enter/exit initialization -> doStep x2
    -> get state -> serialize -> deserialize -> set state -> free states
    -> a refused doStep (NaN input, error state) -> reset -> free instance

under `valgrind --leak-check=full`, and asserts 'definitely lost: 0' (or 'All heap blocks were
freed') and no memory errors.

    python benchmarks/valgrind_instantiate.py [--cycles 10000] [--fmi 2|3|both]
        [--model UVMSController] [--fmu-dir build/fmus]

Builds the FMUs first if they are missing (uvms build). Exit status 0 when clean.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DRIVER = r"""
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stdbool.h>
#include <stdarg.h>

typedef void *(*inst2_t)(const char *, int, const char *, const char *, const void *, int, int);
typedef void *(*inst3_t)(const char *, const char *, const char *, bool, bool, bool, bool,
                         const unsigned *, size_t, void *, void *, void *);
typedef int (*fn_c)(void *);
typedef void (*free_t)(void *);
typedef int (*setup2_t)(void *, int, double, double, int, double);
typedef int (*enter3_t)(void *, bool, double, double, bool, double);
typedef int (*step2_t)(void *, double, double, int);
typedef int (*step3_t)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*getst_t)(void *, void **);
typedef int (*setst_t)(void *, void *);
typedef int (*size_t_t)(void *, void *, size_t *);
typedef int (*ser_t)(void *, void *, unsigned char *, size_t);
typedef int (*deser_t)(void *, const unsigned char *, size_t, void **);
typedef int (*setr_t)(void *, const unsigned *, size_t, const double *);
typedef int (*setr3_t)(void *, const unsigned *, size_t, const double *, size_t);

static long messages;
static void logger2(void *env, const char *name, int status, const char *cat, const char *msg, ...)
{ (void)env; (void)name; (void)status; (void)cat; (void)msg; messages++; }
static void logger3(void *env, int status, const char *cat, const char *msg)
{ (void)env; (void)status; (void)cat; (void)msg; messages++; }

typedef struct { void *logger, *alloc, *free, *step_finished, *env; } cb2_t;

#define SYM(T, name) T name = (T)dlsym(lib, #name); if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }

int main(int argc, char **argv)
{
    if (argc != 6) { fprintf(stderr, "usage: driver SO VERSION TOKEN CYCLES NAN_VR\n"); return 2; }
    const char *so = argv[1], *token = argv[3];
    int version = atoi(argv[2]);
    long cycles = atol(argv[4]);
    unsigned nan_vr = (unsigned)atol(argv[5]);
    void *lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    long failures = 0;
    double nan = NAN;
    if (version == 2) {
        SYM(inst2_t, fmi2Instantiate) SYM(free_t, fmi2FreeInstance) SYM(setup2_t, fmi2SetupExperiment)
        SYM(fn_c, fmi2EnterInitializationMode) SYM(fn_c, fmi2ExitInitializationMode)
        SYM(step2_t, fmi2DoStep) SYM(getst_t, fmi2GetFMUstate) SYM(setst_t, fmi2SetFMUstate)
        SYM(getst_t, fmi2FreeFMUstate) SYM(size_t_t, fmi2SerializedFMUstateSize)
        SYM(ser_t, fmi2SerializeFMUstate) SYM(deser_t, fmi2DeSerializeFMUstate) SYM(fn_c, fmi2Reset)
        SYM(setr_t, fmi2SetReal)
        cb2_t cb = {(void *)logger2, (void *)calloc, (void *)free, NULL, NULL};
        for (long i = 0; i < cycles; i++) {
            void *c = fmi2Instantiate("leak", 1, token, "file:///tmp", &cb, 0, 0);
            if (!c) { failures++; continue; }
            int st = fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0);
            st |= fmi2EnterInitializationMode(c) | fmi2ExitInitializationMode(c);
            st |= fmi2DoStep(c, 0.0, 0.01, 1) | fmi2DoStep(c, 0.01, 0.01, 1);
            void *s = NULL, *s2 = NULL;
            size_t n = 0;
            st |= fmi2GetFMUstate(c, &s) | fmi2SerializedFMUstateSize(c, s, &n);
            unsigned char *buf = malloc(n);
            st |= fmi2SerializeFMUstate(c, s, buf, n) | fmi2DeSerializeFMUstate(c, buf, n, &s2);
            st |= fmi2SetFMUstate(c, s2) | fmi2FreeFMUstate(c, &s) | fmi2FreeFMUstate(c, &s2);
            free(buf);
            if (st != 0) failures++;
            fmi2SetReal(c, &nan_vr, 1, &nan);
            if (fmi2DoStep(c, 0.02, 0.01, 1) != 3) failures++; /* refused: fmi2Error */
            if (fmi2Reset(c) != 0) failures++;
            fmi2FreeInstance(c);
        }
    } else {
        SYM(inst3_t, fmi3InstantiateCoSimulation) SYM(free_t, fmi3FreeInstance)
        SYM(enter3_t, fmi3EnterInitializationMode) SYM(fn_c, fmi3ExitInitializationMode)
        SYM(step3_t, fmi3DoStep) SYM(getst_t, fmi3GetFMUState) SYM(setst_t, fmi3SetFMUState)
        SYM(getst_t, fmi3FreeFMUState) SYM(size_t_t, fmi3SerializedFMUStateSize)
        SYM(ser_t, fmi3SerializeFMUState) SYM(deser_t, fmi3DeserializeFMUState) SYM(fn_c, fmi3Reset)
        SYM(setr3_t, fmi3SetFloat64)
        for (long i = 0; i < cycles; i++) {
            void *c = fmi3InstantiateCoSimulation("leak", token, "/tmp/", 0, 0, 0, 0, NULL, 0, NULL,
                                                  (void *)logger3, NULL);
            if (!c) { failures++; continue; }
            bool ev, term, early;
            double last;
            int st = fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0) | fmi3ExitInitializationMode(c);
            st |= fmi3DoStep(c, 0.0, 0.01, 1, &ev, &term, &early, &last);
            st |= fmi3DoStep(c, 0.01, 0.01, 1, &ev, &term, &early, &last);
            void *s = NULL, *s2 = NULL;
            size_t n = 0;
            st |= fmi3GetFMUState(c, &s) | fmi3SerializedFMUStateSize(c, s, &n);
            unsigned char *buf = malloc(n);
            st |= fmi3SerializeFMUState(c, s, buf, n) | fmi3DeserializeFMUState(c, buf, n, &s2);
            st |= fmi3SetFMUState(c, s2) | fmi3FreeFMUState(c, &s) | fmi3FreeFMUState(c, &s2);
            free(buf);
            if (st != 0) failures++;
            fmi3SetFloat64(c, &nan_vr, 1, &nan, 1);
            if (fmi3DoStep(c, 0.02, 0.01, 1, &ev, &term, &early, &last) != 3) failures++;
            if (fmi3Reset(c) != 0) failures++;
            fmi3FreeInstance(c);
        }
    }
    dlclose(lib);
    printf("cycles %ld failures %ld messages %ld\n", cycles, failures, messages);
    return failures ? 1 : 0;
}
"""


def ensure_fmus(fmu_dir: Path) -> None:
    if not all((fmu_dir / f"fmi{v}" / "UVMSController.fmu").exists() for v in (2, 3)):
        from uvms_fmu.fmu.build import build

        build("both", out=fmu_dir)


def check(fmu: Path, version: int, cycles: int, work: Path) -> tuple[bool, str]:
    from fmpy import extract, read_model_description

    md = read_model_description(str(fmu))
    token = md.guid
    d = Path(extract(str(fmu), str(work / f"fmu{version}")))
    platform = "linux64" if version == 2 else "x86_64-linux"
    so = d / "binaries" / platform / f"{md.coSimulation.modelIdentifier}.so"
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type in ("Real", "Float64")]
    driver = work / "driver"
    if not driver.exists():
        (work / "driver.c").write_text(DRIVER)
        subprocess.run(["gcc", "-O1", "-g", "-o", str(driver), str(work / "driver.c"), "-ldl", "-lm"],
                       check=True)
    cmd = ["valgrind", "--leak-check=full", "--error-exitcode=99", str(driver), str(so),
           str(version), token, str(cycles), str(inputs[0].valueReference)]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    log = r.stderr + r.stdout
    lost = re.search(r"definitely lost: ([0-9,]+) bytes", log)
    clean = ("All heap blocks were freed" in log) or (lost is not None and lost.group(1) == "0")
    errors = re.search(r"ERROR SUMMARY: ([0-9,]+) errors", log)
    ok = r.returncode == 0 and clean and errors is not None and errors.group(1) == "0"
    summary = (f"FMI {version} {md.coSimulation.modelIdentifier}: {cycles} cycles in "
               f"{time.perf_counter() - t0:.1f} s, definitely lost: "
               f"{lost.group(1) if lost else '0 (all heap blocks freed)'} bytes, "
               f"{errors.group(1) if errors else '?'} errors, exit {r.returncode}")
    return ok, summary + ("" if ok else "\n" + log[-3000:])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=10000)
    ap.add_argument("--fmi", choices=("2", "3", "both"), default="both")
    ap.add_argument("--model", default="UVMSController")
    ap.add_argument("--fmu-dir", type=Path, default=ROOT / "build" / "fmus")
    args = ap.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("valgrind not found", file=sys.stderr)
        return 2
    ensure_fmus(args.fmu_dir)
    versions = (2, 3) if args.fmi == "both" else (int(args.fmi),)
    ok_all = True
    with tempfile.TemporaryDirectory() as tmp:
        for v in versions:
            ok, summary = check(args.fmu_dir / f"fmi{v}" / f"{args.model}.fmu", v, args.cycles, Path(tmp))
            print(summary, flush=True)
            ok_all &= ok
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
