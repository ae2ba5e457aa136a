"""Teaching by hand: ``trajgen record`` turns poses or a demonstration into a waypoint file.

- :mod:`trajgen.record.torque`: torque off on the joints taught and back on, holding, however
  the recording ends;
- :mod:`trajgen.record.capture`: keyframes on Enter, or a demonstration at a fixed rate;
- :mod:`trajgen.record.output`: the waypoint file, keyframes as kept or a demonstration fitted
  to the fewest waypoints within a tolerance (:func:`trajgen.fit.fit_waypoints`);
- :mod:`trajgen.record.session`: the order of it all; :mod:`trajgen.record.command`: the
  command line's side.

Kept free of imports so that the command line's parser can load :mod:`.arguments` cheaply.
"""
