"""What a formation run measured, above the master that steps any SSP.

:mod:`~quadfmi.formation.summary` knows what the columns of a formation's signal table mean (each
quad's ``<quad>_plant.x/y/z``, its supervisor's ``active``, its reference's ``x_ref/y_ref/z_ref``)
and sets the master's compiled observer (:class:`quadfmi.master.accumulator.SummaryAccumulator`)
to them: pair distances and the closest pairs, supervisor activations, formation error, the
collision distance, when a formation counts as "many quads", and the close pairs that no
supervisor watches. The views (:mod:`quadfmi.views`), ``quadfmi run`` and the sweeps read them.
"""
