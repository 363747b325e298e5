"""The monolithic loop: the shipped system's model code called directly, without FMI.

It runs in the master's Gauss-Seidel data flow and on the road FMU's clock, so its recording
equals the harness's value for value: what it saves is exactly the FMI boundary's cost.
"""
from __future__ import annotations

import time


def monolithic_loop(sc, controller: str):
    """Run ``sc`` with the physics called directly, in the master's Gauss-Seidel data flow.

    Order per step (as the harness runs the shipped system): the road steps (z0 at the end of
    its step by its own clock, ``(t_k-1 + h) + h``, which can differ from t0 + (k+1) h in the last bit),
    the controller samples the plant's sensor outputs of t_k, the plant integrates over the
    step with z0(t_k+1) and u_k held, then its outputs at t_k+1 are recorded. Returns the
    recording (same columns as the harness) and the run-phase seconds.
    """
    import numpy as np

    from fullcar.assembly import settings_from_parameters
    from fullcar.design import SENSOR_NAMES, LqgRuntime, LqgSettings, design_lqg
    from fullcar.linear import OUTPUT_NAMES
    from fullcar.params import VehicleParams
    from fullcar.plant import Plant, PlantSettings
    from fullcar.road import RoadProfile, RoadSettings

    params = sc.component_parameters()
    (rs,) = settings_from_parameters(params["road"], RoadSettings)
    road = RoadProfile(rs)
    plant = Plant(*settings_from_parameters(params["plant"], VehicleParams, PlantSettings))
    ctrl = params["controller"]
    active = controller == "lqg" and bool(ctrl.get("active", True))
    runtime = None
    if controller == "lqg":
        lqg, vehicle = settings_from_parameters(ctrl, LqgSettings, VehicleParams, ignore=("active",))
        runtime = LqgRuntime(design_lqg(vehicle, lqg))
    settings = sc.run_settings()
    h, n, t0 = settings.step, settings.n_steps, settings.start_time
    if runtime is not None and abs(runtime.design.settings.sample_period - h) > 1e-12 * h:
        raise ValueError("the monolithic loop samples the controller once per step")
    every = round(settings.interval / h)
    out_index = {name: i for i, name in enumerate(OUTPUT_NAMES)}
    sensors = np.array([out_index[s] for s in SENSOR_NAMES])
    plant_cols = [out_index[r.split(".", 1)[1]] for r in sc.record if r.startswith("plant.")]
    ctrl_cols = [r.split(".", 1)[1] for r in sc.record if r.startswith("controller.")]
    u_cols = [int(c[1:]) - 1 for c in ctrl_cols if c != "saturated_samples"]
    record = np.zeros((n // every + 1, len(plant_cols) + len(ctrl_cols)))
    rec_plant, rec_u = np.array(plant_cols, dtype=np.intp), np.array(u_cols, dtype=np.intp)
    n_plant, n_u = len(plant_cols), len(u_cols)
    has_sat = "saturated_samples" in ctrl_cols

    started = time.perf_counter()
    u = np.zeros(4)
    z0 = road.elevations(t0)
    out = plant.outputs(z0, u)
    y = np.zeros(len(sensors))  # one buffer, as the controller FMU holds its inputs
    y[:] = out[sensors]

    def sample(row: int) -> None:
        record[row, :n_plant] = out[rec_plant]
        record[row, n_plant:n_plant + n_u] = u[rec_u]
        if has_sat:
            record[row, -1] = runtime.saturated_samples if runtime is not None else 0

    sample(0)
    clock = t0  # the road FMU's clock: where its previous step ended, t_k-1 + h (not exactly t_k)
    for k in range(n):
        z0 = road.elevations(clock + h)
        clock = (t0 + k * h) + h
        if runtime is not None:
            u = runtime.sample(y, enabled=active)
        plant.step(h, z0, u)
        out = plant.outputs(z0, u)
        y[:] = out[sensors]
        if (k + 1) % every == 0:
            sample((k + 1) // every)
    seconds = time.perf_counter() - started
    columns = [r for r in sc.record if r.startswith("plant.")] + [r for r in sc.record if r.startswith("controller.")]
    return record, columns, seconds
