"""KickCAT (through its Python wheel) as master: init, then SDO Information descriptions.

Usage: python3 slave_kickcat_info.py IFACE. Prints one JSON line with the object and entry
descriptions KickCAT decoded; exits 0 if it could ask. Run by tests/slave_soem_info.rs,
which makes the veth pair and namespace and serves the drive.
"""

import json
import sys
import time

import kickcat

link = kickcat.create_link(sys.argv[1], "")
# KickCAT waits a few ms for each frame by default; a Python master on a loaded 2-core test
# machine is descheduled for longer than that (the drive itself answers in microseconds).
link.set_timeout(0.01)
bus = kickcat.Bus(link)
t0 = time.monotonic()
bus.init(1.0)
t_init = time.monotonic() - t0
slave = bus.slaves()[0]
out = {"objects": {}, "entries": {}}
for index in (0x1000, 0x1018, 0x1C12, 0x6041, 0x6071):
    out["objects"][f"{index:04x}"] = list(bus.read_object_description(slave, index))
for index, sub in ((0x1018, 1), (0x6041, 0), (0x6071, 0), (0x1C12, 1)):
    out["entries"][f"{index:04x}:{sub}"] = list(bus.read_entry_description(slave, index, sub))
out["seconds"] = {"init": round(t_init, 3), "total": round(time.monotonic() - t0, 3)}
print(json.dumps(out))
