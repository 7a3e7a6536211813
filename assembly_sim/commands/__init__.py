"""Command glue: what a command does on a dataset folder, composing the libraries beneath it.

``render`` and ``generate --preview`` need both a dataset folder (:mod:`assembly_sim.datasets`)
and drawings (:mod:`assembly_sim.manual`); the loops that join them live here, above both, so
neither library imports the other. The CLI (:mod:`assembly_sim.cli`) parses arguments and calls
these; scripts and tests may call them directly.
"""
