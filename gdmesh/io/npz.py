"""NPZ archives written as one forward stream: the partition's large output.

An .npz is a ZIP of .npy members, uncompressed. Written here in one pass with
no seeking (each member's CRC-32 is computed first, in a thread that runs one
member ahead), so a pipe takes the same bytes as a file. Every member has ZIP64
sizes and the archive a ZIP64 end record, whatever its size; the dates are
fixed, so the same arrays give the same bytes.

A file is written with O_DIRECT where the system allows it, from an aligned
buffer: at 10^6 discs the archive is 0.56 GB, and through the page cache every
page of it is a fresh page of memory (1.8 s on this machine, against 0.6 s
straight to the disk). Where O_DIRECT is refused the same bytes go the usual way.
"""

from __future__ import annotations

import errno
import os
import stat
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor

import numpy as np

_DOS_DATE, _DOS_TIME = (0 << 9) | (1 << 5) | 1, 0  # 1980-01-01 00:00
_VERSION = 45  # ZIP64
_FFFF, _FFFFFFFF = 0xFFFF, 0xFFFFFFFF
_SLICE = 1 << 22  # items of an index array converted to int32 at a time
_BLOCK = 1 << 23  # bytes of the aligned buffer
_ALIGN = 4096


class _Member:
    """One .npy member: its header, and its data as a sequence of buffers."""

    def __init__(self, name: str, value):
        value = np.asarray(value)
        value = value if value.flags.c_contiguous else value.copy()  # (ascontiguousarray makes 0-d 1-d)
        self.name = f"{name}.npy".encode()
        # integer arrays are stored as int32, as scipy.spatial's indices (the partition's
        # size limit, MAX_SITES, keeps every index below 2^31; checked all the same)
        self.index = value.dtype.kind == "i"
        if self.index:
            header = {"descr": np.lib.format.dtype_to_descr(np.dtype(np.int32)), "fortran_order": False,
                      "shape": value.shape}
        elif value.dtype.hasobject:
            raise ValueError(f"{name}: an array of Python objects is not stored")
        else:
            header = np.lib.format.header_data_from_array_1_0(value)
        self.value, self.label = value, name
        self.header = _npy_header(header)
        self.size = len(self.header) + (4 * value.size if self.index else value.nbytes)

    def pieces(self):
        yield self.header
        if self.index:
            flat = self.value.reshape(-1)
            for start in range(0, len(flat), _SLICE):
                part = flat[start:start + _SLICE]
                if not (-2**31 <= part.min() and part.max() < 2**31):  # (raised by its CRC, before it is written)
                    raise ValueError(f"{self.label}: an index does not fit in int32")
                yield part.astype(np.int32)
        else:
            yield memoryview(self.value.reshape(-1)).cast("B")

    def crc(self) -> int:
        c = 0
        for piece in self.pieces():
            c = zlib.crc32(piece, c)  # (releases the GIL)
        return c


def _npy_header(header: dict) -> bytes:
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue()


def write_npz_stream(sink, arrays: dict) -> None:
    """The archive of ``arrays`` (name -> array; integer arrays as int32), written forward
    to ``sink.write``."""
    members = [_Member(name, value) for name, value in arrays.items()]
    central, offset = [], 0
    with ThreadPoolExecutor(1) as pool:
        crcs = [pool.submit(m.crc) for m in members]  # one member ahead of the writing, at least
        for m, crc in zip(members, crcs):
            crc = crc.result()
            local = struct.pack("<IHHHHHIIIHH", 0x04034B50, _VERSION, 0, 0, _DOS_TIME, _DOS_DATE, crc,
                                _FFFFFFFF, _FFFFFFFF, len(m.name), 20)
            sink.write(local + m.name + struct.pack("<HHQQ", 1, 16, m.size, m.size))
            for piece in m.pieces():
                sink.write(piece)
            central.append(struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, _VERSION, _VERSION, 0, 0, _DOS_TIME,
                                       _DOS_DATE, crc, _FFFFFFFF, _FFFFFFFF, len(m.name), 28, 0, 0, 0, 0,
                                       _FFFFFFFF)
                           + m.name + struct.pack("<HHQQQ", 1, 24, m.size, m.size, offset))
            offset += 30 + len(m.name) + 20 + m.size
    directory = b"".join(central)
    n = len(members)
    end64 = struct.pack("<IQHHIIQQQQ", 0x06064B50, 44, _VERSION, _VERSION, 0, 0, n, n, len(directory), offset)
    locator = struct.pack("<IIQI", 0x07064B50, 0, offset + len(directory), 1)
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, min(n, _FFFF), min(n, _FFFF), min(len(directory), _FFFFFFFF),
                      _FFFFFFFF, 0)
    sink.write(directory + end64 + locator + end)


def write_npz(path: str, arrays: dict, direct: bool = True) -> None:
    """The archive of ``arrays`` into ``path``: a regular file with O_DIRECT if ``direct``
    and the file system allows it; anything else (a FIFO, /dev/null) as a plain stream."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0), 0o666)
    try:
        if direct and _direct(fd):
            sink = _AlignedSink(fd)
            write_npz_stream(sink, arrays)
            sink.close()
        else:
            with open(os.dup(fd), "wb") as f:
                write_npz_stream(f, arrays)
    finally:
        os.close(fd)


def _direct(fd: int) -> bool:
    """Turn O_DIRECT on for ``fd`` if it is a regular file and its file system allows it (not
    older tmpfs, some overlays). Not on a device (a block device would take it, and then refuse
    the cut back to the length) nor a FIFO: those are written as a plain stream."""
    if not (hasattr(os, "O_DIRECT") and stat.S_ISREG(os.fstat(fd).st_mode)):
        return False
    import fcntl

    try:
        fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) | os.O_DIRECT)
    except OSError:
        return False
    return True


class _AlignedSink:
    """Bytes gathered in an aligned buffer and written in whole blocks (O_DIRECT's rule);
    the last block is padded, and the file cut back to its length."""

    def __init__(self, fd):
        self.fd = fd
        raw = np.empty(_BLOCK + _ALIGN, np.uint8)
        skip = -raw.ctypes.data % _ALIGN
        self.buf = raw[skip:skip + _BLOCK]
        self.used = 0
        self.length = 0

    def write(self, data) -> None:
        data = memoryview(data).cast("B")
        while len(data):
            take = min(len(data), _BLOCK - self.used)
            self.buf[self.used:self.used + take] = np.frombuffer(data[:take], np.uint8)
            self.used += take
            self.length += take
            data = data[take:]
            if self.used == _BLOCK:
                self._flush(_BLOCK)

    def close(self) -> None:
        if self.used:
            padded = -(-self.used // _ALIGN) * _ALIGN
            self.buf[self.used:padded] = 0
            self._flush(padded)
        os.ftruncate(self.fd, self.length)

    def _flush(self, size) -> None:
        view = memoryview(self.buf[:size])
        while len(view):
            try:
                done = os.write(self.fd, view)
            except OSError as exc:
                # O_DIRECT refused on this file after all (EINVAL): on without it
                if exc.errno != errno.EINVAL:
                    raise
                import fcntl

                mode = fcntl.fcntl(self.fd, fcntl.F_GETFL)
                if not mode & os.O_DIRECT:
                    raise
                fcntl.fcntl(self.fd, fcntl.F_SETFL, mode & ~os.O_DIRECT)
                continue
            view = view[done:]
        self.used = 0
