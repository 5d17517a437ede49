"""The time-of-day semantic planner (pure core; the node is ``semantic_nav.ros.planner_node``).

Modules:

=============  ==============================================================================
``config``     ``config/costs.yaml``: cost profiles, inflation, the Nav2 mask scale, schedule
``schedule``   weekday/time-of-day windows in an IANA time zone (may cross midnight)
``costmap``    semantic map + profile → cost-factor grid (``np.inf`` lethal); Nav2 mask 0..100
``astar``      optimal 8-connected A* (``astar_route``) and nearest-of-a-set (``nearest_route``)
``smoothing``  string pulling that never crosses a dearer cell nor raises the cost
``regions``    named regions: connected components of the label map
``goals``      goals by position, label or region name
``planner``    ``SemanticPlanner`` / ``plan_path``: all of the above on one map
``render``     the paper's Fig. 7: a PNG of the map with the paths at several times
``examples``   a synthetic office floor for examples and tests
``commands``   the ``semantic-nav plan | regions | schedule | example-map`` sub-commands
=============  ==============================================================================

Nothing is imported here, so ``semantic-nav`` starts without compiling anything; the numba
kernels load with ``astar`` and ``smoothing``.
"""
