"""A streaming MAT v5 walker: the skeletons of a Watch-n-Patch ``body.mat``, and one real
numeric matrix (a depth frame) as SciPy would give it.

``scipy.io.loadmat`` builds a Python object for every one of the ~900 nested
arrays per frame (6 body slots x 25 joint structs x 6 fields) and manages a few
hundred frames a second. This walker reads the element tags, skips whatever is
not needed by its byte count (untracked slots, and ``color``, ``depth``,
``rotation``, ``pcloud``) and decodes only ``isBodyTracked``, ``trackingState``
and ``camera``. It understands exactly the MAT v5 subset that layout needs;
anything else raises :class:`MatLayoutError` and the caller falls back to SciPy.

:func:`read_numeric` reads a plain numeric matrix without ``loadmat``'s per-file set-up (a
third less time for a demo depth frame), the same array; the same fallback otherwise.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

import numpy as np

_MI_MATRIX, _MI_COMPRESSED = 14, 15
_MX_CELL, _MX_STRUCT = 1, 2
_MX_NUMERIC = set(range(6, 16))
_NUMERIC = {
    1: "i1",
    2: "u1",
    3: "i2",
    4: "u2",
    5: "i4",
    6: "u4",
    7: "f4",
    9: "f8",
    12: "i8",
    13: "u8",
}
_STRUCT_CODE = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 9: "d", 12: "q", 13: "Q"}


class MatLayoutError(ValueError):
    """The file is not the MAT v5 body layout this walker understands."""


@dataclass
class BodyArrays:
    """Per frame and slot: tracked flag, joint tracking states and camera-space joints."""

    tracked: np.ndarray  # (F, S) bool
    states: np.ndarray  # (F, S, J) int8, 0 where the slot is not tracked
    camera: np.ndarray  # (F, S, J, 3) float64, NaN where the slot is not tracked


class _Reader:
    def __init__(self, data: bytes, endian: str) -> None:
        self.data = data
        self.e = endian
        self.u32 = struct.Struct(endian + "I").unpack_from
        self.tag2 = struct.Struct(endian + "II").unpack_from
        self.scalars = {t: struct.Struct(endian + c).unpack_from for t, c in _STRUCT_CODE.items()}
        self.names: dict[tuple[bytes, int], list[str]] = {}

    def tag(self, pos: int) -> tuple[int, int, int, int]:
        """(type, nbytes, data start, next element) of the element at ``pos``."""
        mtype, nbytes = self.tag2(self.data, pos)
        if mtype >> 16:  # small data element: 2 bytes size, 2 bytes type, 4 bytes data
            return mtype & 0xFFFF, mtype >> 16, pos + 4, pos + 8
        return mtype, nbytes, pos + 8, pos + 8 + ((nbytes + 7) & ~7)

    def numbers(self, pos: int) -> np.ndarray:
        mtype, nbytes, start, _ = self.tag(pos)
        code = _NUMERIC.get(mtype)
        if code is None:
            raise MatLayoutError(f"numeric data of MAT type {mtype} at byte {pos}")
        dtype = np.dtype(self.e + code)
        return np.frombuffer(self.data, dtype, nbytes // dtype.itemsize, start)

    def first_number(self, pos: int) -> float:
        mtype, nbytes, start, _ = self.tag(pos)
        unpack = self.scalars.get(mtype)
        if unpack is None or nbytes == 0:
            raise MatLayoutError(f"numeric data of MAT type {mtype} at byte {pos}")
        return unpack(self.data, start)[0]

    def flags(self, pos: int) -> int:
        """The array-flags word (class in the low byte) of the miMATRIX at ``pos``."""
        _, _, fstart, _ = self.tag(self.tag(pos)[2])
        return self.u32(self.data, fstart)[0]

    def matrix(self, pos: int) -> tuple[int, tuple[int, ...], bytes, int, int]:
        """(class, dims, name, position after the name, end) of the miMATRIX at ``pos``."""
        mtype, nbytes, start, end = self.tag(pos)
        if mtype != _MI_MATRIX:
            raise MatLayoutError(f"expected an array at byte {pos}, found MAT type {mtype}")
        if nbytes == 0:  # MATLAB writes [] inside cells and structs as an empty element
            return 0, (0, 0), b"", start, end
        _, _, fstart, pos = self.tag(start)
        flags = self.u32(self.data, fstart)[0]
        _, n, dstart, pos = self.tag(pos)
        dims = struct.unpack_from(f"{self.e}{n // 4}i", self.data, dstart)
        _, n, nstart, pos = self.tag(pos)
        return flags & 0xFF, dims, self.data[nstart : nstart + n], pos, end

    def struct_fields(self, pos: int, dims: tuple[int, ...]) -> dict[str, int]:
        """Field name -> position of its value, for a 1x1 struct whose fields start at ``pos``."""
        if math.prod(dims) != 1:
            raise MatLayoutError(f"expected a 1x1 struct, got {dims}")
        length = int(self.first_number(pos))
        pos = self.tag(pos)[3]
        _, n, nstart, pos = self.tag(pos)
        key = (self.data[nstart : nstart + n], length)
        names = self.names.get(key)
        if names is None:  # every joint struct has the same names: decode them once
            raw = key[0]
            names = self.names[key] = [
                raw[i : i + length].split(b"\0", 1)[0].decode("ascii", "replace")
                for i in range(0, n, max(length, 1))
            ]
        fields = {}
        tag = self.tag
        for name in names:
            fields[name] = pos
            pos = tag(pos)[3]
        return fields

    def unwrap(self, pos: int) -> tuple[int, tuple[int, ...], int]:
        """(class, dims, content position) of the array at ``pos``, through 1x1 cell wrappers."""
        return self.unwrap_end(pos)[:3]

    def unwrap_end(self, pos: int) -> tuple[int, tuple[int, ...], int, int]:
        while True:
            cls, dims, _, content, end = self.matrix(pos)
            if cls == _MX_CELL and math.prod(dims) == 1:
                pos = content
                continue
            return cls, dims, content, end

    def payloads(self, pos: int) -> list[tuple[int, int, int]] | None:
        """(start, end, MAT type) of the numeric data of the array at ``pos``; None if not numeric."""
        cls, _, content, end = self.unwrap_end(pos)
        if cls == 0:
            return []
        if cls not in _MX_NUMERIC:
            return None
        out = []
        while content < end:  # the real part, then the imaginary part of a complex array
            mtype, _, start, content = self.tag(content)
            out.append((start, content, mtype))
        return out

    def scalar(self, pos: int) -> float:
        cls, dims, content = self.unwrap(pos)
        if cls not in _MX_NUMERIC or math.prod(dims) < 1:
            raise MatLayoutError(f"expected a number at byte {pos}")
        return self.first_number(content)

    def vector(self, pos: int, n: int) -> np.ndarray:
        cls, dims, content = self.unwrap(pos)
        if cls not in _MX_NUMERIC or math.prod(dims) != n:
            raise MatLayoutError(f"expected {n} numbers at byte {pos}, got dims {dims}")
        return self.numbers(content)


@dataclass
class _JointTemplate:
    """Byte layout of one joint struct; joints with the same layout are decoded in one go."""

    size: int
    structure: np.ndarray  # (size,) uint8: 0xFF on tags and headers, 0 on numeric payloads
    reference: np.ndarray  # (size,) uint8: the template's bytes with payloads zeroed
    state: tuple[int, np.dtype]
    camera: tuple[int, np.dtype]


def _template(r: _Reader, pos: int) -> _JointTemplate | None:
    _, _, _, end = r.tag(pos)
    cls, dims, content = r.unwrap(pos)
    if cls != _MX_STRUCT:
        return None
    fields = r.struct_fields(content, dims)
    if "trackingState" not in fields or "camera" not in fields:
        return None
    structure = np.full(end - pos, 0xFF, dtype=np.uint8)
    found = {}
    for name, fpos in fields.items():
        ranges = r.payloads(fpos)
        if ranges is None:
            return None
        for start, stop, _ in ranges:
            structure[start - pos : stop - pos] = 0
        if name in ("trackingState", "camera") and ranges:
            start, _, mtype = ranges[0]
            if mtype not in _NUMERIC:
                return None
            found[name] = (start - pos, np.dtype(r.e + _NUMERIC[mtype]))
    if (
        len(found) != 2
        or r.tag(r.unwrap(fields["camera"])[2])[1] != 3 * found["camera"][1].itemsize
    ):
        return None
    reference = np.frombuffer(r.data, np.uint8, end - pos, pos) & structure
    return _JointTemplate(end - pos, structure, reference, found["trackingState"], found["camera"])


def _decode_joints(r: _Reader, t: _JointTemplate, pos: int, n: int):
    """(states, camera) of ``n`` consecutive joints laid out like ``t``, or None."""
    if pos + n * t.size > len(r.data):
        return None
    block = np.frombuffer(r.data, np.uint8, n * t.size, pos).reshape(n, t.size)
    if ((block & t.structure) != t.reference).any():
        return None
    (so, sdt), (co, cdt) = t.state, t.camera
    states = block[:, so : so + sdt.itemsize].copy().view(sdt)[:, 0]
    camera = block[:, co : co + 3 * cdt.itemsize].copy().view(cdt)
    return states, camera


def _top_level(data: bytes):
    """(reader, position) of each top-level element, compressed ones decompressed."""
    if len(data) < 128 or data[124:126] not in (b"\x00\x01", b"\x01\x00"):
        raise MatLayoutError("not a MAT v5 file")
    endian = {b"IM": "<", b"MI": ">"}.get(data[126:128])
    if endian is None:
        raise MatLayoutError("bad endian indicator")
    top = _Reader(data, endian)
    pos = 128
    while pos + 8 <= len(data):
        mtype, nbytes, start, _ = top.tag(pos)
        nxt = start + nbytes  # top-level elements are not padded
        reader, at = top, pos
        if mtype == _MI_COMPRESSED:
            try:
                reader, at = _Reader(zlib.decompress(data[start:nxt]), endian), 0
            except zlib.error as e:
                raise MatLayoutError(f"bad compressed element: {e}") from e
        yield reader, at
        pos = nxt


def _variable(data: bytes, name: bytes) -> tuple[_Reader, int] | None:
    for reader, at in _top_level(data):
        if reader.tag(at)[0] == _MI_MATRIX and reader.matrix(at)[2] == name:
            return reader, at
    return None


_COMPLEX, _LOGICAL = 0x0800, 0x0200  # array-flag bits (SciPy gives complex / bool arrays)


def read_numeric(data: bytes, name: str) -> np.ndarray | None:
    """Variable ``name`` of a little-endian MAT v5 file's bytes when it is a real, non-empty
    numeric matrix: ``scipy.io.loadmat``'s array (the stored dtype, column-major, writeable;
    the last of equal names). None if the file has no such variable; MatLayoutError for any
    other file or variable (complex, logical, empty, sparse, char, cell, struct)."""
    found = None
    try:
        for reader, at in _top_level(data):
            if reader.e != "<" or reader.tag(at)[0] != _MI_MATRIX:
                raise MatLayoutError("not a little-endian file of arrays")
            cls, dims, var_name, content, end = reader.matrix(at)
            if var_name != name.encode("latin-1"):
                continue
            flags = reader.flags(at)
            if cls not in _MX_NUMERIC or flags & (_COMPLEX | _LOGICAL):
                raise MatLayoutError(f"{name} is not a real numeric matrix (flags {flags:#x})")
            values = reader.numbers(content)
            count = math.prod(dims)
            if reader.tag(content)[3] != end or len(values) != count or count == 0:
                raise MatLayoutError(f"{name}: unexpected values for dims {dims}")
            found = values.reshape(dims, order="F").copy(order="F")
    except MatLayoutError:
        raise
    except (struct.error, IndexError, ValueError) as e:
        raise MatLayoutError(f"unexpected MAT layout ({type(e).__name__}: {e})") from e
    return found


def read_body(data: bytes, n_joints: int = 25) -> BodyArrays | None:
    """The skeletons of a ``body.mat`` file's bytes; None if it has no ``body`` variable."""
    try:
        found = _variable(data, b"body")
        if found is None:
            return None
        r, pos = found
        cls, dims, _, pos, _ = r.matrix(pos)
        if cls != _MX_CELL or len(dims) != 2:
            raise MatLayoutError(f"body is not a 2-D cell array (class {cls}, dims {dims})")
        n_frames, n_slots = dims
        tracked = np.zeros((n_frames, n_slots), dtype=bool)
        states = np.zeros((n_frames, n_slots, n_joints), dtype=np.int8)
        camera = np.full((n_frames, n_slots, n_joints, 3), np.nan)
        template = None
        for index in range(n_frames * n_slots):
            f, s = index % n_frames, index // n_frames  # cells are stored column-major
            element = pos
            pos = r.tag(pos)[3]
            scls, sdims, content = r.unwrap(element)
            if scls == 0:
                continue  # an empty slot counts as untracked
            if scls != _MX_STRUCT:
                raise MatLayoutError(f"body slot ({f + 1}, {s + 1}) is not a struct")
            fields = r.struct_fields(content, sdims)
            if "isBodyTracked" not in fields or "joints" not in fields:
                raise MatLayoutError(f"body slot ({f + 1}, {s + 1}) lacks isBodyTracked/joints")
            if not r.scalar(fields["isBodyTracked"]):
                continue
            tracked[f, s] = True
            jcls, jdims, jpos = r.unwrap(fields["joints"])
            if jcls != _MX_CELL or math.prod(jdims) != n_joints:
                raise MatLayoutError(f"joints of ({f + 1}, {s + 1}) is not a {n_joints}-cell")
            decoded = _decode_joints(r, template, jpos, n_joints) if template else None
            if decoded is None:
                template = _template(r, jpos)
                decoded = _decode_joints(r, template, jpos, n_joints) if template else None
            if decoded is not None:
                states[f, s], camera[f, s] = decoded
                continue
            for k in range(n_joints):  # joints laid out differently: one at a time
                element = jpos
                jpos = r.tag(jpos)[3]
                kcls, kdims, kcontent = r.unwrap(element)
                if kcls != _MX_STRUCT:
                    raise MatLayoutError(f"joint {k + 1} of ({f + 1}, {s + 1}) is not a struct")
                jf = r.struct_fields(kcontent, kdims)
                states[f, s, k] = int(r.scalar(jf["trackingState"]))
                camera[f, s, k] = r.vector(jf["camera"], 3)
        return BodyArrays(tracked, states, camera)
    except MatLayoutError:
        raise
    except (struct.error, KeyError, IndexError, ValueError, zlib.error) as e:
        raise MatLayoutError(f"unexpected MAT layout ({type(e).__name__}: {e})") from e
