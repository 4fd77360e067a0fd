"""What an ego perceives: bird's-eye frames, the ray sensor, observation stacks, lanes.

:mod:`~lanesim.observe.render` (frames, drawn from :mod:`~lanesim.observe.road_tiles`
and degraded by :mod:`~lanesim.observe.augment`), :mod:`~lanesim.observe.hud`,
:mod:`~lanesim.observe.sensor` (the 360-ray occupancy sensor),
:mod:`~lanesim.observe.stacks` (the image/sensor/ego frame stacks a decision sees),
:mod:`~lanesim.observe.highway_types` (highway-env's kinematics, occupancy grid and
TTC), :mod:`~lanesim.observe.network_map` (a picture of a whole network) and
:mod:`~lanesim.observe.lanes` (classical lane detection and its ground truth).
Everything here reads the simulation layer; nothing here steps it.
"""
