"""The rendering of benchmarks/bench.py's results: RESULTS.md with every target met or missed and
where the misses come from, computed from the measured numbers (nothing here is measured)."""

from __future__ import annotations

import numpy as np

# what the benchmark measures, shared with bench.py
STOP, STEP = 13.0, 1e-3  # [s] the closed loop and the open-loop chain
N_STEPS = int(round(STOP / STEP))
KERNELS = ("python", "compiled")  # the scenario key simulation.kernel; "python" is the interpreted loop
OURS_CHAIN = {"python": "ours, python kernel (no recording)", "compiled": "ours, compiled kernel (no recording)"}
SECTIONS = ("chain", "closed", "sweep", "openloop", "onefmu", "memory", "sweeps", "cable")


CHAIN_TARGET_N = ("5", "10")
SPLIT_LABELS = {"fmu": "FMU calls", "controller": "controller (RLS block)", "recording": "recording",
                "master": "master (the rest)", "kernel": "compiled kernel (FMU calls, loop, exchange: C)",
                "blocks": "Python blocks (controller, reference)"}
CLOSED_TARGET_RTF = 100.0
SWEEP_TARGET_RPM = 300.0


def _fmt(value, spec=".2f", none="—"):
    return none if value is None else format(value, spec)


def _linear(us_by_n: dict) -> tuple[float, float] | None:
    """(µs per macro step independent of N, µs per FMU-step): the least-squares line through the macro
    step's time against N; None with fewer than two N, or when noise makes either part negative."""
    points = [(int(n), v * int(n)) for n, v in us_by_n.items() if v is not None]
    if len(points) < 2:
        return None
    xs, ys = np.array([p[0] for p in points], float), np.array([p[1] for p in points], float)
    per_fmu, fixed = np.polyfit(xs, ys, 1)
    return (float(fixed), float(per_fmu)) if fixed >= 0 and per_fmu >= 0 else None


def targets(r: dict) -> list[dict]:
    """Every target: what it asks, what was measured, met / missed / not measured / not available."""
    rows = []
    ch = r.get("chain")
    for kernel, name in OURS_CHAIN.items():
        for n in CHAIN_TARGET_N:
            row = {"target": f"cheap chain, N = {n}: ours ({kernel} kernel) / Ecos ≤ 1.0", "key": ("chain", kernel, n)}
            if not ch:
                row.update(measured="—", status="not measured")
            elif name in ch["unavailable"]:
                row.update(measured="—", status="not available")
            else:
                ratio = ch["ratios"][f"{kernel}/ecos"].get(n)
                row.update(measured=_fmt(ratio), value=ratio,
                           status="not measured" if ratio is None else "met" if ratio <= 1.0 else "missed")
            rows.append(row)
    cl = r.get("closed_loop_full_recording")
    for kernel in KERNELS:
        row = {"target": f"closed loop, full operation, RLS controller, full recording ({kernel} kernel): "
                         f"≥ {CLOSED_TARGET_RTF:.0f}× real time", "key": ("closed", kernel)}
        if not cl:
            row.update(measured="—", status="not measured")
        elif kernel in cl["unavailable"]:
            row.update(measured="—", status="not available")
        elif kernel not in cl["kernels"]:
            row.update(measured="—", status="not measured")
        else:
            rtf = cl["kernels"][kernel]["real_time_factor"]
            row.update(measured=f"{rtf:.1f}×", value=rtf, status="met" if rtf >= CLOSED_TARGET_RTF else "missed")
        rows.append(row)
    cr = r.get("cable_ring")
    row = {"target": "the cable's ring: the full operation's closed loop ≤ 1.5× its time before the ring", "key": ("cable",)}
    if not cr:
        row.update(measured="—", status="not measured")
    elif "unavailable" in cr or "error" in cr:
        row.update(measured="—", status="not available")
    else:
        row.update(measured=f"{cr['loop_ratio']:.2f}× ({cr['loop_ratio_delayed_release']:.2f}× released by a delay)",
                   value=cr["loop_ratio"], status="met" if cr["loop_ratio"] <= 1.5 else "missed")
    rows.append(row)
    sw = r.get("sweep_full_operation")
    row = {"target": f"sweep of the full operation, {sw['workers'] if sw else 2} workers: "
                     f"≥ {SWEEP_TARGET_RPM:.0f} runs per minute", "key": ("sweep",)}
    if not sw:
        row.update(measured="—", status="not measured")
    else:
        rpm = sw["runs_per_minute"]
        row.update(measured=f"{rpm:.0f}", value=rpm, status="met" if rpm >= SWEEP_TARGET_RPM and sw["ok"] == sw["runs"]
                   else "missed")
    rows.append(row)
    ol = r.get("open_loop")
    if ol:
        ratio = ol["ratio_ours_to_libcosim"]
        rows.append({"target": "open-loop plant chain: ours / libcosim ≤ 1.0", "key": ("openloop",),
                     "measured": f"{ratio:.2f}", "value": ratio, "status": "met" if ratio <= 1.0 else "missed"})
    sws = r.get("sweep")
    if sws:
        rows.append({"target": "default-scenario sweep: scaling 1 → 2 workers ≥ 1.8×", "key": ("scaling",),
                     "measured": f"{sws['scaling_2_workers']:.2f}×", "value": sws["scaling_2_workers"],
                     "status": "met" if sws["scaling_2_workers"] >= 1.8 else "missed"})
        rows.append({"target": "default-scenario sweep: Dask ≤ 15 % slower than the process pool", "key": ("dask",),
                     "measured": f"{sws['dask_vs_pool_slowdown_pct']:.1f} %", "value": sws["dask_vs_pool_slowdown_pct"],
                     "status": "met" if sws["dask_vs_pool_slowdown_pct"] <= 15.0 else "missed"})
    return rows


def why_missed(r: dict, rows: list[dict]) -> list[str]:
    """One paragraph per missed target (or one not available), computed from the measured numbers."""
    out = []
    ch, cl, sw, sws = r.get("chain"), r.get("closed_loop_full_recording"), r.get("sweep_full_operation"), r.get("sweep")
    for row in rows:
        key = row["key"]
        if row["status"] == "not available" and key[0] == "cable":
            cr = r["cable_ring"]
            out.append(f"- {row['target']}: not measured ({cr.get('unavailable') or cr.get('error')}).")
            continue
        if row["status"] == "not available":
            reason = (ch or {}).get("unavailable", {}).get(OURS_CHAIN.get(key[1], ""), "") if key[0] == "chain" else \
                (cl or {}).get("unavailable", {}).get(key[1], "")
            out.append(f"- {row['target']}: not measured, the {key[1]} kernel is not available in this checkout "
                       f"({reason}).")
            continue
        if row["status"] != "missed":
            continue
        if key[0] == "chain":
            kernel, n = key[1], key[2]
            us = ch["us_per_fmu_step"]
            ours, ecos = us[OURS_CHAIN[kernel]][n], us["Ecos (ecospy)"][n]
            lib, nat = us["libcosim (libcosimpy)"].get(n), us["native C loop (chain_loop.c)"].get(n)
            text = (f"- {row['target']}: {row['measured']}. Ours takes {ours:.2f} µs per FMU-step, Ecos "
                    f"{ecos:.2f}")
            if lib is not None:
                text += f", libcosim {lib:.2f}"
            if nat is not None:
                text += (f"; the FMU's own calls (the native loop, {nat:.2f} µs) leave our master "
                         f"{ours - nat:.2f} µs of its own per FMU-step against Ecos's {ecos - nat:.2f}")
                if ecos - nat > 0:
                    text += f" ({(ours - nat) / (ecos - nat):.1f}×)"
            fit_ours, fit_ecos = _linear(us[OURS_CHAIN[kernel]]), _linear(us["Ecos (ecospy)"])
            if fit_ours and fit_ecos:
                text += (f". Fitted over N (least squares): ours {fit_ours[0]:.1f} µs per macro step whatever N, "
                         f"plus {fit_ours[1]:.2f} µs per FMU-step; Ecos {fit_ecos[0]:.1f} plus {fit_ecos[1]:.2f}: "
                         f"at N = {n} the part per FMU makes {(fit_ours[1] - fit_ecos[1]) * int(n):+.1f} µs per "
                         f"macro step of the difference, the fixed part {fit_ours[0] - fit_ecos[0]:+.1f}")
            else:
                text += (". The times over N do not fit a fixed part plus a part per FMU with both positive (noise): "
                         "no split into the two")
            rec = us.get("ours, python kernel (recording every output)", {}).get(n)
            if kernel == "python" and rec is not None:
                text += f". Recording every output adds {rec - ours:+.2f} µs per FMU-step"
            out.append(text + ".")
        elif key[0] == "closed":
            kernel = key[1]
            k = cl["kernels"][kernel]
            budget = 1e6 * STOP / CLOSED_TARGET_RTF / N_STEPS
            text = (f"- {row['target']}: {row['measured']}. {CLOSED_TARGET_RTF:.0f}× needs ≤ {budget:.1f} µs per "
                    f"macro step; the full operation took {k['us_per_step']:.1f} µs recording "
                    f"{cl['recorded_columns']} columns")
            split = cl.get("split_us_per_step", {}).get(kernel)
            if split:
                parts = sorted(split.items(), key=lambda kv: -kv[1])
                text += ", of which " + ", ".join(f"{SPLIT_LABELS.get(name, name)} {value:.1f}" for name, value in parts)
                over = [SPLIT_LABELS.get(name, name) for name, value in split.items() if value > budget]
                if len(over) == 1:
                    text += f". The {over[0]} alone exceed the whole budget"
                elif over:
                    text += f". Each of {', '.join(over)} alone exceeds the whole budget"
                fmu = split.get("fmu", split.get("kernel", 0.0))
                if fmu > 0:
                    alone = "the FMUs' calls" if "fmu" in split else "the C side (FMU calls, loop, exchange)"
                    text += (f"; with everything else free, {alone} alone would allow "
                             f"{1e6 * STOP / (fmu * N_STEPS):.0f}× real time")
            one = r.get("one_fmu")
            if one:
                text += f" (GearTrain alone in a native C loop: {one['native_us_per_step']:.1f} µs per step)"
            out.append(text + ".")
        elif key[0] == "sweep":
            per_run_budget = sw["workers"] * 60.0 / SWEEP_TARGET_RPM
            text = (f"- {row['target']}: {row['measured']} ({sw['ok']} of {sw['runs']} runs ok, "
                    f"{sw['elapsed_s']:.1f} s). {SWEEP_TARGET_RPM:.0f} runs per minute on {sw['workers']} workers "
                    f"need ≤ {per_run_budget:.2f} s per run and worker; a run's task took {sw['task_mean_s']:.2f} s "
                    "in its worker")
            if sw.get("simulation_s"):
                sim = sw["simulation_s"]
                text += (f", its simulation alone {sim:.2f} s (13 s at {STOP / sim:.0f}× real time), so "
                         f"{sw['task_mean_s'] - sim:.2f} s went to the child process, the analysis and the frame. "
                         f"At the simulation's speed alone {sw['workers']} workers would do at most "
                         f"{sw['workers'] * 60.0 / sim:.0f} runs per minute")
            ideal = sw["runs"] * sw["task_mean_s"] / sw["workers"]
            text += (f"; beyond the runs' own time ({ideal:.1f} s on {sw['workers']} workers), "
                     f"{sw['elapsed_s'] - ideal:.1f} s of the {sw['elapsed_s']:.1f} s went to starting the pool, "
                     "scheduling and the sweep's summary")
            if sw.get("cores") and sw["cores"] < sw["workers"]:
                text += f" (this machine has {sw['cores']} cores)"
            out.append(text + ".")
        elif key[0] == "openloop":
            ol = r["open_loop"]
            delta = 1e6 * (ol["median_s"]["ours (Jacobi, recording cable.f)"] -
                           ol["median_s"]["libcosim (libcosimpy)"]) / N_STEPS
            text = (f"- {row['target']}: {row['measured']}: ours {delta:+.1f} µs per macro step against libcosim's "
                    f"{1e6 * ol['median_s']['libcosim (libcosimpy)'] / N_STEPS:.1f}")
            one = r.get("one_fmu")
            if one:
                text += f", while GearTrain alone takes {one['native_us_per_step']:.1f} µs per step in a native loop"
            out.append(text + ".")
        elif key[0] == "cable":
            cr = r["cable_ring"]
            out.append(f"- {row['target']}: {row['measured']}. The cable's own calls take {cr['ratio']:.2f}× the earlier "
                       "cable's; released by a delay instead of the condition on the cable's strip_state the loop takes "
                       f"{cr['loop_ratio_delayed_release']:.2f}×: the rest is the master's per-step check of a condition "
                       "on an FMU's output, which hands every such step from the compiled kernel back to Python.")
        elif key[0] == "scaling":
            out.append(f"- {row['target']}: {row['measured']} on {r['machine']['cores']} cores.")
        elif key[0] == "dask":
            rates = sws["runs_per_minute"]
            pool, dask = rates.get("process pool, 2 workers"), rates.get("Dask LocalCluster, 2 workers")
            text = f"- {row['target']}: {row['measured']}"
            if pool and dask:
                extra = sws["runs"] * 60.0 * (1.0 / dask - 1.0 / pool)  # [s] over the whole sweep
                text += (f". Dask took {extra:.1f} s longer for the {sws['runs']} runs ({1e3 * extra / sws['runs']:.0f} ms "
                         f"a run, against {1e3 * 60.0 / pool:.0f} ms a run on the pool)")
                fixed = sws.get("dask_start_close_s")
                if fixed is not None:
                    rest = max(0.0, extra - fixed)
                    text += (f": {fixed:.1f} s of it its LocalCluster's start and close (timed alone), the rest "
                             f"{1e3 * rest / sws['runs']:.0f} ms a run of scheduling, task transfer and the workers' "
                             "first imports; the fixed part weighs less the longer the sweep")
            out.append(text + ".")
    return out or ["- None: every target measured in this run is met."]


def _remarks(section: dict, unavailable: bool = True) -> list[str]:
    """A section's lines on contenders not available, its notes and its errors."""
    lines = [f"- {name}: not available: {reason}" for name, reason in section["unavailable"].items()] if unavailable else []
    lines += [f"- {name}: {note}" for name, note in section["notes"].items()]
    return lines + [f"- error, {name}: {error}" for name, error in section["errors"].items()]


def render(r: dict) -> str:
    m = r["machine"]
    lines = [
        "# Benchmark results",
        "",
        f"Written by `benchmarks/bench.py` from its run of {r.get('date', 'unknown date')}"
        + (f" (sections measured then: {', '.join(r['sections_measured'])}"
           + ("; the others are of an earlier run" if r.get("merged") else "") + ")"
           if r.get("sections_measured") and len(r["sections_measured"]) < len(SECTIONS) else "") + ".",
        f"Machine: {m['cpu']}, {m['cores']} cores, {m['memory']}; Python {m['python']}, numpy {m['numpy']}; "
        f"{m['platform']}. Medians of {r['repeats']} alternating repeats; the machine is shared."
        + (" Quick mode (fewer repeats, shorter sweeps)." if r.get("quick") else ""),
        "",
        "## Targets",
        "",
        "| target | measured | |",
        "|---|---|---|",
    ]
    rows = targets(r)
    for row in rows:
        lines.append(f"| {row['target']} | {row['measured']} | {row['status']} |")

    ch = r.get("chain")
    if ch:
        ns = [str(n) for n in ch["n"]]
        lines += ["", f"## Cheap chain: N instances of {ch['fmu']}, y → u, {ch['stop_s']:g} s at "
                  f"{ch['step_s'] * 1e3:g} ms ({ch['steps']:,} macro steps), Jacobi", "",
                  f"Each contender in a fresh process pinned to core {ch['core']} (`taskset`), the contenders "
                  f"alternating over {ch['repeats']} repeats; medians. µs per FMU-step = the loop's wall time / "
                  "(macro steps × N).", "",
                  "| contender | " + " | ".join(f"N = {n}" for n in ns) + " |", "|---|" + "---|" * len(ns)]
        for name, per_n in ch["us_per_fmu_step"].items():
            if name in ch["unavailable"]:
                lines.append(f"| {name} | " + " | ".join("not available" for _ in ns) + " |")
            else:
                lines.append(f"| {name} | " + " | ".join(_fmt(per_n.get(n), ".3f") for n in ns) + " |")
        lines += ["", "| ratio | " + " | ".join(f"N = {n}" for n in ns) + " |", "|---|" + "---|" * len(ns)]
        for label, ratios in ch["ratios"].items():
            kernel, other = label.split("/")
            if OURS_CHAIN[kernel] in ch["unavailable"]:
                continue
            names = {"ecos": "Ecos", "libcosim": "libcosim", "native": "native C loop"}
            lines.append(f"| ours ({kernel} kernel) / {names[other]} | "
                         + " | ".join(_fmt(ratios.get(n)) for n in ns) + " |")
        lines += ["", "How each side's loop is timed (the FMUs are loaded and instantiated before, outside the "
                  "clock):", ""]
        labels = {"cosim": "ours", "libcosim": "libcosim", "ecos": "Ecos", "native": "native C loop"}
        for kind, doc in ch["timing"].items():
            lines.append(f"- {labels[kind]}: {' '.join((doc or '').split())}")
        lines += ["", "Ours evaluates direct feed-through at each communication point (the default "
                  "`simulation.feedthrough = \"evaluate\"`: the chain's value passes through every FMU in the "
                  "step it is set, like Ecos's one pass in the order of the models); the delayed row exchanges "
                  "with a step's delay per link, as libcosim and the native loop do."]
        nat = ch["us_per_fmu_step"]["native C loop (chain_loop.c)"]
        faster = [f"{name} at N = {n}" for name, per_n in ch["us_per_fmu_step"].items() if name.startswith("ours")
                  for n in ns if per_n.get(n) is not None and nat.get(n) is not None and per_n[n] < nat[n]]
        if faster:
            lines += ["", f"Faster than the native loop ({', '.join(faster)}): the native loop sets every input and "
                      "gets every output each step; ours may skip calls whose values nobody reads (at N = 1 no input "
                      "is connected and, unrecorded, no output is read), or the machine's noise shows."]
        lines.append("")
        lines += _remarks(ch)

    cl = r.get("closed_loop_full_recording")
    if cl:
        lines += ["", f"## Closed loop: full operation with the RLS-impedance controller, recording every variable "
                  f"({cl['recorded_columns']} columns; 13 s at 1 ms)", "",
                  f"Each run a fresh process pinned to core {cl['core']}; medians of {cl['repeats']}.", "",
                  "| kernel | wall [s] | real-time factor | µs per macro step |", "|---|---|---|---|"]
        for kernel in KERNELS:
            if kernel in cl["unavailable"]:
                lines.append(f"| {kernel} | not available | | |")
            elif kernel in cl["kernels"]:
                k = cl["kernels"][kernel]
                lines.append(f"| {kernel} | {k['wall_s']:.3f} | {k['real_time_factor']:.1f}× | {k['us_per_step']:.1f} |")
        for kernel, split in cl.get("split_us_per_step", {}).items():
            lines += ["", f"Where the time goes ({kernel} kernel, full recording; shares from timers in a separate "
                      "run, applied to the median):", "", "| part | µs per macro step |", "|---|---|"]
            for name, value in split.items():
                lines.append(f"| {SPLIT_LABELS.get(name, name)} | {value:.1f} |")
        lines += _remarks(cl, unavailable=False)

    cr = r.get("cable_ring")
    if cr and "unavailable" not in cr and "error" not in cr:
        f, lp = cr["fmu_us_per_step"], cr["closed_loop_s"]
        lines += ["", f"## The cable's ring: CablePlant before the ring (git {cr['before_ring_commit']}) and now", "",
                  f"Each in a fresh process pinned to core {cr['core']}, alternating; medians of {cr['repeats']}. The "
                  f"FMU alone: the FMI calls of a macro step (the inputs' set, {cr['passes']} output evaluations as the "
                  "gear-cable loop's passes ask, doStep; fmpy's per-call Python included on both sides), fed the "
                  "ring's full operation. The closed loop: the full operation as each version's scenario has it "
                  "(its default recording).", "",
                  "| | µs per macro step (the cable's calls) | closed loop [s] |", "|---|---|---|",
                  f"| before the ring | {f['before the ring']:.1f} | {lp['before the ring']:.3f} |",
                  f"| the ring | {f['the ring']:.1f} | {lp['as the scenario has it']:.3f} |",
                  f"| the ring, released by a delay (no condition on the cable) | | {lp['release by a delay']:.3f} |",
                  "", f"The ring's cable costs {cr['ratio']:.2f}× the earlier one's calls; the closed loop takes "
                  f"{cr['loop_ratio']:.2f}× (target 1.5×), {cr['loop_ratio_delayed_release']:.2f}× with the release "
                  "by a delay: the rest is the master's check of a condition on an FMU's output at every macro step "
                  "(the compiled kernel hands every such step back to Python)."]

    sw = r.get("sweep_full_operation")
    if sw:
        lines += ["", f"## Sweep of the full operation ({sw['runs']} runs over the insulation thickness, process "
                  f"pool of {sw['workers']} workers)", "",
                  f"**{sw['runs_per_minute']:.0f} runs per minute** ({sw['elapsed_s']:.1f} s from the call to its "
                  f"return, worker start-up included; {sw['ok']} of {sw['runs']} runs ok). A run's task in its worker: "
                  f"{sw['task_mean_s']:.2f} s on average; the simulation alone (default recording, pinned, median): "
                  f"{_fmt(sw.get('simulation_s'))} s."]

    ol = r.get("open_loop")
    if ol:
        lines += ["", "## Open-loop chain of the three plant FMUs (2 V, 13 s at 1 ms, 13,000 macro steps; in-process)",
                  "", "| master | median wall [s] | µs per macro step |", "|---|---|---|"]
        for name, value in ol["median_s"].items():
            lines.append(f"| {name} | {value:.3f} | {1e6 * value / N_STEPS:.1f} |")
        lines += ["", f"Ratio ours / libcosim: **{ol['ratio_ours_to_libcosim']:.2f}** (target ≤ 1.0); "
                  f"ours / FMPy convenience loop: **{ol['ratio_ours_to_fmpy']:.2f}**."]
    one = r.get("one_fmu")
    if one:
        lines += ["", "## One FMU (GearTrain, 30 N load) against a native C loop over the same binary", "",
                  f"Native C: {one['native_us_per_step']:.2f} µs per step; our FMU slave from Python: "
                  f"{one['ours_us_per_step']:.2f} µs per step; ratio **{one['ratio']:.2f}**."]
    mem = r.get("memory_mib")
    if mem:
        lines += ["", "## Peak memory (ru_maxrss of a fresh interpreter)", "", "| case | MiB |", "|---|---|"]
        for name, value in mem.items():
            lines.append(f"| {name} | {value:.0f} |")
    sws = r.get("sweep")
    if sws:
        lines += ["", f"## Sweep throughput ({sws['runs']} runs of the default scenario, 2 s each; wall time "
                  "includes starting the workers)", "", "| executor | runs per minute |", "|---|---|"]
        for name, value in sws["runs_per_minute"].items():
            lines.append(f"| {name} | {value:.1f} |")
        lines += ["", f"Scaling 1 → 2 workers: **{sws['scaling_2_workers']:.2f}×** (target ≥ 1.8×); Dask against "
                  f"the process pool: **{sws['dask_vs_pool_slowdown_pct']:.1f} % slower** (target ≤ 15 %)."]
    lines += ["", "## Where the targets are missed, and why", ""] + why_missed(r, rows)
    return "\n".join(lines) + "\n"
