"""Mission upload benchmark: one mission to each of many simulated vehicles at once.

``swarm-sim`` runs as a child process on loopback (vehicle ``i`` on its own port, or all
on one port with ``--single-port``) with the simulator's per-packet loss; the ground
station's :class:`gcs.mavlink.MavlinkHub` uploads a 50-item mission to each of 50 vehicles
at once and verifies every one by download. Reported per loss rate: wall time from the
first ``MISSION_COUNT`` to the last verified mission, per-vehicle durations, the GCS's
retries (re-sent ``MISSION_COUNT`` / ``MISSION_REQUEST_INT``) and the requests the vehicles
repeated themselves. Targets: under 2 s at 0 % loss, under 10 s at 20 % loss, every
mission verified intact.

Beside it, in the same run, a parameter fetch of every vehicle at once
(:meth:`gcs.mavlink.MavlinkHub.fetch_parameters`: the paced list, then the lost indices
re-requested one by one): wall time to the last complete fetch, per-vehicle durations, and
the single-index re-requests. Targets: the same 2 s and 10 s, every fetch complete.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

__all__ = ["main", "run_once"]

TARGETS_S = {0.0: 2.0, 0.2: 10.0}
_WHAT_IF = ("import sys; import vehicle_sim.mav.mission_server as ms; ms.ITEM_TIMEOUT_S = float(sys.argv[1]); "
            "from vehicle_sim.cli import main; sys.exit(main(sys.argv[2:]))")
ORIGIN = (33.2140, -87.5440)


def _free_base(n: int, *, step: int = 10, tries: int = 100) -> int:
    """A base port with ``base + step*i`` bindable for all i < n (checked, not assumed)."""
    for _ in range(tries):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        base = s.getsockname()[1]
        s.close()
        if base + step * (n - 1) > 65535:
            continue
        ok = True
        for i in range(n):
            t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                t.bind(("127.0.0.1", base + step * i))
            except OSError:
                ok = False
            finally:
                t.close()
            if not ok:
                break
        if ok:
            return base
    raise RuntimeError("no free UDP port range on 127.0.0.1")


def _scenario_text(n: int, loss: float) -> str:
    cols = 10
    agents = []
    for i in range(n):
        x, y = 200.0 + 400.0 * (i % cols), 200.0 + 400.0 * (i // cols)
        agents.append(f"[[agents]]\nx = {x}\ny = {y}\nheading_deg = 90.0\nspeed = 25.0\nalt = 120.0\n")
    return textwrap.dedent(f"""
        [area]
        origin = {{ lat = {ORIGIN[0]}, lon = {ORIGIN[1]}, alt = 0.0 }}
        bounds_m = [0.0, 0.0, 6000.0, 6000.0]
        cell_m = 50.0

        [obstacles]
        random_density = 0.0

        [[targets]]
        x = 5000.0
        y = 5000.0

        [sensor]
        clutter_rate = 0.0

        [faults]
        packet_loss = {loss}

        [run]
        duration_s = 100000.0
        seed = 11
        """) + "\n" + "\n".join(agents)


def _missions(n: int, n_items: int):
    from gcs.missions import build_mission
    from planner.geodesy import LocalFrame

    frame = LocalFrame(ORIGIN[0], ORIGIN[1], 0.0)
    out = {}
    for i in range(n):
        x0, y0 = 200.0 + 400.0 * (i % 10), 200.0 + 400.0 * (i // 10)
        pts = [[x0, y0]] + [[x0 + 60.0 * k, y0 + (80.0 if k % 2 else -80.0) + 0.5 * i] for k in range(1, n_items)]
        out[i + 1] = build_mission(frame, pts, alt_m=100.0 + i, acceptance_radius_m=30.0)
    return out


def run_once(*, vehicles: int = 50, items: int = 50, loss: float = 0.0, single_port: bool = False,
             window: int | None = None, timeout_s: float = 120.0, sim_item_timeout_s: float | None = None) -> dict:
    """One measurement; returns a dict of the figures (see :func:`main` for the table)."""
    from gcs.mavlink import MavlinkHub, MissionTimeouts

    base = _free_base(1 if single_port else vehicles)
    urls = [f"udpin:127.0.0.1:{base}"] if single_port else [f"udpin:127.0.0.1:{base + 10 * i}"
                                                              for i in range(vehicles)]
    missions = _missions(vehicles, items)
    with tempfile.TemporaryDirectory(prefix="bench-mission-") as tmp:
        scen = Path(tmp) / "scenario.toml"
        scen.write_text(_scenario_text(vehicles, loss))
        args = [str(scen), "--speedup", "1", "--out", str(Path(tmp) / "sim"), "--duration", "100000", "--seed", "11"]
        args += ["--single-port", f"127.0.0.1:{base}"] if single_port else ["--port-base", str(base)]
        if sim_item_timeout_s is None:
            cmd = [sys.executable, "-m", "vehicle_sim.cli", *args]
        else:
            # What-if: the simulator's upload re-request interval (its ITEM_TIMEOUT_S, 1.5 s)
            # set to another value in the child only, e.g. the spec's 0.25 s item timeout.
            cmd = [sys.executable, "-c", _WHAT_IF, str(sim_item_timeout_s), *args]
        hub = MavlinkHub(urls, mission_timeouts=MissionTimeouts(download_window=window))
        proc = None
        try:
            hub.start()
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                    env={**os.environ, "PYTHONUNBUFFERED": "1"})
            seen = hub.wait_for_vehicles(range(1, vehicles + 1), timeout_s=30.0)
            if len(seen) < vehicles:
                raise RuntimeError(f"only {len(seen)} of {vehicles} simulated vehicles answered")
            time.sleep(0.5)  # let the first telemetry burst pass, as a GCS would after connecting
            t0 = time.monotonic()
            futs = {s: hub.upload_mission(s, its, verify=True) for s, its in missions.items()}
            results = {s: f.result(timeout=timeout_s) for s, f in futs.items()}
            wall = time.monotonic() - t0
            t0 = time.monotonic()
            pfuts = {s: hub.fetch_parameters(s) for s in missions}
            fetches = {s: f.result(timeout=timeout_s) for s, f in pfuts.items()}
            param_wall = time.monotonic() - t0
        finally:
            hub.close()
            if proc is not None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=10.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=5.0)
    durations = [r.duration_s for r in results.values()]
    uploads = [r.upload_s for r in results.values() if r.upload_s is not None]
    return {
        "loss": loss, "vehicles": vehicles, "items": items, "wall_s": wall,
        "ok": sum(r.ok for r in results.values()), "verified": sum(bool(r.verified) for r in results.values()),
        "median_s": statistics.median(durations), "max_s": max(durations),
        "median_upload_s": statistics.median(uploads) if uploads else float("nan"),
        "max_upload_s": max(uploads) if uploads else float("nan"),
        "no_final_ack": sum(r.result == "NO_FINAL_ACK" for r in results.values()),
        "retries": sum(r.retries for r in results.values()),
        "rerequests": sum(r.rerequests for r in results.values()),
        "failures": sorted({r.result for r in results.values() if not r.ok}),
        "params": {
            "wall_s": param_wall, "complete": sum(f.ok for f in fetches.values()),
            "count_median": statistics.median(f.count for f in fetches.values()),
            "median_s": statistics.median(f.duration_s for f in fetches.values()),
            "max_s": max(f.duration_s for f in fetches.values()),
            # Requests beyond each vehicle's one PARAM_REQUEST_LIST: lists re-sent, indices asked again.
            "rerequests": sum(f.requests - 1 for f in fetches.values()),
            "failures": sorted({f"{f.result}: {f.error}" for f in fetches.values() if not f.ok}),
        },
    }


def main(argv: list[str] | None = None) -> int:
    """Print the table; returns 0 when every mission was verified intact, else 1."""
    p = argparse.ArgumentParser(prog="swarm-gcs bench mission", description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", type=int, default=50)
    p.add_argument("--items", type=int, default=50, help="items per mission, home included")
    p.add_argument("--loss", type=float, nargs="+", default=[0.0, 0.2], help="packet loss rates (each direction)")
    p.add_argument("--single-port", action="store_true", help="all vehicles on one GCS port, routed by sysid")
    p.add_argument("--window", type=int, default=None,
                   help="download requests in flight per vehicle (default: the hub's choice, 8 for ArduPilot-type "
                        "vehicles such as the simulator, 1 otherwise)")
    p.add_argument("--sim-item-timeout", type=float, metavar="S",
                   help="what-if: the simulator re-requests a lost upload item after S s (its default is 0.25)")
    args = p.parse_args(argv)
    if args.vehicles < 1 or args.items < 2 or any(not 0 <= x < 1 for x in args.loss):
        p.error("need >= 1 vehicle, >= 2 items, loss in [0, 1)")
    mode = "one shared port" if args.single_port else "one port per vehicle"
    print(f"mission upload: {args.vehicles} vehicles x {args.items} items at once, each verified by download "
          f"({mode}, download window {args.window or 'auto'}); swarm-sim child process, loopback"
          + (f"; what-if: simulator re-requests after {args.sim_item_timeout:g} s" if args.sim_item_timeout else ""))
    hdr = f"{'loss':>5} {'verified':>9} {'wall s':>7} {'median s':>9} {'max s':>6} {'upload med/max s':>17} " \
          f"{'retries':>8} {'vehicle re-req':>15} {'no ACK':>7} {'target':>7} {'met':>4}"
    print(hdr)
    all_ok = True
    rows = []
    for loss in args.loss:
        r = run_once(vehicles=args.vehicles, items=args.items, loss=loss, single_port=args.single_port,
                     window=args.window, sim_item_timeout_s=args.sim_item_timeout)
        target = TARGETS_S.get(round(loss, 3))
        met = "-" if target is None else ("yes" if r["wall_s"] < target and r["verified"] == r["vehicles"] else "NO")
        all_ok &= r["verified"] == r["vehicles"]
        updown = f"{r['median_upload_s']:.2f}/{r['max_upload_s']:.2f}"
        print(f"{100 * loss:>4.0f}% {r['verified']:>4}/{r['vehicles']:<4} {r['wall_s']:>7.2f} {r['median_s']:>9.2f} "
              f"{r['max_s']:>6.2f} {updown:>17} {r['retries']:>8} {r['rerequests']:>15} {r['no_final_ack']:>7} "
              f"{('< %g s' % target) if target else '-':>7} {met:>4}"
              + (f"  failures: {', '.join(r['failures'])}" if r["failures"] else ""))
        rows.append(r)
    print("\nparameter fetch, same run: every vehicle's full list at once (after the uploads)")
    print(f"{'loss':>5} {'complete':>9} {'params':>7} {'wall s':>7} {'median s':>9} {'max s':>6} {'re-requests':>12} "
          f"{'target':>7} {'met':>4}")
    for r in rows:
        pr = r["params"]
        target = TARGETS_S.get(round(r["loss"], 3))
        met = "-" if target is None else ("yes" if pr["wall_s"] < target and pr["complete"] == r["vehicles"] else "NO")
        all_ok &= pr["complete"] == r["vehicles"]
        print(f"{100 * r['loss']:>4.0f}% {pr['complete']:>4}/{r['vehicles']:<4} {pr['count_median']:>7.0f} "
              f"{pr['wall_s']:>7.2f} {pr['median_s']:>9.2f} {pr['max_s']:>6.2f} {pr['rerequests']:>12} "
              f"{('< %g s' % target) if target else '-':>7} {met:>4}"
              + (f"  failures: {'; '.join(pr['failures'])}" if pr["failures"] else ""))
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
