"""Round 2, item 1: a controller FMU gives the same forces in every process, whatever its threading.

Source of truth: the specified behaviour (the same FMU with the same inputs is one deterministic
computation; DESIGN.md's bit-identity claims across processes: Dask workers, the C host,
libcosim). Found on a machine whose OpenBLAS runs its Haswell/Zen kernels: with
``OPENBLAS_NUM_THREADS`` 1 and 2 the LqgController's u differed by 9e-10 N, the LqrController's
by 1.5e-10 N and the OutputFeedbackController's (an optimization, which amplifies the rounding)
by 1.4e-4 N. The children here run the FMUs with the thread settings a host may have; their
u1..u4 over 200 steps of varying inputs, and the LQG gains of ``fullcar.design`` computed in
each process, must be equal bit for bit to this process's.
"""
from __future__ import annotations

import json
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from rel_helpers import HERE, child_env

CONTROLLERS = ("LqgController", "LqrController", "OutputFeedbackController")
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "GOTO_NUM_THREADS", "MKL_NUM_THREADS")
# what a host may set: nothing (one thread per core), Dask's nanny (1), and more threads than cores
SETTINGS = {
    "unset": {},
    "OPENBLAS_NUM_THREADS=1": {"OPENBLAS_NUM_THREADS": "1"},
    "OPENBLAS_NUM_THREADS=2": {"OPENBLAS_NUM_THREADS": "2"},
    "OPENBLAS_NUM_THREADS=8": {"OPENBLAS_NUM_THREADS": "8"},
    "OMP_NUM_THREADS=1": {"OMP_NUM_THREADS": "1"},
    "OMP_NUM_THREADS=2": {"OMP_NUM_THREADS": "2"},
}


def _run_child(settings: dict[str, str], fmus) -> dict:
    env = child_env()
    for name in THREAD_VARIABLES:
        env.pop(name, None)
    env.update(settings)
    cmd = [sys.executable, str(HERE / "fmu_round2_child.py"), "controllers",
           *(f"{n}={fmus[n]}" for n in CONTROLLERS)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert proc.returncode == 0 and line, f"child {settings} exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    return json.loads(line[len("RESULT "):])


@pytest.fixture(scope="module")
def children(fmus):
    with ThreadPoolExecutor(max_workers=2) as pool:  # two cores
        jobs = {label: pool.submit(_run_child, s, fmus) for label, s in SETTINGS.items()}
        return {label: job.result() for label, job in jobs.items()}


def _as_floats(samples) -> np.ndarray:
    return np.array([[float.fromhex(x) for x in row] for row in samples])


@pytest.mark.parametrize("name", CONTROLLERS)
def test_controller_forces_are_bit_identical_under_every_thread_setting(children, name):
    reference = children["OPENBLAS_NUM_THREADS=1"]["fmus"][name]
    assert not reference["errors"], reference["errors"]
    u = _as_floats(reference["u"])
    assert u.shape == (200, 4) and np.max(np.abs(u)) > 1.0  # a real, moving force
    for label, result in children.items():
        other = result["fmus"][name]
        assert not other["errors"], (label, other["errors"])
        diff = float(np.max(np.abs(_as_floats(other["u"]) - u)))
        assert other["u"] == reference["u"], \
            f"{name}: u with {label} (BLAS threads {result['threads']}) differs by up to {diff:.3g} N"


def test_the_library_design_is_bit_identical_in_every_process(children):
    """fullcar.design as the harness calls it in its own process (verification, weights)."""
    from fullcar.design import LqgSettings, design_lqg
    from fullcar.params import VehicleParams

    d = design_lqg(VehicleParams(), LqgSettings())
    here = {"K": [float(x).hex() for x in d.K.ravel()], "M": [float(x).hex() for x in d.M.ravel()]}
    for label, result in children.items():
        assert result["library"] == here, f"the LQG gains computed with {label} differ from this process's"


def _blas_threads() -> list[int]:
    from threadpoolctl import threadpool_info

    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_one_blas_thread_limits_the_pools_and_restores_them():
    """The limit holds inside (nested too) and is undone after."""
    import scipy.linalg  # noqa: F401  (its own OpenBLAS must be loaded to be limited)
    from threadpoolctl import threadpool_limits

    from fullcar.threads import one_blas_thread

    with threadpool_limits(limits=2):  # a host's own setting, whatever the machine's default
        host = _blas_threads()
        assert host, "threadpoolctl finds no BLAS library in this process"
        with one_blas_thread():
            assert set(_blas_threads()) == {1}
            with one_blas_thread():
                assert set(_blas_threads()) == {1}
            assert set(_blas_threads()) == {1}  # the inner exit keeps the outer limit
        assert _blas_threads() == host


def test_one_blas_thread_holds_in_a_worker_thread_while_the_host_holds_its_own_limit():
    """An FMU called from a host's worker thread (libcosim, a threaded Dask worker) while the host's
    main thread is inside its own ``threadpool_limits``; and two designs that overlap, the first
    to start leaving first.

    Found: threadpoolctl (>= 3.6) lets only its "controlling" thread change an OpenBLAS pool and
    silently ignores the others, so ``threadpool_limits(1)`` in the worker left 2 threads.
    """
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    from fullcar.threads import one_blas_thread

    seen: dict[str, list[int]] = {}
    first_in, second_in, first_out, release = (threading.Event() for _ in range(4))

    def design(name, entered, wait_for, left=None):
        with one_blas_thread():
            seen[name + " entered"] = _blas_threads()
            entered.set()
            wait_for.wait(30)
            seen[name + " leaving"] = _blas_threads()
        if left:
            left.set()

    with threadpool_limits(limits=2):
        host = _blas_threads()
        first = threading.Thread(target=design, args=("first", first_in, second_in, first_out))
        second = threading.Thread(target=design, args=("second", second_in, release))
        first.start()
        assert first_in.wait(30)
        second.start()
        assert first_out.wait(30)  # the first has left; the second is still designing
        seen["between"] = _blas_threads()
        release.set()
        first.join(30)
        second.join(30)
        after = _blas_threads()
    for moment in ("first entered", "second entered", "first leaving", "between", "second leaving"):
        assert set(seen[moment]) == {1}, f"{moment}: BLAS threads {seen[moment]} (host {host})"
    assert after == host, f"the host's thread count was not restored: {after} (was {host})"
