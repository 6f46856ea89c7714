"""Numerics study of the plant FMUs (issue 14): each FMU driven ALONE, natively, by inputs representative
of the full operation, its integrator and substep compared against a fine reference of the same FMU,
and its own cost per 1 ms doStep measured.

Why FMU by FMU: the closed loop is too sensitive to judge numerics (a 1e-12 change of the RLS
controller's P0 moves the full operation's peak force from 99 to 134 N), so a change of the plant's
numerics is judged where it is made: the same inputs, held over each 1 ms step as a master holds them,
into the FMU at a candidate setting and at a fine reference setting.

Inputs: the signals a full-operation run (scenarios/full_operation.toml, 13 s at 1 ms) fed each FMU
(controller.u and gear.w into the motor; motor.tau and cable.f into the gear; gear.x and gear.v into the
cable), plus synthetic profiles for the gear's extremes (free run, a load ramp to the conductor's
330 N, the self-locking screw under 500 N then driven against it, an end-stop impact and back-out).

Cost: scripts/step_driver.c over the FMU's own binary, timing fmi2DoStep alone (mean over a profile,
the best of `--repeats` runs: the least disturbed by other work on the machine).

    .venv/bin/python scripts/numerics_study.py [--repeats 3] [--quick]

prints one table per FMU (errors against the reference, cost per step; about 2 minutes). The choices,
the criteria and the tables are in models_src/<model>/README.md.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import cosim  # noqa: E402
from cosim.fmu_build import ensure_built  # noqa: E402

H = 1e-3  # [s] the macro step of every scenario
SOLVER = {"rk4": 1, "sdirk3": 2, "exact": 3}


# ---- the native driver ------------------------------------------------------------------------------

@dataclass
class Unpacked:
    binary: Path
    guid: str
    vr: dict[str, int]
    types: dict[str, str]


def unpack(fmu: Path, workdir: Path) -> Unpacked:
    from fmpy import extract, read_model_description

    md = read_model_description(str(fmu))
    unzipdir = Path(extract(str(fmu), str(workdir / fmu.stem)))
    binary = next(p for p in (unzipdir / "binaries").rglob(f"{md.coSimulation.modelIdentifier}.*"))
    return Unpacked(binary, md.guid, {v.name: v.valueReference for v in md.modelVariables},
                    {v.name: v.type for v in md.modelVariables})


def compile_driver(workdir: Path) -> Path:
    import fmpy

    exe = workdir / "step_driver"
    include = Path(fmpy.__file__).parent / "c-code"
    subprocess.check_call(["cc", "-O2", "-std=c99", f"-I{include}", str(ROOT / "scripts" / "step_driver.c"),
                           "-o", str(exe), "-ldl"])
    return exe


def drive(exe: Path, fmu: Unpacked, inputs: dict[str, np.ndarray], outputs: list[str], params: dict,
          workdir: Path, repeats: int = 1) -> tuple[dict[str, np.ndarray], float]:
    """The FMU stepped at H with `inputs` (one row per step, held over it): the outputs at t = 0 and
    after every step, and the best mean doStep time [us] of `repeats` runs."""
    names = list(inputs)
    table = np.column_stack([np.asarray(inputs[n], dtype=float) for n in names])
    steps = table.shape[0]
    in_file, out_file = workdir / "inputs.bin", workdir / "outputs.bin"
    table.tofile(in_file)
    args = [str(exe), str(fmu.binary), fmu.guid, repr(H), str(steps), str(in_file), str(out_file)]
    for name, value in params.items():
        kind = {"Integer": "i", "Enumeration": "i", "Boolean": "b"}.get(fmu.types[name], "r")
        args += [kind, str(fmu.vr[name]), repr(int(value) if kind != "r" else float(value))]
    args += ["--", *(str(fmu.vr[n]) for n in names), "--", *(str(fmu.vr[n]) for n in outputs)]
    costs = []
    for _ in range(repeats):
        run = subprocess.run(args, capture_output=True, text=True)
        if run.returncode != 0:
            raise RuntimeError(run.stderr.strip() or f"step_driver exit {run.returncode}")
        costs.append(float(run.stdout.strip()))
    values = np.fromfile(out_file).reshape(steps + 1, len(outputs))
    return {n: values[:, k] for k, n in enumerate(outputs)}, min(costs)


# ---- inputs -------------------------------------------------------------------------------------------

def full_operation_signals() -> dict[str, np.ndarray]:
    """What each FMU received in the full operation, row k the value held over step k."""
    variables = ["controller.u", "motor.tau", "gear.w", "gear.x", "gear.v", "cable.f"]
    frame = cosim.run(ROOT / "scenarios" / "full_operation.toml", {"record.variables": variables},
                      write_files=False).frame
    return {name: frame[name].to_numpy()[:-1] for name in variables}


def scenario_signals(name: str, variables: list[str]) -> dict[str, np.ndarray]:
    frame = cosim.run(ROOT / "scenarios" / name, {"record.variables": variables}, write_files=False).frame
    return {v: frame[v].to_numpy()[:-1] for v in variables}


def motor_driven(voltages: list[tuple[float, float]], wall: float | None, k_wall: float, x_start: float):
    """(tau, f) per step of a ServoMotor + GearTrain pair (their defaults) driven by piecewise-constant
    voltages [(seconds, volts)], against a wall k_wall (x - wall)+ (None: no wall): torques that the
    back-EMF limits as in the full operation, not a gear accelerating without bound."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    motor_fmu, gear_fmu = ensure_built(["ServoMotor", "GearTrain"])
    slaves, unpacked = [], tempfile.TemporaryDirectory(prefix="numerics-study-pair-")
    for path in (motor_fmu, gear_fmu):
        md = read_model_description(str(path))
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(Path(unpacked.name) / path.stem)),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=path.stem)
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        if path == gear_fmu:
            slave.setReal([vr["x_start"]], [x_start])
        slave.exitInitializationMode()
        slaves.append((slave, vr))
    (motor, mv), (gear, gv) = slaves
    tau_rows, f_rows, t = [], [], 0.0
    for seconds, volts in voltages:
        for _ in range(int(round(seconds / H))):
            w, x = gear.getReal([gv["w"], gv["x"]])
            tau = motor.getReal([mv["tau"]])[0]
            f = max(0.0, k_wall * (x - wall)) if wall is not None else 0.0
            motor.setReal([mv["u"], mv["w"]], [volts, w])
            gear.setReal([gv["tau"], gv["f"]], [tau, f])
            motor.doStep(t, H)
            gear.doStep(t, H)
            t += H
            tau_rows.append(tau)
            f_rows.append(f)
    for slave, _ in slaves:
        slave.terminate()
        slave.freeInstance()
    unpacked.cleanup()
    return {"tau": np.array(tau_rows), "f": np.array(f_rows)}


def gear_profiles(full: dict[str, np.ndarray], quick: bool) -> dict[str, tuple[dict, dict]]:
    """name -> (inputs tau [N.m], f [N] per step; parameters)."""
    profiles = {}
    n = int(round(3.0 / H)) if quick else len(full["motor.tau"])
    profiles["full operation"] = ({"tau": full["motor.tau"][:n], "f": full["cable.f"][:n]}, {})
    if not quick:  # the position-fed cut (2 mm/s) and force control through a tenfold stiffness jump
        for name in ("default.toml", "sine_force_stiffness_jump.toml"):
            sig = scenario_signals(name, ["motor.tau", "cable.f"])
            profiles[name.removesuffix(".toml")] = ({"tau": sig["motor.tau"], "f": sig["cable.f"]}, {})
    # 12 V from rest: the free run at the no-load speed (16 mm/s), into a 1e6 N/m wall at 2 mm, stalled
    # there (~1390 N), held by the self-locking screw at 0 V, backed out at -12 V
    profiles["12 V free run, stall at a wall, hold, back out"] = (
        motor_driven([(0.35, 12.0), (0.2, 0.0), (0.25, -12.0)], wall=2e-3, k_wall=1e6, x_start=0.0), {})
    # 12 V into the end stop (1e7 N/m at 10 mm) at the no-load speed, then backed out
    profiles["12 V into the end stop, back out"] = (
        motor_driven([(0.25, 12.0), (0.2, -12.0)], wall=None, k_wall=0.0, x_start=8e-3), {"x_start": 8e-3})
    return profiles


# ---- the studies ---------------------------------------------------------------------------------------

def errors(result, reference, names):
    """max |error| per output, and its share of the output's range over the profile."""
    out = {}
    for n in names:
        err = float(np.max(np.abs(result[n] - reference[n])))
        scale = float(np.max(np.abs(reference[n]))) or 1.0
        out[n] = (err, err / scale)
    return out


def study_gear(exe, gear, full, workdir, repeats, quick):
    """Errors: w relative to its largest value; the rigid chain's position l phi / ratio [um] (what the
    integrator accumulates); the blade x [um] while the blade carries load (|f| > 1 N; unloaded, the blade
    floats in the nut's 50 um play, its side set by friction forces near zero: a physical sensitivity, not
    the integrator's error, shown in the last column over the whole profile)."""
    outputs = ["w", "x", "v", "phi"]
    lever = 2e-3 / (2 * math.pi) / 10.0  # [m/rad] lead / (2 pi ratio): GearTrain defaults
    candidates = [("sdirk3", 5e-5), ("sdirk3", 1e-4), ("sdirk3", 2.5e-4), ("sdirk3", 5e-4), ("sdirk3", 1e-3),
                  ("rk4", 1e-5), ("rk4", 5e-5)]
    print("\n## GearTrain (quasi-static mesh, the default), reference: SDIRK3 at 1 us\n")
    print("| profile | method | substep [us] | w err (of max) | rigid-chain err [um] | x err under load [um] | "
          "x err anywhere [um] | us per 1 ms step |")
    print("|---|---|---|---|---|---|---|---|")
    worst = {}
    for name, (inputs, params) in gear_profiles(full, quick).items():
        loaded = np.r_[False, np.abs(inputs["f"]) > 1.0]  # row k + 1 is the state after step k
        reference, _ = drive(exe, gear, inputs, outputs, {**params, "solver_method": 2, "solver_step": 1e-6},
                             workdir)
        rows = [("rk4 (reference check)", 1e-6, 1)] + [(m, s_, SOLVER[m]) for m, s_ in candidates]
        for method, step, code in rows:
            try:
                result, cost = drive(exe, gear, inputs, outputs, {**params, "solver_method": code, "solver_step": step},
                                     workdir, repeats if name == "full operation" else 1)
            except RuntimeError as exc:
                print(f"| {name} | {method} | {step * 1e6:g} | failed: {str(exc)[:70]} | | | | |")
                worst[(method, step)] = None
                continue
            err_w = float(np.max(np.abs(result["w"] - reference["w"])) / np.max(np.abs(reference["w"])))
            err_chain = float(np.max(np.abs(result["phi"] - reference["phi"]))) * lever
            err_x = np.abs(result["x"] - reference["x"])
            err_loaded = float(np.max(err_x[loaded])) if loaded.any() else 0.0
            values = (err_w, err_chain, err_loaded)
            if not all(math.isfinite(v) for v in values):
                print(f"| {name} | {method} | {step * 1e6:g} | non-finite | | | | |")
                worst[(method, step)] = None
                continue
            shown_cost = f"{cost:.2f}" if name == "full operation" and step > 1e-6 else ""
            print(f"| {name} | {method} | {step * 1e6:g} | {err_w:.1e} | {err_chain * 1e6:.3f} | {err_loaded * 1e6:.3f} | "
                  f"{np.max(err_x) * 1e6:.3g} | {shown_cost} |")
            if step == 1e-6 or worst.get((method, step), 0) is None:
                continue
            old = worst.get((method, step), (0.0, 0.0, 0.0))
            worst[(method, step)] = tuple(max(a, b) for a, b in zip(old, values))
    print("\nworst over the profiles:")
    for (method, step), w in worst.items():
        print(f"  {method} {step * 1e6:g} us: " + ("failed" if w is None else
              f"w {w[0]:.1e} of max, rigid chain {w[1] * 1e6:.3f} um, x under load {w[2] * 1e6:.3f} um"))


def study_gear_compliant(exe, gear, full, workdir, quick):
    outputs = ["w", "x", "v"]
    n = int(round(3.0 / H)) if quick else len(full["motor.tau"])
    inputs = {"tau": full["motor.tau"][:n], "f": full["cable.f"][:n]}
    print("\n## GearTrain, compliant mesh (mesh_model 2), full operation, reference: SDIRK3 at 1 us\n")
    print("| method | substep [us] | max err w (of max) | max err x [um] | max err v (of max) | us per 1 ms step |")
    print("|---|---|---|---|---|---|")
    reference, _ = drive(exe, gear, inputs, outputs, {"mesh_model": 2, "solver_method": 2, "solver_step": 1e-6},
                         workdir)
    for step in (5e-5, 1e-4, 2.5e-4, 5e-4):
        result, cost = drive(exe, gear, inputs, outputs, {"mesh_model": 2, "solver_method": 2, "solver_step": step},
                             workdir)
        e = errors(result, reference, outputs)
        print(f"| sdirk3 | {step * 1e6:g} | {e['w'][1]:.1e} | {e['x'][0] * 1e6:.3g} | {e['v'][1]:.1e} | {cost:.2f} |")


def study_motor(exe, motor, full, workdir, repeats, quick):
    outputs = ["i", "tau"]
    n = int(round(3.0 / H)) if quick else len(full["controller.u"])
    inputs = {"u": full["controller.u"][:n], "w": full["gear.w"][:n]}
    print("\n## ServoMotor, full-operation inputs, reference: RK4 at 0.1 us\n")
    print("| method | substep [us] | max err i [A] (of max) | us per 1 ms step |")
    print("|---|---|---|---|")
    reference, _ = drive(exe, motor, inputs, outputs, {"solver_method": 1, "solver_step": 1e-7}, workdir)
    for method, step in (("rk4", 1e-5), ("rk4", 1e-4), ("sdirk3", 1e-4), ("exact", 1e-5)):
        result, cost = drive(exe, motor, inputs, outputs, {"solver_method": SOLVER[method], "solver_step": step},
                             workdir, repeats)
        e = errors(result, reference, outputs)
        shown = "(unused)" if method == "exact" else f"{step * 1e6:g}"
        print(f"| {method} | {shown} | {e['i'][0]:.2e} ({e['i'][1]:.1e}) | {cost:.3f} |")


def study_cable(exe, cable, full, workdir, repeats, quick):
    outputs = ["f", "cut_depth", "conductor_damage", "stripped_length"]
    n = int(round(3.0 / H)) if quick else len(full["gear.x"])
    inputs = {"x": full["gear.x"][:n], "v": full["gear.v"][:n]}
    # as the full operation has it; the blade rotating at its 5 rev/s from the start (the scenario switches
    # it on once the feed holds), so that the stripped length grows wherever the residue is through
    params = {"cutting": 1, "insulation_thickness": 3.3e-3, "rotation_speed": 5.0}
    print("\n## CablePlant, full-operation inputs (x, v), reference: 1 us substep\n")
    print("| solver_step [us] | max err f [N] (of max) | max err cut_depth [um] | max err damage [um] | "
          "us per 1 ms step |")
    print("|---|---|---|---|---|")
    reference, _ = drive(exe, cable, inputs, outputs, {**params, "solver_step": 1e-6}, workdir)
    for step in (1e-4, 2.5e-4, 5e-4, 1e-3):
        result, cost = drive(exe, cable, inputs, outputs, {**params, "solver_step": step}, workdir, repeats)
        e = errors(result, reference, outputs)
        print(f"| {step * 1e6:g} | {e['f'][0]:.2e} ({e['f'][1]:.1e}) | {e['cut_depth'][0] * 1e6:.2e} | "
              f"{e['conductor_damage'][0] * 1e6:.2e} | {cost:.3f} |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="cost runs per candidate (the best is shown)")
    parser.add_argument("--quick", action="store_true", help="the first 3 s of the full operation only")
    parser.add_argument("--only", choices=["motor", "gear", "cable"], action="append")
    args = parser.parse_args(argv)
    only = set(args.only or ["motor", "gear", "cable"])
    motor_fmu, gear_fmu, cable_fmu = ensure_built(["ServoMotor", "GearTrain", "CablePlant"])
    full = full_operation_signals()
    print(f"full operation: {len(full['motor.tau'])} steps; peak force {np.max(full['cable.f']):.1f} N, "
          f"travel {np.min(full['gear.x']) * 1e3:.3f}..{np.max(full['gear.x']) * 1e3:.3f} mm")
    with tempfile.TemporaryDirectory(prefix="numerics-study-") as tmp:
        workdir = Path(tmp)
        exe = compile_driver(workdir)
        if "motor" in only:
            study_motor(exe, unpack(motor_fmu, workdir), full, workdir, args.repeats, args.quick)
        if "gear" in only:
            gear = unpack(gear_fmu, workdir)
            study_gear(exe, gear, full, workdir, args.repeats, args.quick)
            study_gear_compliant(exe, gear, full, workdir, args.quick)
        if "cable" in only:
            study_cable(exe, unpack(cable_fmu, workdir), full, workdir, args.repeats, args.quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
