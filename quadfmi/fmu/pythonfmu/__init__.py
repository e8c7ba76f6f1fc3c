"""pythonfmu ``Fmi2Slave`` classes of the controller FMUs: thin adapters over :mod:`quadfmi.laws`.

Built by :func:`quadfmi.fmu.controllers.build_controller_fmus`; each FMU bundles a copy of
``quadfmi/laws`` as ``quadfmi_laws`` and ``_base.py`` as ``quadfmi_fmubase``.
"""
