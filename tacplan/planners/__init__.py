"""The global layer: one cost field, three planners (T-D* Lite, OMPL RRT*, A*) behind the
:class:`~tacplan.planners.protocol.GlobalPlanner` protocol, picked by name from
:data:`~tacplan.planners.protocol.PLANNERS`."""
