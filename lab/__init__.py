"""The lab: everything that composes the ground station with the simulator or judges it.

The command line (``swarm-gcs``, :mod:`lab.cli`) is the composition root; the demo
(:mod:`lab.demo`: ``swarm-sim`` as a child process plus a live run), the offline lockstep
runner (:mod:`lab.offline`), the evaluation against truth (:mod:`lab.evaluation`) and the
benchmarks (:mod:`lab.bench`) live here. The ground station library (:mod:`gcs`) never
imports this package or :mod:`vehicle_sim` (``docs/architecture.md``).
"""
