"""The Rerun scene of a replay: ``replay_scene`` builds it from a replay result, ``stream``
logs it (``robot`` the arms, ``pose`` the tool frames and the carried box, ``collisions`` the
scene's obstacles and the colliding links, ``signals`` the plots, ``blueprint`` the default
layout and camera, ``sinks`` where it goes), ``scene`` and ``scene_events`` hold its data
(numpy only), ``style`` its colours and sizes, ``rrd_info`` what an .rrd holds. Nothing is
imported here, so that importing one module does not pull in rerun for the others.
"""
