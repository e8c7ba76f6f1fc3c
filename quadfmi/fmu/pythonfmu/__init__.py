"""The pythonfmu variant of the controller FMUs: ``_base.FastSlave``, the ``Fmi2Slave`` that runs a
law of :data:`quadfmi.laws.interfaces.CONTROLLERS` on floats, and the FMI 2.0 status shim.

Built by :func:`quadfmi.fmu.controllers.build_controller_fmus` from one adapter script per
controller (:data:`quadfmi.fmu.controllers.ADAPTER`); each FMU bundles a copy of
``quadfmi/laws`` as ``quadfmi_laws`` and ``_base.py`` as ``quadfmi_fmubase``.
"""
