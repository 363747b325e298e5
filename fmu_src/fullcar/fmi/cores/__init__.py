"""The behaviour behind each FMU, one module per core so that an FMU imports only its own.

``base`` (values, validation on set, rebuild on change), ``road``, ``plant``, ``sampled`` (the
sample clock every controller shares, and PassiveController), ``skyhook``, ``lqg``, ``lqr`` and
``output_feedback`` (these three run a design at initialization and need python-control).
A core knows nothing of FMI call order or pythonfmu (``fullcar.fmi.slave`` does).
"""
