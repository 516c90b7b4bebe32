"""tacplan: hierarchical planning for robots that find their way by touch.

The layers (see DESIGN.md): ``maps`` (the world model built from contacts), ``planners``
(the global layer), ``local`` (the reactive layer and the speed gate), ``stack`` (the one
composition root), ``sim`` and ``hardware`` (the robots), ``experiments`` and ``cli``.
"""

__version__ = "0.1.0"
