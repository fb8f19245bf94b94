"""SOEM (through pysoem) as master against the virtual drive on a veth end.

Usage: python3 slave_soem.py IFACE [dc]. Prints one JSON line with what it saw; exits 0 only
if the drive reached OP, operation enabled in CST, and torque moved it. Run by
tests/slave_soem.rs, which makes the veth pair and namespace and serves the drive.
"""

import json
import struct
import sys
import time

import pysoem

iface = sys.argv[1]
use_dc = len(sys.argv) > 2 and sys.argv[2] == "dc"
out = {}
m = pysoem.Master()
m.open(iface)
try:
    n = m.config_init()
    out["slaves"] = n
    assert n == 1, f"expected 1 slave, found {n}"
    s = m.slaves[0]
    out.update(man=s.man, id=s.id, rev=s.rev, name=s.name)

    def setup(pos):
        sl = m.slaves[pos]
        # Elmo: no complete access, so subindex by subindex, in PRE-OP.
        for index, pdos in ((0x1C12, (0x1602, 0x160B)), (0x1C13, (0x1A02, 0x1A11))):
            sl.sdo_write(index, 0, struct.pack("<B", 0))
            for i, pdo in enumerate(pdos, start=1):
                sl.sdo_write(index, i, struct.pack("<H", pdo))
            sl.sdo_write(index, 0, struct.pack("<B", len(pdos)))
        sl.sdo_write(0x6060, 0, struct.pack("<b", 10))

    s.config_func = setup
    m.config_map()
    if use_dc:
        out["dc"] = bool(m.config_dc())
    out["outputs"] = len(s.output)
    out["inputs"] = len(s.input)
    out["device_type"] = struct.unpack("<I", s.sdo_read(0x1000, 0))[0]
    out["rated_torque"] = struct.unpack("<I", s.sdo_read(0x6076, 0))[0]
    # 21 bytes: a normal upload, segmented when the mailbox is small.
    out["device_name"] = s.sdo_read(0x1008, 0).decode()
    try:
        s.sdo_read(0x2345, 0)
        out["abort"] = None
    except pysoem.SdoError as e:
        out["abort"] = e.abort_code

    assert m.state_check(pysoem.SAFEOP_STATE, 50000) == pysoem.SAFEOP_STATE
    m.send_processdata()
    m.receive_processdata(2000)
    m.state = pysoem.OP_STATE
    m.write_state()
    reached = None
    for _ in range(200):
        m.send_processdata()
        m.receive_processdata(2000)
        reached = m.state_check(pysoem.OP_STATE, 5000)
        if reached == pysoem.OP_STATE:
            break
    m.read_state()
    out["op"] = reached == pysoem.OP_STATE and m.slaves[0].state == pysoem.OP_STATE
    out["expected_wkc"] = m.expected_wkc

    wkc_ok = 0
    sw = 0
    enabled = 0
    for _ in range(300):
        if sw & 0x6F == 0x27:
            cw, torque = 0x0F, 400
            enabled += 1
        elif sw & 0x6F == 0x23:
            cw, torque = 0x0F, 0
        elif sw & 0x6F == 0x21:
            cw, torque = 0x07, 0
        else:
            cw, torque = 0x06, 0
        s.output = struct.pack("<hHbx", torque, cw, 10)
        m.send_processdata()
        if m.receive_processdata(2000) == m.expected_wkc:
            wkc_ok += 1
        pos, tq, sw, mode, vel = struct.unpack("<ihHbxi", bytes(s.input))
        time.sleep(0.001)
    out.update(wkc_ok=wkc_ok, statusword=sw, mode=mode, torque=tq, position=pos,
               velocity=vel, enabled_cycles=enabled)
    m.state = pysoem.INIT_STATE
    m.write_state()
    out["init"] = m.state_check(pysoem.INIT_STATE, 50000) == pysoem.INIT_STATE
finally:
    m.close()
print(json.dumps(out))
ok = (out.get("op") and out["statusword"] & 0x6F == 0x27 and out["mode"] == 10
      and out["torque"] == 400 and out["velocity"] > 0 and out["wkc_ok"] >= 290)
sys.exit(0 if ok else 1)
