"""Physics validation: is a posed assembly physically plausible?

- :mod:`~assembly_sim.physics.collision`: CoACD convex decomposition, content-addressed hull cache.
- :mod:`~assembly_sim.physics.shape`: per-part derived collision data (FCL geometry, mass properties).
- :mod:`~assembly_sim.physics.proximity`: broadphase + narrowphase hull distances (python-fcl GJK,
  never its EPA) and penetration depths.
- :mod:`~assembly_sim.physics.separating_axis`: exact penetration depth of two convex hulls.
- :mod:`~assembly_sim.physics.interpenetration`: hull penetration depth and overlap fraction per part pair.
- :mod:`~assembly_sim.physics.contact`: hull contact graph; connected and rooted.
- :mod:`~assembly_sim.physics.scene`: the PyBullet world of compound bodies.
- :mod:`~assembly_sim.physics.stability`: welded and free gravity settling.
- :mod:`~assembly_sim.physics.surface`: a part's repaired surface mesh with dense samples.
- :mod:`~assembly_sim.physics.surface_query`: surface interpenetration and contact, pair by pair.
- :mod:`~assembly_sim.physics.statics`: jointed stability as static equilibrium (a linear program).
- :mod:`~assembly_sim.physics.config`: every physics setting in one object.
- :mod:`~assembly_sim.physics.verdict`: the judge's typed answer; the keys of P (no PyBullet import).
- :mod:`~assembly_sim.physics.judge`: the judge, producing a verdict.

Nothing is imported here, so ``import assembly_sim.physics`` stays light.
"""
