"""``--signing-key`` on both command lines: file mode checked (exit 2, the key never shown),
and a signed simulator run reports its refusals in ``safety.json``."""

from __future__ import annotations

import json
import os
import socket

import lab.cli
import vehicle_sim.cli

from sim_mavpeer import free_port_base

KEY_HEX = bytes(range(7, 39)).hex()


def _scenario(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("""
[area]
origin = { lat = 33.2140, lon = -87.5440, alt = 0.0 }
bounds_m = [0.0, 0.0, 3000.0, 3000.0]
cell_m = 50.0

[obstacles]
random_density = 0.0

[[agents]]
x = 100.0
y = 200.0
heading_deg = 90.0
speed = 25.0
alt = 120.0

[[targets]]
x = 2000.0
y = 500.0

[run]
duration_s = 60.0
seed = 1
""")
    return p


def _key(tmp_path, mode):
    k = tmp_path / f"key{mode:o}"
    k.write_text(KEY_HEX + "\n")
    os.chmod(k, mode)
    return k


def test_open_key_file_is_refused_by_both_commands(tmp_path, capsys):
    scen = _scenario(tmp_path)
    key = _key(tmp_path, 0o644)
    assert vehicle_sim.cli.main([str(scen), "--signing-key", str(key), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "swarm-sim: signing key" in err and "0644" in err and "chmod 600" in err and KEY_HEX not in err
    assert lab.cli.main(["run", str(scen), "--signing-key", str(key), "--out", str(tmp_path / "g")]) == 2
    err = capsys.readouterr().err
    assert "swarm-gcs: signing key" in err and "chmod 600" in err and KEY_HEX not in err
    assert not (tmp_path / "g").exists()
    assert vehicle_sim.cli.main([str(scen), "--signing-state", str(tmp_path / "st")]) == 2
    assert "needs --signing-key" in capsys.readouterr().err


def test_signed_simulator_counts_unsigned_commands_in_safety_json(tmp_path, capsys):
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    scen = _scenario(tmp_path)
    key = _key(tmp_path, 0o600)
    base = free_port_base(1)
    gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs_sock.bind(("127.0.0.1", base))
    gcs_sock.settimeout(5.0)
    import threading
    got = {}

    def peer():
        # Answer the simulator's first datagram with unsigned commands.
        try:
            data, addr = gcs_sock.recvfrom(65535)
        except OSError:
            return
        got["first"] = data
        mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        for _ in range(3):
            gcs_sock.sendto(mav.command_long_encode(1, 1, 176, 0, 1, 12, 0, 0, 0, 0, 0).pack(mav), addr)

    t = threading.Thread(target=peer, daemon=True)
    t.start()
    out = tmp_path / "run"
    rc = vehicle_sim.cli.main([str(scen), "--signing-key", str(key), "--out", str(out), "--port-base", str(base),
                               "--duration", "6", "--speedup", "4"])
    t.join(timeout=5.0)
    gcs_sock.close()
    assert rc == 0, capsys.readouterr().err
    assert got["first"][0] == 0xFD and got["first"][2] & 1  # the vehicle signs what it sends
    safety = json.loads((out / "safety.json").read_text())
    assert safety["signing"]["rejected"] == [{"unsigned": 3, "bad_signature": 0, "replayed": 0}]
    state = json.loads((tmp_path / "key600.sim-state.json").read_text())
    assert state["clean"] is True and "vehicle 1" in state["channels"]
    assert KEY_HEX not in capsys.readouterr().out
