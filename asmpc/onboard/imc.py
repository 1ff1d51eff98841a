"""A minimal IMC codec: exactly the messages asmpc exchanges with LSTS DUNE (standard library only).

IMC (the LSTS Inter-Module Communication protocol, ``IMC.xml`` of github.com/LSTS/imc) frames
every message as

    header (20 bytes)  sync u16 = 0xFE54, mgid u16, size u16 (payload bytes), timestamp fp64 [s, Unix],
                       src u16, src_ent u8, dst u16, dst_ent u8
    payload (size bytes) the message's fields in IMC.xml order, packed, no padding
    footer (2 bytes)   CRC-16 IBM (poly 0x8005, reflected 0xA001, init 0) of header + payload

all little-endian (a frame whose sync reads 0x54FE was written big-endian; it is decoded too).
The messages, with the field types of IMC.xml (fp32 / fp64 IEEE, u8 / u32 unsigned):

    EstimatedState  350  lat fp64 [rad], lon fp64 [rad], height fp32 [m], x y z fp32 [m, NED offsets from
                         (lat, lon, height)], phi theta psi fp32 [rad], u v w fp32 [m/s, body], vx vy vz
                         fp32 [m/s, NED], p q r fp32 [rad/s, body], depth fp32 [m], alt fp32 [m]   (88 bytes)
    DesiredHeading  400  value fp64 [rad from true north]                                          (8)
    DesiredZ        401  value fp32 [m], z_units u8 (0 NONE, 1 DEPTH, 2 ALTITUDE, 3 HEIGHT)        (5)
    DesiredSpeed    402  value fp64, speed_units u8 (0 METERS_PS, 1 RPM, 2 PERCENTAGE)             (9)
    DesiredPath     406  path_ref u32, start_lat fp64, start_lon fp64, start_z fp32, start_z_units u8,
                         end_lat fp64, end_lon fp64, end_z fp32, end_z_units u8, speed fp32,
                         speed_units u8, lradius fp32 [m], flags u8 (0x01 START, 0x02 DIRECT,
                         0x04 NO_Z, 0x08 3DTRACK, 0x10 CCLOCKW, ...)                                (56)
    ControlLoops    507  enable u8 (0 DISABLE, 1 ENABLE), mask u32 (0x08 DEPTH, 0x40 YAW, 0x80 SPEED,
                         ...), scope_ref u32                                                         (9)

The test suite holds this codec to frames serialised by imcpy 1.1.2 (the pybind11 binding of
DUNE's own C++ IMC library; tests/test_imc_codec.py) byte for byte. Other messages in a stream
are skipped by :func:`iter_frames` (their size is in the header), never an error.

An LSF file (DUNE's log, ``Data.lsf`` or ``Data.lsf.gz``) is a concatenation of frames:
:func:`read_lsf` reads one. Every function here raises :class:`ImcError` (a ValueError) on bad
input, never anything else.
"""

from __future__ import annotations

import gzip
import struct
from dataclasses import dataclass, fields

SYNC = 0xFE54
HEADER = struct.Struct("<HHHdHBHB")         # sync, mgid, size, timestamp, src, src_ent, dst, dst_ent
HEADER_BE = struct.Struct(">HHHdHBHB")
HEADER_SIZE = HEADER.size                   # 20
FOOTER_SIZE = 2
MAX_PAYLOAD = 65535
#: IMC's "any" / "unknown" addresses
ADDR_ANY = 0xFFFF
ENT_ANY = 0xFF

# enumerations (IMC.xml)
Z_NONE, Z_DEPTH, Z_ALTITUDE, Z_HEIGHT = 0, 1, 2, 3
SPEED_MPS, SPEED_RPM, SPEED_PERCENT = 0, 1, 2
PATH_START, PATH_DIRECT, PATH_NO_Z = 0x01, 0x02, 0x04
CL_DEPTH, CL_YAW, CL_SPEED, CL_PATH = 0x08, 0x40, 0x80, 0x01


class ImcError(ValueError):
    """A frame that is not IMC: bad sync, short, bad CRC, a payload of the wrong size."""


def _crc_table():
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0xA001 if c & 1 else c >> 1
        table.append(c)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16(data: bytes, crc: int = 0) -> int:
    """CRC-16 IBM (ANSI; poly x^16 + x^15 + x^2 + 1 reflected, init 0), as IMC's footer."""
    t = _CRC_TABLE
    for b in data:
        crc = (crc >> 8) ^ t[(crc ^ b) & 0xFF]
    return crc


@dataclass(frozen=True)
class Header:
    mgid: int
    size: int
    timestamp: float = 0.0
    src: int = ADDR_ANY
    src_ent: int = ENT_ANY
    dst: int = ADDR_ANY
    dst_ent: int = ENT_ANY


class _Message:
    """Base: subclasses are dataclasses whose fields, in order, are the payload (``_FMT``)."""
    MGID: int = -1
    _FMT: struct.Struct

    def pack_payload(self) -> bytes:
        try:
            return self._FMT.pack(*(getattr(self, f.name) for f in fields(self)))
        except (struct.error, TypeError, OverflowError, ValueError) as exc:
            raise ImcError(f"{type(self).__name__}: cannot pack {self!r}: {exc}") from None

    @classmethod
    def unpack_payload(cls, payload: bytes, big_endian: bool = False):
        fmt = cls._FMT if not big_endian else struct.Struct(">" + cls._FMT.format[1:])
        if len(payload) != fmt.size:
            raise ImcError(f"{cls.__name__} (id {cls.MGID}): payload of {len(payload)} bytes, expected {fmt.size}")
        return cls(*fmt.unpack(payload))


@dataclass
class EstimatedState(_Message):
    """IMC EstimatedState (350): the navigation solution (units in the module docstring)."""
    lat: float = 0.0
    lon: float = 0.0
    height: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    phi: float = 0.0
    theta: float = 0.0
    psi: float = 0.0
    u: float = 0.0
    v: float = 0.0
    w: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    p: float = 0.0
    q: float = 0.0
    r: float = 0.0
    depth: float = 0.0
    alt: float = -1.0
    MGID = 350
    _FMT = struct.Struct("<ddf" + "f" * 17)


@dataclass
class DesiredHeading(_Message):
    """IMC DesiredHeading (400): ``value`` [rad], from true north, clockwise."""
    value: float = 0.0
    MGID = 400
    _FMT = struct.Struct("<d")


@dataclass
class DesiredZ(_Message):
    """IMC DesiredZ (401): ``value`` [m] in ``z_units`` (Z_DEPTH: below the surface)."""
    value: float = 0.0
    z_units: int = Z_DEPTH
    MGID = 401
    _FMT = struct.Struct("<fB")


@dataclass
class DesiredSpeed(_Message):
    """IMC DesiredSpeed (402): ``value`` in ``speed_units`` (m/s, RPM or %)."""
    value: float = 0.0
    speed_units: int = SPEED_MPS
    MGID = 402
    _FMT = struct.Struct("<dB")


@dataclass
class DesiredPath(_Message):
    """IMC DesiredPath (406): track from the start point (flag PATH_START) to the end point."""
    path_ref: int = 0
    start_lat: float = 0.0
    start_lon: float = 0.0
    start_z: float = 0.0
    start_z_units: int = Z_NONE
    end_lat: float = 0.0
    end_lon: float = 0.0
    end_z: float = 0.0
    end_z_units: int = Z_NONE
    speed: float = 0.0
    speed_units: int = SPEED_MPS
    lradius: float = 0.0
    flags: int = 0
    MGID = 406
    _FMT = struct.Struct("<IddfBddfBfBfB")


@dataclass
class ControlLoops(_Message):
    """IMC ControlLoops (507): enable (1) or disable (0) the loops in ``mask``."""
    enable: int = 1
    mask: int = CL_YAW | CL_SPEED | CL_DEPTH
    scope_ref: int = 0
    MGID = 507
    _FMT = struct.Struct("<BII")


MESSAGES = {c.MGID: c for c in (EstimatedState, DesiredHeading, DesiredZ, DesiredSpeed, DesiredPath, ControlLoops)}


def encode(msg: _Message, *, timestamp: float = 0.0, src: int = ADDR_ANY, src_ent: int = ENT_ANY,
           dst: int = ADDR_ANY, dst_ent: int = ENT_ANY) -> bytes:
    """One little-endian IMC frame of ``msg``."""
    payload = msg.pack_payload()
    try:
        head = HEADER.pack(SYNC, msg.MGID, len(payload), float(timestamp), src, src_ent, dst, dst_ent)
    except (struct.error, TypeError, ValueError) as exc:
        raise ImcError(f"header: {exc}") from None
    body = head + payload
    return body + struct.pack("<H", crc16(body))


def decode(frame: bytes, *, check_crc: bool = True):
    """(Header, message) of one complete frame; the message is None for an id this codec does not
    know (the frame is still checked). Raises ImcError."""
    frame = bytes(frame)
    if len(frame) < HEADER_SIZE + FOOTER_SIZE:
        raise ImcError(f"frame of {len(frame)} bytes: shorter than a header and footer ({HEADER_SIZE + FOOTER_SIZE})")
    sync = struct.unpack_from("<H", frame)[0]
    if sync == SYNC:
        hs, be = HEADER, False
    elif sync == 0x54FE:
        hs, be = HEADER_BE, True
    else:
        raise ImcError(f"bad sync 0x{sync:04X} (expected 0xFE54)")
    _, mgid, size, ts, src, src_ent, dst, dst_ent = hs.unpack_from(frame)
    end = HEADER_SIZE + size
    if len(frame) != end + FOOTER_SIZE:
        raise ImcError(f"frame of {len(frame)} bytes: header says {size} payload bytes ({end + FOOTER_SIZE} in all)")
    if check_crc:
        want = struct.unpack_from(">H" if be else "<H", frame, end)[0]
        got = crc16(frame[:end])
        if want != got:
            raise ImcError(f"bad CRC 0x{want:04X} (computed 0x{got:04X}) on message id {mgid}")
    cls = MESSAGES.get(mgid)
    msg = None if cls is None else cls.unpack_payload(frame[HEADER_SIZE:end], big_endian=be)
    return Header(mgid, size, ts, src, src_ent, dst, dst_ent), msg


def iter_frames(data: bytes, *, strict: bool = False):
    """Yield (Header, message or None) for each frame in ``data`` (a log, or a UDP datagram holding one
    or more frames). Bytes that do not start a valid frame (bad sync, bad CRC) are skipped byte by byte
    to the next valid frame, and a truncated last frame ends the iteration, unless ``strict``: then
    ImcError."""
    data = bytes(data)
    i, n = 0, len(data)
    while i + HEADER_SIZE + FOOTER_SIZE <= n:
        sync = data[i] | (data[i + 1] << 8)
        if sync not in (SYNC, 0x54FE):
            if strict:
                raise ImcError(f"offset {i}: bad sync 0x{sync:04X}")
            i += 1
            continue
        hs = HEADER if sync == SYNC else HEADER_BE
        size = hs.unpack_from(data, i)[2]
        end = i + HEADER_SIZE + size + FOOTER_SIZE
        if end > n:
            if strict:
                raise ImcError(f"offset {i}: truncated frame ({n - i} of {end - i} bytes)")
            return
        try:
            yield decode(data[i:end])
            i = end
        except ImcError:
            if strict:
                raise
            i += 1
    if strict and i != n:
        tail = data[i:i + 2]
        what = "a truncated frame" if len(tail) == 2 and (tail[0] | (tail[1] << 8)) in (SYNC, 0x54FE) else \
            "not a frame"
        raise ImcError(f"offset {i}: {n - i} trailing bytes ({what})")


def read_lsf(path) -> bytes:
    """The bytes of an LSF log (``.gz`` decompressed). Raises OSError / ImcError."""
    with open(path, "rb") as f:
        raw = f.read()
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, ValueError) as exc:
            raise ImcError(f"not a readable gzip file: {exc}") from None
    return raw

