"""Peer co-simulation tools, one module per tool, each meant to run in a child process.

``python -m harness.verify.peer_runners.<tool> REQUEST.json`` reads a JSON request, runs the
tool and writes the recording to ``request["out"]`` (``.npy``) and its timings and notes to
``request["out"] + ".json"``, both fsynced before the process ends (:mod:`.protocol`).

* :mod:`.libcosim`: OSP libcosim's fixed-step algorithm (libcosimpy) on an ``.ssp``;
* :mod:`.fmpy_ssp`: FMPy's ``fmpy.ssp.simulation.simulate_ssp`` on an ``.ssp``;
* :mod:`.container`: an fmu-manipulation-toolbox container FMU, built by ``fmucontainer`` and
  run by ``fmpy.simulate_fmu``.

:mod:`harness.verify.peers` launches them as child processes; the benchmark worker
(:mod:`benchmarks.worker`, itself a child process) calls each module's ``run`` directly.
A process that ran pythonfmu FMUs in two tools has crashed at exit, so no process runs two.
"""
