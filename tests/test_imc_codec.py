"""The IMC codec against frames serialised by imcpy 1.1.2 (the pybind11 binding of DUNE's C++ IMC),
byte for byte: header, payload layout, CRC-16. The frames were made once with imcpy in a scratch
environment (it is not a dependency); the values set are in each comment."""

import gzip
import struct

import pytest

from asmpc.onboard import imc

COMMON = dict(timestamp=1700000000.25, src=0x1F, src_ent=3, dst=0x4001, dst_ent=255)
KNOWN = {
    # EstimatedState lat=0.7184 lon=-0.1519 height=12.5 x..alt = 1..17
    "es": "54fe5e01580000001040fc54d9411f00030140ffe9482eff21fde63f5396218e7571c3bf000048410000803f00000040"
          "00004040000080400000a0400000c0400000e04000000041000010410000204100003041000040410000504100006041"
          "000070410000804100008841b383",
    "heading": "54fe9001080000001040fc54d9411f00030140ff000000000000f43ff6b8",          # value 1.25
    "speed": "54fe9201090000001040fc54d9411f00030140ff000000000000f83f0053f9",          # 1.5, METERS_PS
    "z": "54fe9101050000001040fc54d9411f00030140ff0000f04001c8cc",                      # 7.5, DEPTH
    # DesiredPath path_ref=7 start (0.1, 0.2, 3, DEPTH) end (0.3, 0.4, 5, DEPTH) speed 1.5 m/s lradius 0 flags 2
    "path": "54fe9601380000001040fc54d9411f00030140ff070000009a9999999999b93f9a9999999999c93f00004040013333"
            "33333333d33f9a9999999999d93f0000a040010000c03f00000000000274cb",
    "loops": "54fefb01090000001040fc54d9411f00030140ff01c80000002a000000cb73",         # ENABLE, 0xC8, scope 42
}
# an EstimatedState as a vehicle sends it (src 0x0016 ent 0x1A to any, t 1589904000.5): lat 0.7188,
# lon -0.15195, x 12.5, y -3.25, z 2, theta 0.05, psi 0.5, u 1.2, v 0.1, w 0.01, q -0.002, r 0.02, depth 2, alt -1
VEHICLE = ("54fe5e015800000020a000b1d74116001affffff71ac8bdb6800e73f174850fc1873c3bf0000000000004841000050c0"
           "0000004000000000cdcc4c3d0000003f9a99993fcdcccc3d0ad7233c000000000000000000000000000000006f1203bb"
           "0ad7a33c00000040000080bf6fcb")

MSGS = {
    "es": imc.EstimatedState(0.7184, -0.1519, 12.5, *[float(v) for v in range(1, 18)]),
    "heading": imc.DesiredHeading(1.25),
    "speed": imc.DesiredSpeed(1.5, imc.SPEED_MPS),
    "z": imc.DesiredZ(7.5, imc.Z_DEPTH),
    "path": imc.DesiredPath(7, 0.1, 0.2, 3.0, 1, 0.3, 0.4, 5.0, 1, 1.5, 0, 0.0, 2),
    "loops": imc.ControlLoops(1, 0xC8, 42),
}


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_encode_matches_dune_imc_byte_for_byte(name):
    assert imc.encode(MSGS[name], **COMMON).hex() == KNOWN[name]


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_decode_known_frame(name):
    h, m = imc.decode(bytes.fromhex(KNOWN[name]))
    assert (h.mgid, h.timestamp, h.src, h.src_ent, h.dst, h.dst_ent) == (type(MSGS[name]).MGID, 1700000000.25,
                                                                        0x1F, 3, 0x4001, 255)
    assert m == MSGS[name]


def test_vehicle_frame_fields_and_units():
    h, m = imc.decode(bytes.fromhex(VEHICLE))
    assert (h.mgid, h.size, h.src, h.src_ent, h.dst, h.dst_ent) == (350, 88, 0x16, 0x1A, 0xFFFF, 0xFF)
    assert h.timestamp == 1589904000.5
    assert m.lat == 0.7188 and m.lon == -0.15195                   # fp64: exact
    for f, v in dict(x=12.5, y=-3.25, z=2.0, theta=0.05, psi=0.5, u=1.2, v=0.1, w=0.01, q=-0.002, r=0.02,
                     depth=2.0, alt=-1.0).items():
        assert getattr(m, f) == pytest.approx(v, rel=1e-7), f      # fp32


def test_crc16_ibm_check_value():
    assert imc.crc16(b"123456789") == 0xBB3D                      # CRC-16/ARC catalogue check value


def test_round_trip_and_sizes():
    sizes = {350: 88, 400: 8, 401: 5, 402: 9, 406: 56, 507: 9}
    for m in MSGS.values():
        f = imc.encode(m, timestamp=12.5, src=1, src_ent=2, dst=3, dst_ent=4)
        assert len(f) == 20 + sizes[m.MGID] + 2
        h, back = imc.decode(f)
        assert back == m and h.size == sizes[m.MGID]


@pytest.mark.parametrize("flip", [0, 2, 10, 25, -1])
def test_corruption_is_refused(flip):
    f = bytearray(bytes.fromhex(KNOWN["heading"]))
    f[flip] ^= 0x10
    with pytest.raises(imc.ImcError):
        imc.decode(bytes(f))


def test_big_endian_frame_decodes():
    h, m = imc.decode(bytes.fromhex(KNOWN["speed"]))
    head = imc.HEADER_BE.pack(imc.SYNC, h.mgid, h.size, h.timestamp, h.src, h.src_ent, h.dst, h.dst_ent)
    body = head + struct.pack(">dB", m.value, m.speed_units)
    frame = body + struct.pack(">H", imc.crc16(body))
    assert imc.decode(frame)[1] == m


def test_stream_skips_garbage_unknown_ids_and_stops_at_truncation():
    unknown = imc.HEADER.pack(imc.SYNC, 150, 0, 1.0, 1, 1, 2, 2)       # Heartbeat: empty payload, not known here
    unknown += struct.pack("<H", imc.crc16(unknown))
    data = b"\x00\x01junk" + bytes.fromhex(KNOWN["heading"]) + unknown + bytes.fromhex(KNOWN["z"]) \
        + bytes.fromhex(KNOWN["es"])[:-5]
    got = list(imc.iter_frames(data))
    assert [h.mgid for h, _ in got] == [400, 150, 401]
    assert got[1][1] is None
    with pytest.raises(imc.ImcError):
        list(imc.iter_frames(data, strict=True))


def test_read_lsf_plain_and_gzip(tmp_path):
    data = bytes.fromhex(KNOWN["es"]) + bytes.fromhex(KNOWN["z"])
    (tmp_path / "a.lsf").write_bytes(data)
    (tmp_path / "a.lsf.gz").write_bytes(gzip.compress(data))
    assert imc.read_lsf(tmp_path / "a.lsf") == data == imc.read_lsf(tmp_path / "a.lsf.gz")


def test_bad_values_raise_imc_error_only():
    with pytest.raises(imc.ImcError):
        imc.encode(imc.DesiredZ(1.0, 300))
    with pytest.raises(imc.ImcError):
        imc.encode(imc.DesiredHeading("north"))
    with pytest.raises(imc.ImcError):
        imc.decode(b"\x54\xfe")
