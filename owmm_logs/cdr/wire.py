"""CDR's wire layout as the contract's messages use it: the encapsulation header and the
packed primitives (XCDR1, little endian, as ROS 2 writes)."""

from __future__ import annotations

import struct

CDR_LE = b"\x00\x01"
"""The encapsulation kind of little-endian plain CDR, the only one handled here."""

ENCAPSULATION = CDR_LE + b"\x00\x00"
U32 = struct.Struct("<I")
I32U32 = struct.Struct("<iI")
F32 = struct.Struct("<f")
F64X3 = struct.Struct("<3d")
F64X7 = struct.Struct("<7d")
