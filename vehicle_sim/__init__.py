"""SITL-style simulated fixed-wing swarm: LQR lateral dynamics, targets, sensor feed, MAVLink vehicles.

Entry points: :class:`vehicle_sim.world.World` (lockstep, no sockets),
:class:`vehicle_sim.runtime.SimRuntime` (networked), :func:`vehicle_sim.cli.main`
(``swarm-sim``). See ``docs/vehicle_sim.md``.
"""
