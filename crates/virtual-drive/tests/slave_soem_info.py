"""SOEM (through pysoem) reads the virtual drive's object dictionary by CoE SDO Information.

Usage: python3 slave_soem_info.py IFACE. Prints one JSON line: for each object SOEM found,
its name, object code, data type and entries (name, data type, bit length, access). Run by
tests/slave_soem_info.rs, which makes the veth pair and namespace and serves the drive.
"""

import json
import sys

import pysoem

m = pysoem.Master()
m.open(sys.argv[1])
try:
    n = m.config_init()
    assert n == 1, f"expected 1 slave, found {n}"
    od = {}
    for obj in m.slaves[0].od:
        od[f"{obj.index:04x}"] = {
            "name": obj.name.decode(errors="replace"),
            "code": obj.object_code,
            "type": obj.data_type,
            "entries": [
                [e.name.decode(errors="replace"), e.data_type, e.bit_length, e.obj_access]
                for e in obj.entries
            ],
        }
finally:
    m.close()
print(json.dumps(od))
