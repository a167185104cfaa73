"""The sensor-bridge packet: one UDP datagram per sensor sample (or navigation solution).

Layout (network byte order, 30 bytes plus 8 per value)::

    offset  size  field
    0       2     magic          b"SB" (sains bridge)
    2       1     version        VERSION (1)
    3       1     type_id        1 IMU, 2 star camera, 3 altimeter, 4 odometer, 16 navigation (EKF output)
    4       4     seq            uint32, per stream, 0 for the first packet, +1 per packet
    8       8     time_tag_s     float64, simulation time of the sample (seconds from the run's start)
    16      8     send_time_ns   uint64, the sender's CLOCK_REALTIME at sending (ns), for latency
    24      2     n_values       uint16
    26      8n    values         float64 each: the stream's variables in their fixed order
    26+8n   4     crc32          CRC-32 (IEEE 802.3, zlib.crc32) of bytes 0 .. 25+8n

The variables of a sensor stream are the outputs its replay block offers the filter, in port order
(:func:`sains.blocks.replay.replayed_outputs`), Integer and Boolean ones as exact float64 integers: the
columns of ``sensor_log.csv`` for that component.  A navigation packet holds
:data:`NAV_VARIABLES`.

Modelled on the data PDUs of the Modelica Association's Distributed Co-Simulation Protocol (DCP 1.0,
``DAT_input_output`` over UDP: a type id, a sequence number per data stream, then the values of a
configured, ordered list of variables).  Where it differs, and why:

* a magic and a version in every packet, instead of DCP's configuration phase (register, configure,
  run): a bench rig starts streaming and the filter checks every packet on its own;
* a 32-bit sequence number (DCP: 16 bits), so that a 1 kHz stream does not wrap for 49 days;
* a time tag (DCP data PDUs carry none: the time follows from the configured steps), since the rig's
  samples are not tied to the filter's steps, and a send time for latency (meaningful when both ends
  share a clock: loopback, or PTP-synchronised hosts);
* every value float64 big-endian (DCP: the configured type of each variable, little-endian);
* a CRC-32, since an IPv4 UDP checksum is optional and gateways of test benches may drop it.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np

__all__ = ["VERSION", "MAGIC", "TYPE_IDS", "HEADER", "Packet", "PacketError", "PacketVersionError", "encode",
           "decode", "NAV_VARIABLES", "MAX_VALUES"]

MAGIC = b"SB"
VERSION = 1
HEADER = struct.Struct("!2sBBIdQH")
_CRC = struct.Struct("!I")
MAX_VALUES = 4096  #: keeps a packet under the 65 507-byte UDP payload limit
#: stream -> type_id
TYPE_IDS = {"imu": 1, "star_sensor": 2, "altimeter": 3, "odometer": 4, "nav": 16}
#: the EKF outputs of a navigation packet, in order
NAV_VARIABLES = ("lat_rad", "lon_rad", "h_m", "v_l_mps[1]", "v_l_mps[2]", "v_l_mps[3]", "q_lc[1]", "q_lc[2]",
                 "q_lc[3]", "q_lc[4]", "sigma_north_m", "sigma_east_m", "sigma_up_m", "t_nav_s")


class PacketError(ValueError):
    """A datagram that is not a well-formed packet (counted as malformed by a receiver)."""


class PacketVersionError(PacketError):
    """A well-formed packet of another format version (a configuration error of the rig)."""


@dataclass(frozen=True)
class Packet:
    type_id: int
    seq: int
    time_tag_s: float
    send_time_ns: int
    values: np.ndarray


def encode(type_id: int, seq: int, time_tag_s: float, values, send_time_ns: int) -> bytes:
    vals = np.ascontiguousarray(values, dtype=">f8").ravel()
    if vals.size > MAX_VALUES:
        raise ValueError(f"{vals.size} values: at most {MAX_VALUES} fit in a packet")
    body = HEADER.pack(MAGIC, VERSION, type_id, seq & 0xFFFFFFFF, float(time_tag_s), int(send_time_ns),
                       vals.size) + vals.tobytes()
    return body + _CRC.pack(zlib.crc32(body))


def decode(data: bytes) -> Packet:
    """The packet in ``data``; PacketVersionError for another version, PacketError if malformed."""
    if len(data) < HEADER.size + _CRC.size:
        raise PacketError(f"{len(data)} bytes: shorter than a packet header")
    magic, version, type_id, seq, t, sent, n = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise PacketError(f"magic {magic!r} is not {MAGIC!r}")
    if len(data) != HEADER.size + 8 * n + _CRC.size:
        raise PacketError(f"{len(data)} bytes for {n} values (expected {HEADER.size + 8 * n + _CRC.size})")
    (crc,) = _CRC.unpack_from(data, len(data) - _CRC.size)
    if crc != zlib.crc32(data[:-_CRC.size]):
        raise PacketError("CRC-32 mismatch")
    if version != VERSION:  # checked after the CRC: a damaged byte is malformed, not another version
        raise PacketVersionError(f"packet version {version}; this bridge speaks version {VERSION}")
    vals = np.frombuffer(data, dtype=">f8", count=n, offset=HEADER.size).astype(np.float64)
    return Packet(type_id, seq, t, sent, vals)
