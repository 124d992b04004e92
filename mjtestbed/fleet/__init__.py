"""The vehicles of a world and the supply that keeps them going.

- :mod:`.config`: the ``[fleet]`` of an episode config (units, roles, spawn rules, the mission
  rule);
- :mod:`.units`: the units placed on a world's terrain, their figures and the mission outcome;
- :mod:`.resupply`: the ``[resupply]`` of an episode config (the paper's trial, or depots,
  tankers and threats);
- :mod:`.rendezvous`: resupply as physics, one world's tankers, transfers and threats;
- :mod:`.logistics_planners`: the built-in planners ``nearest`` and ``covered``.

Below the kernel, which ticks them; above terrain, logistics, sensing and the SUTs' planning.
"""
