"""The simulator: courses, the simulated Eleven (body, tentacle, sensors, camera).

``course`` (the data model, TOML loader, rasterisation), ``geometry`` (exact queries),
``terrain``, ``route`` (progress, repetitions, the reference follower), ``tentacle``,
``sensors``, ``camera`` and ``robot`` (:class:`~tacplan.sim.robot.SimRobot`).
"""
