# mypy: disable-error-code="assignment"
"""Field extraction compiled from a message definition: CDR (ROS 2) and ROS 1 serialisation.

A message type (its field list from rosbags' parser of the definition carried in the log, or
from rosbags' type store) is flattened into a small program: one row per primitive, string,
fixed array or sequence, with loops for arrays and sequences of nested messages. One compiled
walk (`walk`) runs the program over every message of a batch and keeps only the mapped values
(a primitive at a field path, an element of an array by index, or the element whose parallel
``name`` entry matches, as in sensor_msgs/JointState), plus the header stamp.

The walk follows rosbags' deserialisers (``rosbags.serde.cdr``/``ros1``) rule for rule, so
that it fails exactly the messages they fail: CDR encapsulation ``00 00``/``00 01`` (big or
little endian per message), natural alignment of every primitive relative to the byte after
the 4-byte encapsulation header (none in ROS 1), string lengths that include the NUL in CDR and
must end in it, sequence counts checked against the bytes left before anything is read, and the
message's size checked at the end (CDR: at most 3 bytes of padding left; ROS 1: none). Strings
are compared as bytes, not decoded (rosbags also rejects a string that is not UTF-8; the walk
does not look inside strings it does not match). Comparisons in the compiled loops are
written out (``op == A or op == B``): no containers in nopython hot loops.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from trackan._numba import njit

__all__ = ["Program", "compile_program", "walk"]

OP_PRIM, OP_STR, OP_SEQP, OP_ARRP, OP_SEQS, OP_ARRS, OP_LOOPS, OP_LOOPA, OP_END = range(9)
#: rosbags base type → (kind code, size); byte is signed and char unsigned, as in rosbags
KINDS: Mapping[str, tuple[int, int]] = {
    "bool": (0, 1), "int8": (1, 1), "byte": (1, 1), "uint8": (2, 1), "char": (2, 1),
    "int16": (3, 2), "uint16": (4, 2), "int32": (5, 4), "uint32": (6, 4), "int64": (7, 8),
    "uint64": (8, 8), "float32": (9, 4), "float64": (10, 8)}
_INT_KINDS = {1, 2, 3, 4, 5, 6, 7, 8}
_MAX_ROWS = 20_000
_MAX_DEPTH = 32
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4  # rosbags.interfaces.Nodetype values

#: field list lookup: type name → [(field name, rosbags field description)] or None
Lookup = Callable[[str], Sequence[tuple[str, Any]] | None]


class Unsupported(Exception):  # noqa: N818 - internal signal, never escapes the module
    """The type holds something the compiled walk does not read (rosbags decodes it)."""


@dataclass
class Program:
    """A compiled message layout with its captures.

    ``slots``: leaf key → value slot; ``missing``: leaf key → the field text rosbags' access
    would miss (every message lacks it); ``header``: the slots of header.stamp.sec/nanosec.
    """

    prog: np.ndarray
    caps: np.ndarray
    matches: np.ndarray
    names: np.ndarray
    nregs: int
    ros1: bool
    slots: dict[str, int] = field(default_factory=dict)
    missing: dict[str, str] = field(default_factory=dict)
    header: tuple[int, int] | None = None
    nslots: int = 0


class _Emitter:
    def __init__(self, lookup: Lookup, ros1: bool) -> None:
        self.lookup = lookup
        self.ros1 = ros1
        self.rows: list[list[int]] = []
        self.paths: dict[tuple[str, ...], int] = {}  # top-level field path → row (no loops)

    def row(self, *vals: int) -> int:
        if len(self.rows) >= _MAX_ROWS:
            raise Unsupported("layout too large")
        r = [*vals, 0, 0, 0, 0, 0, 0][:6]
        self.rows.append(r)
        return len(self.rows) - 1

    def fields(self, typename: str) -> Sequence[tuple[str, Any]]:
        f = self.lookup(typename)
        if f is None:
            raise Unsupported(f"type {typename} unknown")
        return [x for x in f if not (self.ros1 and x[0] == "structure_needs_at_least_one_member")]

    def minsize(self, desc: Any, depth: int = 0) -> int:
        """Fewest bytes an element of ``desc`` occupies (for the loop bounds)."""
        if depth > _MAX_DEPTH:
            raise Unsupported("types nest too deep")
        node, arg = desc
        if node == _BASE:
            return 4 if arg[0] in ("string", "wstring") else int(KINDS[arg[0]][1]) \
                if arg[0] in KINDS else 0
        if node == _NAME:
            return sum(self.minsize(d, depth + 1) for _, d in self.fields(arg))
        if node == _ARRAY:
            return int(arg[1]) * self.minsize(arg[0], depth + 1)
        return 4

    def emit(self, desc: Any, path: tuple[str, ...] | None, depth: int) -> None:
        if depth > _MAX_DEPTH:
            raise Unsupported("types nest too deep")
        node, arg = desc
        if node == _BASE:
            name = arg[0]
            if name == "string":
                r = self.row(OP_STR)
            elif name in KINDS:
                kind, size = KINDS[name]
                r = self.row(OP_PRIM, kind, size, -1)
            else:
                raise Unsupported(f"base type {name}")
        elif node == _NAME:
            for fname, fdesc in self.fields(arg):
                self.emit(fdesc, (*path, fname) if path is not None else None, depth + 1)
            return
        elif node in (_ARRAY, _SEQUENCE):
            sub, n = arg
            seq = node == _SEQUENCE
            if sub[0] == _BASE and sub[1][0] == "string":
                r = self.row(OP_SEQS, 0, 0, 0, 0, 0) if seq else self.row(OP_ARRS, 0, 0, 0, 0, n)
            elif sub[0] == _BASE:
                if sub[1][0] not in KINDS:
                    raise Unsupported(f"base type {sub[1][0]}")
                kind, size = KINDS[sub[1][0]]
                r = (self.row(OP_SEQP, kind, size, 0, 0, 0) if seq
                     else self.row(OP_ARRP, kind, size, 0, 0, n))
            else:
                ms = self.minsize(sub, depth + 1)
                r = (self.row(OP_LOOPS, 0, 0, 0, ms, 0) if seq
                     else self.row(OP_LOOPA, 0, 0, 0, ms, n))
                self.emit(sub, None, depth + 1)
                end = self.row(OP_END, 0, 0, r)
                self.rows[r][3] = end
        else:
            raise Unsupported(f"node {node}")
        if path is not None:
            self.paths[path] = r


def compile_program(typename: str, lookup: Lookup, ros1: bool,
                    leaves: Mapping[str, Any], header: bool,
                    constants: Callable[[str], Sequence[str]] | None = None) -> Program:
    """Compile ``typename`` with captures for ``leaves`` (key → `SourcePath`) and, with
    ``header``, the header stamp. Raises `Unsupported` for a layout or a leaf the walk does
    not express the way rosbags' attribute access would (then rosbags decodes the topic)."""
    em = _Emitter(lookup, ros1)
    top = em.fields(typename)
    for fname, fdesc in top:
        em.emit(fdesc, (fname,), 1)
    rows = em.rows
    caps: list[tuple[int, list[int]]] = []  # (row, [slot, mode, arg])
    matches: dict[str, int] = {}
    slots: dict[str, int] = {}
    missing: dict[str, str] = {}
    for key, sp in leaves.items():
        fl = tuple(sp.fields)
        if fl not in em.paths:
            if any(fl[:k] in em.paths for k in range(1, len(fl))):
                raise Unsupported("attribute of a non-message field")
            if any(p[:len(fl)] == fl for p in em.paths):
                raise Unsupported("a message-valued leaf")
            if constants is not None and _names_constant(typename, fl, lookup, constants):
                raise Unsupported("a constant of the type")
            missing[key] = ".".join(fl)  # rosbags' attribute access raises on every message
            continue
        r = em.paths[tuple(sp.fields)]
        op = rows[r][0]
        slot = len(slots)
        if sp.index is None and sp.name is None:
            if op != OP_PRIM or rows[r][3] >= 0:
                raise Unsupported("leaf is not a numeric scalar")
            rows[r][3] = slot
        elif op in (OP_SEQP, OP_ARRP):
            if sp.name is not None:
                nr = em.paths.get(("name",))
                if nr is None or rows[nr][0] != OP_SEQS or nr > r:
                    raise Unsupported("name lookup the walk cannot do")
                reg = matches.setdefault(sp.name, len(matches))
                caps.append((r, [slot, 1, reg]))
            else:
                caps.append((r, [slot, 0, int(sp.index)]))
        else:
            raise Unsupported("index into a non-array field")
        slots[key] = slot
    hdr: tuple[int, int] | None = None
    nslots = len(slots)
    if header:
        sec, nsec = em.paths.get(("header", "stamp", "sec")), em.paths.get(
            ("header", "stamp", "nanosec"))
        if sec is not None and nsec is not None and rows[sec][0] == rows[nsec][0] == OP_PRIM \
                and rows[sec][1] in _INT_KINDS and rows[nsec][1] in _INT_KINDS:
            pair = []
            for r in (sec, nsec):  # a leaf may already read the stamp: share its slot
                if rows[r][3] < 0:
                    rows[r][3] = nslots
                    nslots += 1
                pair.append(rows[r][3])
            hdr = (pair[0], pair[1])
    # captures grouped by row
    cap_rows: list[list[int]] = []
    by_row: dict[int, list[list[int]]] = {}
    for r, c in caps:
        by_row.setdefault(r, []).append(c)
    for r, cs in sorted(by_row.items()):
        rows[r][3], rows[r][4] = len(cap_rows), len(cap_rows) + len(cs)
        cap_rows += cs
    name_bytes = b""
    match_rows: list[list[int]] = []
    if matches:
        nr = em.paths[("name",)]
        rows[nr][3] = 0
        rows[nr][4] = len(matches)
        for nm, reg in matches.items():
            raw = nm.encode()
            match_rows.append([reg, len(name_bytes), len(raw)])
            name_bytes += raw
    return Program(
        prog=np.asarray(rows, dtype=np.int64).reshape(-1, 6),
        caps=np.asarray(cap_rows, dtype=np.int64).reshape(-1, 3),
        matches=np.asarray(match_rows, dtype=np.int64).reshape(-1, 3),
        names=np.frombuffer(name_bytes or b"\x00", dtype=np.uint8).copy(),
        nregs=len(matches), ros1=ros1, slots=slots, missing=missing, header=hdr,
        nslots=nslots)


def _names_constant(typename: str, fl: tuple[str, ...], lookup: Lookup,
                    constants: Callable[[str], Sequence[str]]) -> bool:
    """Whether ``fl`` ends at a constant of a (nested) message type."""
    typ = typename
    for f in fl[:-1]:
        fields = dict(lookup(typ) or ())
        desc = fields.get(f)
        if desc is None or desc[0] != _NAME:
            return False
        typ = desc[1]
    return fl[-1] in constants(typ)


# -- the compiled walk -------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _u32(buf, pos, le):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    if le:
        return (np.int64(buf[pos]) | (np.int64(buf[pos + 1]) << 8)
                | (np.int64(buf[pos + 2]) << 16) | (np.int64(buf[pos + 3]) << 24))
    return (np.int64(buf[pos + 3]) | (np.int64(buf[pos + 2]) << 8)
            | (np.int64(buf[pos + 1]) << 16) | (np.int64(buf[pos]) << 24))


@njit(cache=True, inline="always")
def _val(buf, pos, kind, size, le, sc, i8, f4, f8):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    if kind == 10 and le:  # float64, little endian: assembled by shifts, no byte copies
        b = np.int64(0)
        for k in range(7, -1, -1):
            b = (b << 8) | np.int64(buf[pos + k])
        i8[0] = b
        return f8[0]
    if kind == 0:
        return 1.0 if buf[pos] != 0 else 0.0
    if kind <= 8:  # integers (odd kinds signed), assembled by shifts, then sign-extended
        w = np.uint64(0)
        for k in range(size):
            w = (w << np.uint64(8)) | np.uint64(buf[pos + size - 1 - k] if le else buf[pos + k])
        if kind == 8:
            return np.float64(w)
        if kind % 2 == 1 and size < 8 and (w >> np.uint64(8 * size - 1)) != np.uint64(0):
            return np.float64(np.int64(w) - (np.int64(1) << np.int64(8 * size)))
        return np.float64(np.int64(w))
    for k in range(size):
        sc[k] = buf[pos + k] if le else buf[pos + size - 1 - k]
    if kind == 9:
        return np.float64(f4[0])
    return f8[0]


@njit(cache=True, inline="always")
def _align(pos, origin, size, ros1):  # type: ignore[no-untyped-def]  # pragma: no cover
    if ros1 or size <= 1:
        return pos
    return origin + ((pos - origin + size - 1) & -size)


@njit(cache=True, inline="always")
def _count(buf, pos, end, origin, le, ros1, each):  # type: ignore[no-untyped-def]  # pragma: no cover
    """A sequence's length at ``pos`` (4-aligned in CDR): (the position after it, the count);
    the count is -1 when the length, or the ``each`` bytes at least that every element it
    promises takes, runs past ``end``."""
    pos = _align(pos, origin, 4, ros1)
    if pos + 4 > end:
        return pos, -1
    count = _u32(buf, pos, le)
    if pos + 4 + count * each > end:
        return pos + 4, -1
    return pos + 4, count


@njit(cache=True)
def walk(buf, starts, lens, prog, caps, matches, names, nslots, nregs, ros1):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """Run a program over messages ``buf[starts[i]:starts[i] + lens[i]]``.

    Returns (ok, vals, status): ``ok[i]`` the message decodes as rosbags would decode it;
    ``vals[i, slot]`` the captured values; ``status[i, slot]`` 1 = a value, 0 = none (a name
    that is not there), 2 = the index or name points past the array (rosbags' access raises).
    """
    m = starts.shape[0]
    ok = np.zeros(m, dtype=np.bool_)
    vals = np.zeros((m, max(nslots, 1)), dtype=np.float64)
    status = np.zeros((m, max(nslots, 1)), dtype=np.int8)
    _walk_block(buf, starts, lens, prog, caps, matches, names, nregs, ros1, 0, m, ok, vals,
                status)
    return ok, vals, status


@njit(cache=True, inline="always")
def _walk_block(buf, starts, lens, prog, caps, matches, names, nregs, ros1, lo, hi, ok, vals,  # type: ignore[no-untyped-def]
                status):  # pragma: no cover - compiled
    """`walk` over messages ``lo``..``hi`` (its own scratch, registers and loop stack)."""
    nprog = prog.shape[0]
    sc = np.zeros(8, dtype=np.uint8)
    i8, f4, f8 = sc.view(np.int64), sc.view(np.float32), sc.view(np.float64)
    regs = np.full(max(nregs, 1), -1, dtype=np.int64)
    stk_pc = np.zeros(_MAX_DEPTH + 2, dtype=np.int64)
    stk_n = np.zeros(_MAX_DEPTH + 2, dtype=np.int64)
    smin = 4 if ros1 else 5
    for i in range(lo, hi):
        s = starts[i]
        end = s + lens[i]
        le = True
        origin = s
        if not ros1:
            if lens[i] < 4 or buf[s] != 0 or buf[s + 1] > 1:
                continue
            le = buf[s + 1] == 1
            origin = s + 4
        pos = origin
        regs[:] = -1
        depth = 0
        pc = 0
        good = True
        while pc < nprog:
            op = prog[pc, 0]
            if op == OP_PRIM:
                size = prog[pc, 2]
                pos = _align(pos, origin, size, ros1)
                if pos + size > end:
                    good = False
                    break
                slot = prog[pc, 3]
                if slot >= 0:
                    vals[i, slot] = _val(buf, pos, prog[pc, 1], size, le, sc, i8, f4, f8)
                    status[i, slot] = 1
                pos += size
            elif op == OP_STR or op == OP_ARRS or op == OP_SEQS:  # noqa: PLR1714, SIM109
                if op == OP_STR:
                    count = 1
                elif op == OP_ARRS:
                    count = prog[pc, 5]
                else:
                    pos, count = _count(buf, pos, end, origin, le, ros1, smin)
                    if count < 0:
                        good = False
                        break
                for k in range(count):
                    pos = _align(pos, origin, 4, ros1)
                    if pos + 4 > end:
                        good = False
                        break
                    ln = _u32(buf, pos, le)
                    stop = pos + 4 + ln
                    if stop > end or (not ros1 and (ln < 1 or buf[stop - 1] != 0)):
                        good = False
                        break
                    if op == OP_SEQS:
                        body = ln if ros1 else ln - 1
                        for j in range(prog[pc, 3], prog[pc, 4]):
                            reg = matches[j, 0]
                            if regs[reg] >= 0 or matches[j, 2] != body:
                                continue
                            same = True
                            off = matches[j, 1]
                            for b in range(body):
                                if buf[pos + 4 + b] != names[off + b]:
                                    same = False
                                    break
                            if same:
                                regs[reg] = k
                    pos = stop
                if not good:
                    break
            elif op == OP_SEQP or op == OP_ARRP:  # noqa: PLR1714, SIM109
                size = prog[pc, 2]
                if op == OP_SEQP:
                    pos, count = _count(buf, pos, end, origin, le, ros1, size)
                    if count < 0:
                        good = False
                        break
                    if count:
                        pos = _align(pos, origin, size, ros1)
                else:
                    count = prog[pc, 5]
                    pos = _align(pos, origin, size, ros1)
                if pos + count * size > end:
                    good = False
                    break
                for j in range(prog[pc, 3], prog[pc, 4]):
                    slot = caps[j, 0]
                    if caps[j, 1] == 0:
                        idx = caps[j, 2]
                        if idx < 0:
                            idx += count
                    else:
                        idx = regs[caps[j, 2]]
                        if idx < 0:
                            continue  # the name is not there: no value, no error
                    if 0 <= idx < count:
                        vals[i, slot] = _val(buf, pos + idx * size, prog[pc, 1], size, le,
                                             sc, i8, f4, f8)
                        status[i, slot] = 1
                    else:
                        status[i, slot] = 2
                pos += count * size
            elif op == OP_LOOPS or op == OP_LOOPA:  # noqa: PLR1714, SIM109
                if op == OP_LOOPS:
                    each = max(prog[pc, 4], 0 if ros1 else 1)
                    pos, count = _count(buf, pos, end, origin, le, ros1, each)
                    if count < 0:
                        good = False
                        break
                else:
                    count = prog[pc, 5]
                if count == 0 or prog[pc, 4] == 0 or depth >= _MAX_DEPTH:
                    if count and depth >= _MAX_DEPTH:
                        good = False
                        break
                    pc = prog[pc, 3] + 1  # nothing to read: past the loop's END
                    continue
                stk_pc[depth] = pc
                stk_n[depth] = count
                depth += 1
            elif op == OP_END:
                stk_n[depth - 1] -= 1
                if stk_n[depth - 1] > 0:
                    pc = stk_pc[depth - 1] + 1
                    continue
                depth -= 1
            pc += 1
        if good and (pos != end if ros1 else pos + 3 < end):
            good = False
        if good:
            ok[i] = True
        else:
            status[i, :] = 0
