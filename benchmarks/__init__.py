"""Performance benchmarks of the fullcar co-simulation.

``python -m benchmarks [--quick]`` (``fullcar bench``) measures, side by side on one machine,
and writes ``artifacts/bench/performance.md`` (``docs/performance.md`` with ``--write-docs``):

1. our harness against OSP libcosim, FMPy's ``simulate_ssp`` and an fmu-manipulation-toolbox
   container FMU run by ``fmpy.simulate_fmu``, on the same exported ``.ssp`` system;
2. our harness against a monolithic in-process loop of the same model code (no FMI);
3. where the wall time goes (each FMU's Python code, pythonfmu's glue and ctypes, the master);
4. the real-time factor of the ``paper`` loop at h = 1 ms, passive and active;
5. scaling with stop time, recorded variables and output interval, and memory against stop time.

Every measurement runs in its own subprocess (:mod:`benchmarks.worker`): pythonfmu FMUs run
Python inside the host process, and peer tools must not share one. Times are best-of-N
(and medians) of wall-clock time; ratios are taken within one suite run. Nothing here is
asserted in tests: the machine is shared and noisy.
"""
