"""The simulation layer: SUMO, road networks and the traffic an ego drives in.

:mod:`~lanesim.sim.sumo` is the only code that imports libsumo/TraCI or runs SUMO's
binaries. Above it: :mod:`~lanesim.sim.network` (static geometry read with sumolib),
:mod:`~lanesim.sim.roads` (roads as files: plain XML, ``net new``, netconvert),
:mod:`~lanesim.sim.traffic` (background demand and the ego's route),
:mod:`~lanesim.sim.warm_states` (cached warmed-up states),
:mod:`~lanesim.sim.route` (route coordinates), :mod:`~lanesim.sim.window` (the
ego-centred traffic window) and :mod:`~lanesim.sim.episode_start` (how an episode's
traffic starts).
"""
