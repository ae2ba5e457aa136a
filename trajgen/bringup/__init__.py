"""Bring-up: from a box of new servos to a bus the waypoint file streams to.

The bodies of ``trajgen ports``, ``scan``, ``setup`` and ``reboot``; ``trajgen.cli`` parses
their arguments and maps their errors to exit codes.
"""
