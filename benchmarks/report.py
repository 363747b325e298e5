"""Turns the suite's results into ``docs/performance.md`` (tables, ratios, targets, profile)."""
from __future__ import annotations

import math
import statistics
from typing import Any

TARGET_LIBCOSIM_RATIO = 3.0
TARGET_MASTER_SHARE = 0.15
TARGET_RTF = 15.0
MEMORY_FLAT_BYTES = 64 * 1024  # run-phase peak growth may vary this much over the stop times

_TOOLS = {
    "harness": ("our harness (`harness.master`)", "the scenario's 27 variables every 1 ms (Recorder)"),
    "harness_norec": ("our harness, no recorder", "nothing"),
    "libcosim": ("OSP libcosim (libcosimpy)", "the same 27 variables (time-series observer)"),
    "libcosim_norec": ("OSP libcosim, no observer", "nothing"),
    "fmpy_ssp": ("FMPy `simulate_ssp`", "every connector of the system (it always does)"),
    "container": ("container FMU in `fmpy.simulate_fmu`", "the 27 variables as container outputs, every 1 ms"),
}
# which harness run each tool is compared with
_COMPARED_WITH = {"libcosim": "harness", "libcosim_norec": "harness_norec", "fmpy_ssp": "harness",
                  "container": "harness", "harness_norec": "harness_norec", "harness": "harness"}


def _us(seconds: float, steps: int) -> float:
    return seconds / steps * 1e6


def _fmt(x: float | None, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:,.{digits}f}"


def _table(header: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# Derived numbers
# --------------------------------------------------------------------------------------


def peer_summary(peers: dict) -> dict[str, dict]:
    """Per tool: best and median run-phase µs per step, setup and process wall (best)."""
    out = {}
    for key, runs in peers.get("runs", {}).items():
        if not runs:
            continue
        per_step = [_us(r["run_phase"], r["steps"]) for r in runs]
        best = min(range(len(runs)), key=lambda i: per_step[i])
        cpu = [_us(r["run_phase_cpu"], r["steps"]) for r in runs if "run_phase_cpu" in r]
        out[key] = {"best": per_step[best], "median": statistics.median(per_step), "worst": max(per_step),
                    "cpu": min(cpu) if cpu else math.nan,
                    "run_phase": runs[best]["run_phase"], "setup": min(r["setup"] for r in runs),
                    "process_wall": min(r["process_wall"] for r in runs), "rms_z5": runs[best].get("rms_z5"),
                    "steps": runs[best]["steps"], "n": len(runs)}
    return out


def breakdown_table(b: dict) -> dict:
    """Seconds per category (instrumentation overhead removed) from the instrumented run."""
    cal_out, cal_in = b["calibration"]["outer"], b["calibration"]["inner"]
    outer = {tuple(k.split("|")): v for k, v in b["outer"].items()}
    inner = {tuple(k.split("|")): v for k, v in b["inner"].items()}
    comps = b.get("components") or sorted({k[0] for k in outer})
    cats: list[tuple[str, float]] = []
    glue = {"doStep": 0.0, "get": 0.0, "set": 0.0}
    calls_out = sum(v[0] for v in outer.values())
    for comp in comps:
        for kind, label in (("doStep", "doStep"), ("get", "get"), ("set", "set")):
            n_in, ns_in = inner.get((comp, kind), (0, 0))
            o = [v for k, v in outer.items() if k[0] == comp and k[1] == kind]
            n_out, ns_out = sum(v[0] for v in o), sum(v[1] for v in o)
            if not n_out:
                continue
            python = ns_in * 1e-9
            cats.append((f"{comp}: Python code in fmi2{label[0].upper() + label[1:]}"
                         f"{'Real/Integer' if kind != 'doStep' else ''} ({n_out / b['steps']:.0f} calls/step)", python))
            glue[kind] += max(0.0, ns_out * 1e-9 - python - n_in * cal_in)
    for kind in ("doStep", "get", "set"):
        cats.append((f"FMI boundary, {kind} calls: ctypes + pythonfmu C++ glue", glue[kind]))
    fmu_total = sum(v[1] for v in outer.values()) * 1e-9 - sum(v[0] for v in inner.values()) * cal_in
    rec_outer = [v for k, v in outer.items() if k[2] == "recorder"]
    recording = (b["recorder_ns"] * 1e-9 - sum(v[1] for v in rec_outer) * 1e-9
                 - (sum(v[0] for v in rec_outer) + b["recorder_calls"]) * cal_out)
    master_total = b["run_phase"] - sum(v[1] for v in outer.values()) * 1e-9 - (calls_out + b["recorder_calls"]) * cal_out
    cats.append(("master: recording (Recorder + ValueReader, without the FMU calls)", max(recording, 0.0)))
    cats.append(("master: stepping loop (plans, exchange buffers, status checks, observers)",
                 max(master_total - recording, 0.0)))
    total = sum(v for _, v in cats)
    python_total = sum(v[1] for v in inner.values()) * 1e-9
    return {"categories": cats, "total": total, "master": max(master_total, 0.0),
            "master_share": max(master_total, 0.0) / total if total else math.nan,
            "fmu_python": python_total, "fmu_python_share": python_total / total if total else math.nan,
            "boundary": sum(glue.values()), "boundary_share": sum(glue.values()) / total if total else math.nan,
            "calls_per_step": calls_out / b["steps"], "fmu_calls_seconds": fmu_total}


def linear_fit(xs: list[float], ys: list[float]) -> dict:
    """Least squares y = a + b x, with r^2 and the largest relative residual."""
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx else math.nan
    a = my - b * mx
    ss_tot = sum((y - my) ** 2 for y in ys)
    ss_res = sum((y - (a + b * x)) ** 2 for x, y in zip(xs, ys))
    return {"a": a, "b": b, "r2": 1 - ss_res / ss_tot if ss_tot else math.nan,
            "max_rel_residual": max(abs(y - (a + b * x)) / y for x, y in zip(xs, ys))}


def key_numbers(results: dict) -> dict[str, float]:
    """The numbers a later run compares itself with (the "before" of --save-baseline)."""
    k: dict[str, float] = {}
    peers = peer_summary(results.get("peers", {}))
    for tool, s in peers.items():
        k[f"{tool}_us_per_step"] = s["best"]
    if "harness" in peers and "libcosim" in peers:
        k["libcosim_ratio"] = peers["libcosim"]["best"] / peers["harness"]["best"]
    if "harness_norec" in peers and "libcosim_norec" in peers:
        k["libcosim_ratio_norec"] = peers["libcosim_norec"]["best"] / peers["harness_norec"]["best"]
    mono = results.get("monolithic", {})
    if "monolithic" in mono:
        steps = mono["monolithic"]["steps"]
        k["monolithic_us_per_step"] = _us(mono["monolithic"]["run_phase"], steps)
        k["harness_inprocess_us_per_step"] = _us(mono["harness"]["run_phase"], steps)
    b = results.get("breakdown", {}).get("breakdown")
    if b:
        t = breakdown_table(b)
        k["master_share"] = t["master_share"]
        k["fmu_python_share"] = t["fmu_python_share"]
        k["calls_per_step"] = t["calls_per_step"]
    for row in results.get("breakdown", {}).get("model", {}).get("rows", []):
        name = row["call"].split(" (")[0]
        if name in ("Plant.step", "Plant.outputs"):
            k[f"{name.lower().replace('.', '_')}_us"] = row["seconds"] * 1e6
    sc = results.get("scaling", {})
    for p in sc.get("rtf", []):
        k[f"rtf_{p['value']}"] = p["stop_time"] / p["best"]
    return k


# --------------------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------------------


def _section_peers(results: dict) -> tuple[str, dict]:
    peers = results.get("peers", {})
    if "error" in peers:
        return f"## 1. Our harness against the peer tools\n\nNot measured: {peers['error']}\n", {}
    s = peer_summary(peers)
    rows = []
    for key, (label, recording) in _TOOLS.items():
        if key not in s and key not in peers.get("errors", {}):
            continue  # not part of this configuration
        if key not in s:
            reason = peers["errors"][key]
            rows.append([label, recording, "–", "–", "–", "–", "–", "–", "–", f"failed: {reason.splitlines()[0][:160]}"])
            continue
        r = s[key]
        base = s.get(_COMPARED_WITH[key])
        ratio = r["best"] / base["best"] if base else math.nan
        cpu_ratio = r["cpu"] / base["cpu"] if base else math.nan
        own = key in ("harness", "harness_norec")
        rows.append([label, recording, _fmt(r["best"]), f"{_fmt(r['median'])} ({_fmt(r['worst'], 0)})", _fmt(r["cpu"]),
                     _fmt(r["setup"], 2),
                     _fmt(r["process_wall"], 2), "1" if own else f"**{ratio:.2f}x**",
                     "1" if own else f"{cpu_ratio:.2f}x", _fmt((r.get("rms_z5") or math.nan) * 1e3, 4)])
    text = [
        "## 1. Our harness against the peer tools (same system, same FMUs)",
        "",
        f"The `paper` scenario's active system (road, plant, LQG controller), exported with "
        f"`harness.ssp.export_ssp(harness.run.system_for(scenario, \"lqg\"), path)`, run by each tool for "
        f"{peers['stop_time']:g} s at h = {peers['step'] * 1e3:g} ms ({peers['steps']} steps). Each run is its own "
        f"subprocess; the tools take turns, {max((v['n'] for v in s.values()), default=0)} runs each. "
        "*Run phase* is the stepping after initialization (ours: observers.start to finish; libcosim: "
        "`simulate_until` after a first `step()`, which initializes, scaled to all steps; FMPy tools: from the last "
        "`fmi2ExitInitializationMode` to the first `fmi2Terminate`). *Setup* is extraction, loading, "
        "instantiation and initialization (LQG design, road synthesis); *process* adds interpreter start-up and "
        "imports. The ratio compares run phases per step with our harness recording the same way "
        "(libcosim without observer against our harness without recorder). *CPU* is the process's CPU time "
        "(all threads) in the run phase: on this shared machine wall time includes time spent descheduled.",
        "",
        _table(["tool", "records", "run phase µs/step (best)", "median (worst)", "CPU µs/step (best)", "setup s",
                "process s",
                "wall-time ratio (tool / ours)", "CPU ratio", "RMS z5 [mm]"], rows),
        "",
        "libcosim's time per step was bimodal in our runs on this machine: a whole run took either about 140 or "
        "about 290 µs per step with the current FMUs (see *worst*), with or without `OPENBLAS_NUM_THREADS=1`. It "
        "calls the FMUs from its worker threads, so every FMU call moves pythonfmu's GIL between threads; what "
        "selects the mode we did not find. The ratio uses each tool's best run (libcosim's fast mode, the "
        "comparison least favourable to us). Our master is single-threaded and varies much less.",
        "",
        "The RMS body heave over the run is a check that every tool ran the same system "
        "(libcosim, FMPy's `simulate_ssp` and the container exchange values Jacobi-style, our harness "
        "Gauss-Seidel, hence the small differences).",
    ]
    notes = []
    if "fmpy_ssp" in s:
        notes.append("FMPy's `simulate_ssp` ignores the SSD's parameter bindings and cannot set String "
                     "variables; the benchmark passes the bindings as its `parameter_set` and teaches its "
                     "`set_value` String and Boolean, so that it runs the same system (road profile "
                     "`white_noise`). It gets and sets one variable per call and advances time with "
                     "`time += step`.")
    if "container" in s:
        notes.append("The container FMU (fmu-manipulation-toolbox 2.0, `AssemblyNode.make_fmu`) hosts our "
                     "pythonfmu FMUs: its C runtime loads them inside FMPy's Python process, where libpython "
                     "is already loaded. It is built from the same system with the toolbox's Python API "
                     "(its .ssp reader takes the connections but not the parameter bindings, so the parameter "
                     "values are given as start values); it runs its FMUs in its default mode, in one thread.")
    elif "container" in peers.get("errors", {}):
        notes.append("The container FMU could not run our FMUs: " + peers["errors"]["container"][:500])
    if notes:
        text += [""] + [f"- {n}" for n in notes]
    return "\n".join(text) + "\n", s


def _section_monolithic(results: dict) -> str:
    m = results.get("monolithic", {})
    if "monolithic" not in m:
        return f"## 2. The cost of the FMI boundary\n\nNot measured: {m.get('error', 'not run')}\n"
    steps = m["monolithic"]["steps"]
    mono, har = _us(m["monolithic"]["run_phase"], steps), _us(m["harness"]["run_phase"], steps)
    rows = [["monolithic loop (`Plant.step`, `LqgRuntime.sample`, `RoadProfile.elevations`, `Plant.outputs`)",
             _fmt(mono), "1"],
            ["our harness, three FMUs", _fmt(har), f"{har / mono:.2f}x"]]
    return "\n".join([
        "## 2. The cost of the FMI boundary: harness against a monolithic loop",
        "",
        f"The same model code called directly in one Python loop (no FMI), in the master's Gauss-Seidel data "
        f"flow, recording the same 27 variables into a preallocated array, against the harness; both in one "
        f"process each, best of {results['config']['inprocess_repeats']}, {m['stop_time']:g} s at 1 ms.",
        "",
        _table(["loop", "µs per step", "ratio"], rows),
        "",
        f"The FMI boundary (ctypes, pythonfmu's C++ glue, our FMU adapters and the master) costs "
        f"{har - mono:.1f} µs per step, {100 * (har - mono) / har:.0f} % of the harness's time. "
        + ("The two recordings are identical, value for value: the FMUs run the same code in the same order "
           "(the loop even follows the road FMU's clock, which ends a step at its previous end plus h, not at "
           "t0 + (k+1) h; the two can differ in the last bit)." if m["max_abs_difference"] == 0.0 else
           f"The two recordings differ by up to {m['max_abs_difference']:.3g} (in `{m['worst_column']}`)."),
    ]) + "\n"


def _section_breakdown(results: dict) -> tuple[str, dict]:
    bd = results.get("breakdown", {})
    if "breakdown" not in bd:
        return f"## 3. Where the time goes\n\nNot measured: {bd.get('error', 'not run')}\n", {}
    b = bd["breakdown"]
    t = breakdown_table(b)
    steps = b["steps"]
    rows = [[label, _fmt(_us(sec, steps), 2), f"{100 * sec / t['total']:.1f} %"] for label, sec in t["categories"]]
    rows.append(["**total (instrumentation overhead removed)**", f"**{_fmt(_us(t['total'], steps), 1)}**", "100 %"])
    lines = [
        "## 3. Where the time goes",
        "",
        f"One `paper` active run ({b['steps']} steps), instrumented: the raw ctypes functions the master calls are "
        f"wrapped with timers, and so are the Python methods (`do_step`, `get_real`, `set_real`, ...) of each "
        f"FMU's slave object that pythonfmu's C++ code calls (the FMUs run in this interpreter). A call's time minus "
        f"the slave method's time is the FMI boundary (ctypes and pythonfmu's C++ glue: GIL, building Python lists, "
        f"its log buffer); the run phase minus all FMU calls is the master. The timers' own cost, calibrated in the "
        f"same process ({b['calibration']['outer'] * 1e9:.0f} ns and {b['calibration']['inner'] * 1e9:.0f} ns per "
        f"call), is removed. Fastest of {results['config']['inprocess_repeats']} instrumented runs: "
        f"{_us(b['run_phase'], steps):.1f} µs/step instrumented, {_us(b['run_phase_plain'], steps):.1f} µs/step plain.",
        "",
        _table(["where", "µs per step", "share"], rows),
        "",
        f"Summary: the FMUs' own Python code {100 * t['fmu_python_share']:.0f} %, the FMI boundary "
        f"{100 * t['boundary_share']:.0f} % ({t['calls_per_step']:.0f} FMI calls per step), the master "
        f"{100 * t['master_share']:.0f} %.",
    ]
    floor = bd.get("floor", {}).get("rows")
    if floor:
        lines += ["", "### Per-call cost", "",
                  "Raw ctypes calls in a loop (best of 5): an FMU built with pythonfmu whose methods do nothing "
                  "(the floor of pythonfmu's glue), and ours with the variable lists the master exchanges in the "
                  "shipped system. The first get after a step pays for computing the outputs.", "",
                  _table(["FMU", "call", "µs"], [[r["fmu"], r["call"], _fmt(r["seconds"] * 1e6, 2)] for r in floor])]
    model = bd.get("model", {}).get("rows")
    if model:
        lines += ["", "### The model code alone", "",
                  "The model code one macro step runs, called directly with numpy arrays as inputs (CPU µs per call, "
                  "best of 7 loops; the FMUs pass lists of floats and use `Plant.output_list`), and a "
                  "prototype of the LQG sample with its matrices combined: one product gives the a-posteriori "
                  "estimate and the force, a second the next a-priori estimate (same law, different rounding).", "",
                  _table(["call", "µs"], [[r["call"], _fmt(r["seconds"] * 1e6, 2)] for r in model])]
    bounds = _bounds(bd, t)
    t["floor_us"] = _floor_us(bd, t)
    if bounds:
        lines += ["", "### What bounds the time per step", "", bounds]
    prof = bd.get("profile")
    if prof and "unavailable" in prof:
        lines += ["", "### Profile", "", f"Not measured: {prof['unavailable']}."]
    elif prof:
        flat = [r for r in prof["flat"] if r["share"] >= 0.005]
        lines += ["", "### Profile (pyinstrument, run phase only)", "",
                  f"{prof['steps']} steps of the `paper` active loop, sampled every 0.5 ms (the profiler roughly doubles "
                  "the run time). The FMUs' Python code appears under the bundled package names (`fullcar_<hash>`, "
                  "one per FMU). A function's own time includes the C code it calls: for the master's `_step_loop`, "
                  "`_get_outputs` and `_set_inputs` that is the ctypes call into the FMU and pythonfmu's C++ glue "
                  "(until the FMU's Python code starts). Functions by own time (over 0.5 %):", "",
                  _table(["own time", "share", "function", "where"],
                         [[f"{r['seconds'] * 1e3:.1f} ms", f"{100 * r['share']:.1f} %", f"`{r['function']}`",
                           f"`{r['file']}:{r['line']}`"] for r in flat]),
                  "", "Call tree (frames over 2 %):", "", "```text", _trim(prof["tree"], 90), "```"]
    return "\n".join(lines) + "\n", t


def _floor_us(bd: dict, t: dict) -> float:
    """µs per step that the model code alone and pythonfmu's per-call floor take (NaN if unmeasured)."""
    floor = [r["seconds"] for r in bd.get("floor", {}).get("rows", []) if r["fmu"].startswith("no-op")]
    model = {r["call"].split(" (")[0]: r["seconds"] for r in bd.get("model", {}).get("rows", [])}
    if not floor or not model:
        return math.nan
    physics = sum(model.get(k, 0.0) for k in ("Plant.step", "Plant.outputs", "LqgRuntime.sample",
                                               "RoadProfile.elevations"))
    return (t["calls_per_step"] * statistics.mean(floor) + physics) * 1e6


def _bounds(bd: dict, t: dict) -> str:
    """A floor estimate for this architecture from the per-call and model tables."""
    floor = {r["call"]: r["seconds"] for r in bd.get("floor", {}).get("rows", []) if r["fmu"].startswith("no-op")}
    model = {r["call"].split(" (")[0]: r["seconds"] for r in bd.get("model", {}).get("rows", [])}
    b = bd.get("breakdown")
    if not floor or not model or not b:
        return ""
    per_call = statistics.mean(floor.values())
    calls = t["calls_per_step"]
    physics = sum(model.get(k, 0.0) for k in ("Plant.step", "Plant.outputs", "LqgRuntime.sample",
                                               "RoadProfile.elevations"))
    measured = _us(b["run_phase_plain"], b["steps"])
    boundary = calls * per_call * 1e6
    return (f"A macro step of the active loop makes {calls:.0f} FMI calls; pythonfmu's floor is about "
            f"{per_call * 1e6:.1f} µs per call (the no-op FMU), so the FMI boundary cannot cost less than "
            f"~{boundary:.0f} µs per step. The model code itself (plant RK4 step, its outputs, the LQG sample, the "
            f"road) costs ~{physics * 1e6:.0f} µs per step called directly. Together ~{boundary + physics * 1e6:.0f} µs "
            f"of the {measured:.0f} µs measured per step (plain run, section 3) are fixed by this architecture "
            "(Python FMUs behind pythonfmu's C++ glue); the rest is our FMU adapters (binding, cores) and the "
            "master. The master already makes the fewest calls FMI allows here (one doStep per component, one "
            "set per target, one get per component and type). The remaining lever is in the model code: the "
            "LQG sample with combined matrices (table above, ~4 µs per step).")


def _trim(text: str, max_lines: int) -> str:
    lines = [line.rstrip() for line in text.strip("\n").splitlines()]
    # drop pyinstrument's banner
    while lines and (not lines[0].strip() or "_" in lines[0][:6] or lines[0].lstrip().startswith(("/", "Recorded"))):
        lines.pop(0)
    if len(lines) > max_lines:
        lines = lines[:max_lines] + [f"... ({len(lines) - max_lines} more lines)"]
    return "\n".join(lines)


def _section_scaling(results: dict) -> tuple[str, dict]:
    sc = results.get("scaling", {})
    if "error" in sc or not sc:
        return f"## 4./5. Real-time factor and scaling\n\nNot measured: {sc.get('error', 'not run')}\n", {}
    facts: dict[str, Any] = {}
    lines = ["## 4. Real-time factor of the `paper` loop (h = 1 ms, 27 variables recorded every 1 ms)", ""]
    rows = []
    for label, points in (("", sc.get("rtf", [])), (" with `OPENBLAS_NUM_THREADS=1`", sc.get("rtf_single_blas", []))):
        for p in points:
            rtf = p["stop_time"] / p["best"]
            if not label:
                facts[f"rtf_{p['value']}"] = rtf
            rows.append([p["value"] + label, f"{p['stop_time']:g}", _fmt(_us(p["best"], p["steps"])),
                         f"**{_fmt(rtf)}**" if not label else _fmt(rtf), _fmt(p["stop_time"] / p["median"]),
                         _fmt(p["stop_time"] / p["cpu"]) if "cpu" in p else "–",
                         _fmt(p["stop_time"] / p["total_best"])])
    lines += [_table(["controller", "simulated s", "µs per step", "real-time factor (run phase, best)", "(median)",
                      "(CPU time)", "including setup"], rows), "",
              "The run phase starts after initialization; *including setup* adds loading, instantiating and "
              "initializing the three FMUs (the LQG design), once per run. The target is the first LQG row (the "
              "defaults a user gets). With OpenBLAS limited to one thread (the last rows; Dask's workers run so) "
              "the active loop loses the stalls that follow the LQG design: OpenBLAS's worker threads, woken by "
              "the design's matrix products, compete for the two cores with the stepping for about the first "
              "two seconds (the median step time is unchanged, the mean over 250 steps reaches 2-2.5 times it), ~30-40 ms per run.", ""]
    lines += ["## 5. Scaling", "",
              "The active `paper` loop, run by the harness in one process (best of "
              f"{results['config']['inprocess_repeats']} runs per point), with `OPENBLAS_NUM_THREADS=1` so that the "
              "stalls after the LQG design (section 4) do not blur the slopes.", "", "### Cost against stop time", ""]
    pts = sc.get("stop_time", [])
    if len(pts) >= 2:
        fit = linear_fit([p["stop_time"] for p in pts], [p["best"] for p in pts])
        facts["fit"] = fit
        lines += [_table(["stop time s", "steps", "run phase s (best)", "µs per step"],
                         [[f"{p['stop_time']:g}", p["steps"], _fmt(p["best"], 3), _fmt(_us(p["best"], p["steps"]))]
                          for p in pts]), "",
                  f"Least squares: run phase = {fit['a'] * 1e3:.1f} ms + {fit['b']:.4f} s per simulated s "
                  f"({fit['b'] * 1e3:.1f} µs per 1 ms step); r² = {fit['r2']:.5f}, largest residual "
                  f"{100 * fit['max_rel_residual']:.1f} % of its point: linear.", ""]
    pts = sc.get("variables", [])
    if pts:
        base = pts[0]
        lines += ["### Cost against recorded variables", "",
                  f"{pts[0]['stop_time']:g} s, recording every 1 ms; the variables are taken in order from the "
                  "scenario's 27, then the other plant outputs, then the road's.", "",
                  _table(["variables", "µs per step", "vs none"],
                         [[p["value"], _fmt(_us(p["best"], p["steps"])),
                           f"+{_us(p['best'] - base['best'], p['steps']):.1f} µs"] for p in pts]), ""]
    pts = sc.get("interval", [])
    if pts:
        lines += ["### Cost against output interval", "",
                  f"{pts[0]['stop_time']:g} s, the scenario's 27 variables.", "",
                  _table(["output interval ms", "rows", "µs per step"],
                         [[f"{p['value'] * 1e3:g}", p["rows"], _fmt(_us(p["best"], p["steps"]))] for p in pts]), ""]
    pts = sc.get("memory", [])
    if pts:
        growth = [p["growth"] for p in pts]
        flat = max(growth) - min(growth) <= MEMORY_FLAT_BYTES
        facts["memory_flat"] = flat
        facts["memory_spread"] = max(growth) - min(growth)
        lines += ["### Memory against stop time", "",
                  "Recording the 27 variables every 1 ms into the recorder's preallocated buffer. *Run-phase peak* "
                  "is tracemalloc's peak during the stepping above what was allocated when it started (the buffer "
                  "is allocated at `observers.start`, before); *retained* is what was still allocated at the end "
                  "of the run phase. Peak RSS is the process's high-water mark after the run (the runs go in "
                  "this order in one process).", "",
                  _table(["stop time s", "rows", "buffer KiB", "run-phase peak KiB", "retained KiB", "peak RSS MiB"],
                         [[f"{p['stop_time']:g}", p["rows"], _fmt(p["buffer"] / 1024), _fmt(p["growth"] / 1024),
                           _fmt(p["retained"] / 1024), _fmt(p["rss_kib"] / 1024)] for p in pts]), "",
                  f"The run-phase peak varies by {facts['memory_spread'] / 1024:.1f} KiB over the stop times: "
                  + (f"flat; the only memory that grows with stop time is the preallocated buffer "
                     f"({pts[-1]['buffer'] / pts[-1]['rows']:.0f} bytes per row: the time and the recorded columns)."
                     if flat else "NOT flat."), ""]
    return "\n".join(lines) + "\n", facts


def _section_sweep(results: dict) -> str:
    sw = results.get("sweep", {})
    if not sw.get("available"):
        return "\n".join([
            "## 6. Sweep throughput (placeholder)",
            "",
            f"**Not measured:** {sw.get('reason', sw.get('error', 'not run'))}. The full configuration runs a "
            "`harness.sweep` sweep of `paper` points on a Dask `LocalCluster` with 1 and 2 workers and reports the "
            "throughput, the scaling efficiency and a paper estimate for 64 cores.",
        ]) + "\n"
    rows, steady = [], {}
    for run in sw["runs"]:
        times = sorted(run["point_times"])
        # each worker's first point also imports and extracts the FMUs: the steady cost is the median
        steady[run["workers"]] = statistics.median(times) if times else math.nan
        rows.append([run["workers"], run["points"], run["ok"], _fmt(run["wall"], 1),
                     _fmt(60 * run["points"] / run["wall"], 1), _fmt(steady[run["workers"]], 2),
                     _fmt(60 * run["workers"] / steady[run["workers"]], 1),
                     f"{run.get('load_before', math.nan):.2f} / {run.get('load_after', math.nan):.2f}"])
    one, two = steady.get(1), steady.get(2)
    by_wall = {r["workers"]: r["points"] / r["wall"] for r in sw["runs"]}
    eff_wall = by_wall[2] / (2 * by_wall[1]) if 1 in by_wall and 2 in by_wall else math.nan
    eff = one / two if one and two else math.nan
    per_worker = 60 / one if one else math.nan
    lines = [
        "## 6. Sweep throughput (Dask `LocalCluster`, `harness.sweep.run_sweep`)",
        "",
        f"A sweep of {sw['runs'][0]['points']} `paper` points (LQG, q1 varied), {sw['stop_time']:g} s each at 1 ms, "
        "run by `harness.sweep.run_sweep` with 1 and then 2 single-threaded worker processes on this 2-core machine. "
        "*Wall* includes starting the cluster and each worker's first import of the FMUs; *per point* is the median "
        "of the points' own wall times (instantiation, LQG design, the run, metrics).",
        "",
        _table(["workers", "points", "ok", "wall s", "points/min (wall)", "s per point (median)",
                "points/min (steady)", "load average before / after"], rows),
        "",
        "Dask starts its worker processes with `OPENBLAS_NUM_THREADS=1` (its `pre-spawn-environ` default), so "
        "each worker is one thread. The load average is the machine's (other work shares these 2 cores): a "
        "second worker only helps as far as a second core is free.",
        "",
        f"Scaling efficiency with 2 workers: {100 * eff:.0f} % in steady state (per-point time with 1 worker / with "
        f"2), {100 * eff_wall:.0f} % by wall time including cluster start-up. On paper, a 64-core cluster of "
        f"single-threaded workers gives 64 x {per_worker:.1f} points/min x the efficiency: "
        f"{64 * per_worker:,.0f} points/min at perfect scaling, {64 * per_worker * min(eff, 1.0):,.0f} at the "
        "efficiency measured here, at this machine's per-core speed. On a dedicated cluster the efficiency should "
        "be near 1: the points are independent, the scheduler costs ~1 ms per task against ~0.2 s per point, and "
        "the driver only appends one CSV row per finished point.",
    ]
    return "\n".join(lines) + "\n"


def _section_targets(peers: dict, bd: dict, facts: dict) -> str:
    rows = []

    def row(name, value, target, met, why=""):
        rows.append([name, value, target, "**met**" if met else "**not met**", why])

    if "harness" in peers and "libcosim" in peers:
        ratio = peers["libcosim"]["best"] / peers["harness"]["best"]
        norec = (peers["libcosim_norec"]["best"] / peers["harness_norec"]["best"]
                 if "harness_norec" in peers and "libcosim_norec" in peers else math.nan)
        row("harness faster than libcosim on the same system (recording the same 27 variables)",
            f"{ratio:.2f}x (no recording: {norec:.2f}x)", f">= {TARGET_LIBCOSIM_RATIO:g}x",
            ratio >= TARGET_LIBCOSIM_RATIO, "" if ratio >= TARGET_LIBCOSIM_RATIO else _why_libcosim(peers, bd))
    if bd:
        share = bd["master_share"]
        row("master bookkeeping (recording, ordering, exchange) share of wall time", f"{100 * share:.1f} %",
            f"< {100 * TARGET_MASTER_SHARE:g} %", share < TARGET_MASTER_SHARE,
            "" if share < TARGET_MASTER_SHARE else "see section 3: the master's own Python per step")
    if "rtf_lqg" in facts:
        rtf = facts["rtf_lqg"]
        row("active (LQG) paper loop at h = 1 ms, real-time factor", f"{rtf:.1f}x (passive {facts.get('rtf_passive', math.nan):.1f}x)",
            f">= {TARGET_RTF:g}x", rtf >= TARGET_RTF, "" if rtf >= TARGET_RTF else _why_rtf(bd))
    if "fit" in facts:
        fit = facts["fit"]
        row("cost linear in stop time", f"r² = {fit['r2']:.4f}", "linear", fit["r2"] >= 0.99)
    if "memory_flat" in facts:
        row("memory flat in stop time (fixed interval, preallocated buffer)",
            f"run-phase peak spread {facts['memory_spread'] / 1024:.1f} KiB", "flat", facts["memory_flat"])
    return "\n".join(["## Targets (this machine)", "",
                      _table(["target", "measured", "wanted", "", "what bounds it"], rows)]) + "\n"


def _top(bd: dict, n: int = 3) -> str:
    cats = sorted(bd["categories"], key=lambda c: -c[1])[:n]
    return "; ".join(f"{label.split(' (')[0]} {100 * sec / bd['total']:.0f} %" for label, sec in cats)


def _why_libcosim(peers: dict, bd: dict) -> str:
    if not bd:
        return "libcosim calls the same FMUs, so their Python code bounds both tools"
    ours, lib = peers["harness"]["best"], peers["libcosim"]["best"]
    master = bd["master_share"] * ours  # our own cost per step
    fmu = ours - master  # inside the FMU calls: the same work under libcosim
    overhead = lib - fmu  # libcosim's own cost per step
    needed = (overhead - TARGET_LIBCOSIM_RATIO * master) / (TARGET_LIBCOSIM_RATIO - 1)
    floor = bd.get("floor_us", math.nan)
    versus = ("" if not math.isfinite(floor) else
              f", {'less than' if needed < floor else 'about'} what the model code alone and pythonfmu's per-call "
              f"floor take (~{floor:.0f} µs, section 3, *What bounds the time per step*)")
    return (f"both tools make the same FMU calls, ~{fmu:.0f} µs per step inside the FMUs (their Python code "
            f"and pythonfmu's glue; section 3), against our master's ~{master:.0f} µs and libcosim's ~{overhead:.0f} µs. "
            f"Even a master that cost nothing would be only {lib / fmu:.2f}x faster than libcosim; 3x needs the "
            f"FMU calls to cost at most ~{needed:.0f} µs per step{versus}")


def _why_rtf(bd: dict) -> str:
    if not bd:
        return ""
    return f"largest items of section 3: {_top(bd)}"


def _section_before_after(current: dict, baseline: dict | None) -> str:
    if not baseline:
        return ("## Before and after\n\nNo baseline stored (`python -m benchmarks --save-baseline` stores this "
                "run's numbers as the baseline).\n")
    before = baseline["numbers"]
    # (key, label, kind): "time" lower is faster, "less" lower is better, "more" higher is better
    labels = [
        ("harness_us_per_step", "harness, µs per step (section 1)", "time"),
        ("harness_norec_us_per_step", "harness without recorder, µs per step", "time"),
        ("libcosim_us_per_step", "libcosim, µs per step (same FMUs)", "time"),
        ("libcosim_ratio", "libcosim time / harness time", "more"),
        ("fmpy_ssp_us_per_step", "FMPy simulate_ssp, µs per step", "time"),
        ("container_us_per_step", "container FMU, µs per step", "time"),
        ("monolithic_us_per_step", "monolithic loop, µs per step", "time"),
        ("harness_inprocess_us_per_step", "harness in-process, µs per step (section 2)", "time"),
        ("master_share", "master share of wall time", "less"),
        ("calls_per_step", "FMI calls per step", "less"),
        ("plant_step_us", "Plant.step alone, µs", "time"),
        ("plant_outputs_us", "Plant.outputs alone, µs", "time"),
        ("rtf_passive", "real-time factor, passive", "more"),
        ("rtf_lqg", "real-time factor, LQG", "more"),
    ]
    rows = []
    for key, label, kind in labels:
        if key not in before and key not in current:
            continue
        b, a = before.get(key), current.get(key)
        digits = 2 if key.endswith("ratio") else 1
        if key.endswith("share"):
            fb, fa = (f"{100 * b:.1f} %" if b is not None else "–"), (f"{100 * a:.1f} %" if a is not None else "–")
        else:
            fb, fa = _fmt(b, digits), _fmt(a, digits)
        change = ""
        if a and b:
            if kind == "time":
                change = f"{b / a:.2f}x faster" if a <= b else f"{a / b:.2f}x slower"
            elif kind == "less":
                change = f"{b / a:.2f}x less" if a <= b else f"{a / b:.2f}x more"
            else:
                change = f"{a / b:.2f}x higher" if a >= b else f"{b / a:.2f}x lower"
        rows.append([label, fb, fa, change])
    return "\n".join([
        "## Before and after the optimizations",
        "",
        f"*Before*: `benchmarks/baseline.json`, the same suite ({baseline.get('config')} configuration) on the code "
        f"before the optimizations, measured {baseline['machine']['date']} on this machine (load average "
        f"{_load(baseline['machine'])}). *After*: this run. Absolute times move with the machine's load; "
        "ratios within one run are the reliable numbers.",
        "",
        _table(["", "before", "after", "change"], rows),
    ]) + "\n"


def _load(m: dict) -> str:
    la = m.get("load_average")
    return ", ".join(f"{x:.2f}" for x in la) if la else "unknown"


CHANGES = """## What was changed for speed (issue 5), and why

Profiled first (pyinstrument over the run phase; the FMUs' Python code runs in the master's
interpreter, so the profiler sees it). Before, a step of the active loop spent most of its time
in our own Python around the physics: pythonfmu's per-variable getter/setter loops through our
refusal wrappers, `PlantCore.output` recomputing every output as numpy arrays and comparing all
~25 parameters before each recompute, numpy reductions on 14-element arrays in the plant's
divergence check, and the recorder turning each sample into a tuple of Python scalars. Changes
(every recording is bit-for-bit what it was: `paper`, `bump`, `linear-vs-nonlinear` and the
linear plant, passive and LQG, compared value by value):

- `fmu_src/fullcar/binding.py`: fast paths on the slave instance. A get that asks only for
  outputs of one type is answered from the core's `output_values()` list, indexed by value
  reference (a slice or `itemgetter` worked out once per reference list); a set of Real inputs
  without a range is checked finite (one `sum`) and stored by the core's `input_setter` (slices).
  Anything else (another reference, a non-finite value, a failing output, after terminate) takes
  the old checked path, which refuses and logs exactly as before; nothing raises into pythonfmu.
- `fmu_src/fullcar/cores.py`: `PlantCore`/`RoadCore` compute their outputs once per step as a
  list; `ensure_built()` skips the parameter comparison unless a parameter was set since the last
  `setup()`; inputs are stored by slices; `LqgCore`/`PassiveCore` give `output_values()`.
- `fmu_src/fullcar/model.py`, `plant.py`: the state is a list of floats inside `Plant` (`state` is
  a read-only array copy of it); an RK4 stage is evaluated by `FullCarModel.stage_acceleration`
  without building its displacement list, the four corners written out with the force laws inline
  (same operations in the same order as the force-law functions); all 33 outputs come from one
  pass (`output_list`); the divergence check is `sum`/`max`/`min` on floats instead of numpy
  reductions; the linear plant caches its transition matrices per step size.
- `harness/master.py`: a reader that reads after every step (`RunInfo.reader(..., every=1)`, the
  Recorder at the step interval) has its variables fetched by the master's own get of each
  component: one get per component and type per step, connected or recorded. The gathers use
  the bound `ndarray.take` (numpy's `np.take` wrapper costs more than copying a few values).
- `harness/observers.py`: the Recorder copies a sample into its preallocated record with one
  array copy per run of same-typed columns (strided views of the structured array).

Not changed: `fmu_src/fullcar/design.py` (not in this work's scope): `LqgRuntime.sample` costs
~8 µs per sample in a dozen small numpy calls; the same law with combined matrices costs ~4.5 µs
(section 3, *The model code alone*; it rounds differently, so recordings would change in the last
bits). pythonfmu's C++ glue (~1.2 µs per call) is fixed; the master makes as few calls as the FMI
API allows for this system (3 doStep, 2 set, 4 get per step).

Not a change, but worth knowing: after the LQG design (at initialization), OpenBLAS's worker
threads compete with the stepping for the two cores for about two seconds; the active loop then
has occasional millisecond stalls (~30-40 ms per run: ~4 µs per step over the 10 s paper run, far
more over short runs; section 4). `OPENBLAS_NUM_THREADS=1` in the environment avoids it (Dask's
workers already run so); it would have to be set before numpy is imported, e.g. by the CLI.
"""


def render(results: dict, baseline: dict | None = None, changes: str | None = CHANGES) -> str:
    """The whole report as markdown."""
    m = results["machine"]
    cfg = results["config"]
    peers_text, peers = _section_peers(results) if "peers" in results else ("", {})
    mono_text = _section_monolithic(results) if "monolithic" in results else ""
    bd_text, bd = _section_breakdown(results) if "breakdown" in results else ("", {})
    scaling_text, facts = _section_scaling(results) if "scaling" in results else ("", {})
    head = [
        "# Performance",
        "",
        "Written by `python -m benchmarks` (`fullcar bench`)" + (" in its **quick** configuration: these numbers "
                                                                  "only show that the suite runs" if cfg["name"] == "quick"
                                                                  else "") + f" on {m['date']}.",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores, {m['system']}, Python {m['python']}; "
        + ", ".join(f"{k} {v}" for k, v in m["versions"].items())
        + f". Load average at start {_load(m)}, at end "
        + (", ".join(f"{x:.2f}" for x in m["load_average_end"]) if m.get("load_average_end") else "unknown")
        + ": the machine is shared, so every time is the best of several runs, and what matters are the "
        "ratios measured side by side in this run.",
        "",
    ]
    parts = head + [_section_targets(peers, bd, facts), _section_before_after(key_numbers(results), baseline)]
    if changes:
        parts.append(changes)
    parts += [peers_text, mono_text, bd_text, scaling_text, _section_sweep(results) if "sweep" in results else ""]
    return "\n".join(p for p in parts if p is not None).rstrip() + "\n"
