"""Read the entries of a .wpilog the example wrote (test helper; wpiutil's reader)."""

from __future__ import annotations

import struct

import numpy as np
from wpiutil.log import DataLogReader


def read(path) -> dict[str, tuple[str, np.ndarray, list]]:
    """Entry name -> (type, timestamps s, values): struct and double[] values as tuples of
    floats, double as float, string as str."""
    reader = DataLogReader(str(path))
    if not reader.isValid():
        raise ValueError(f"{path}: not a .wpilog")
    names, out = {}, {}
    for rec in reader:
        if rec.isStart():
            d = rec.getStartData()
            names[d.entry] = (d.name, d.type)
            out[d.name] = (d.type, [], [])
        elif not rec.isControl():
            name, typ = names[rec.getEntry()]
            if typ.startswith("struct:"):
                raw = bytes(rec.getRaw())
                value = struct.unpack(f"<{len(raw) // 8}d", raw)
            elif typ == "double[]":
                value = tuple(rec.getDoubleArray())
            elif typ == "double":
                value = rec.getDouble()
            elif typ == "string":
                value = rec.getString()
            else:
                continue
            out[name][1].append(rec.getTimestamp() * 1e-6)
            out[name][2].append(value)
    return {k: (t, np.array(ts), vs) for k, (t, ts, vs) in out.items()}
