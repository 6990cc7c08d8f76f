"""The decoding side of the bulk ROS readers: batches of raw messages into values.

The readers (`trackan.io._mcap`, `_bag`, `_ros2`, picked by `trackan.io._rosread.read_ros`)
walk their containers and hand over, per channel (`trackan.io._rostypes.Channel`), batches of
raw messages (one buffer, start offsets, lengths, log times). `RosSink` decodes every batch at
once: through a program compiled from the channel's message definition (`trackan.io._cdr`)
where the mapped fields allow it, otherwise message by message through rosbags (CDR, ROS 1)
or `json.loads` (JSON channels) as before, per channel, so one unusual type never slows the
others down. Channels that cannot be decoded at all (an unknown encoding, a definition
rosbags' parser refuses, such as service events) are skipped with one warning each; their
messages are counted as seen and failed.
"""

from __future__ import annotations

import json
from collections.abc import Hashable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from trackan.io._extract import FieldMissingError, make_getter
from trackan.io._limits import clean_text, cut_error
from trackan.io._rostypes import Channel
from trackan.io.mapping import SourcePath
from trackan.io.ros import _register  # the one way a log's definition is parsed

__all__ = ["RosSink", "TopicData"]


@dataclass
class TopicData:
    """What was read of one topic (lists of per-batch arrays until `finish`)."""

    log_ns: list[np.ndarray] = field(default_factory=list)
    ok: list[np.ndarray] = field(default_factory=list)
    hdr_ns: list[np.ndarray] = field(default_factory=list)
    vals: dict[str, list[np.ndarray]] = field(default_factory=dict)
    status: dict[str, list[np.ndarray]] = field(default_factory=dict)


def _cat(parts: list[np.ndarray]) -> np.ndarray:
    """The parts as one array (no copy for one part)."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


class _Fallback:
    """rosbags (or json) message by message, with the accessors of `trackan.io._extract`."""

    def __init__(self, decode: Any, leaves: Mapping[str, SourcePath], header: bool) -> None:
        self.decode = decode
        self.getters = {k: make_getter(sp) for k, sp in leaves.items()}
        self.header = header
        self.missing: dict[str, str] = {}

    def run(self, buf: np.ndarray, starts: np.ndarray, lens: np.ndarray
            ) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray]:
        m = starts.size
        ok = np.zeros(m, dtype=np.bool_)
        hdr = np.full(m, -1, dtype=np.int64)
        vals = {k: np.zeros(m) for k in self.getters}
        status = {k: np.zeros(m, dtype=np.int8) for k in self.getters}
        mv = buf.data
        for i in range(m):
            s = int(starts[i])
            try:
                msg = self.decode(mv[s:s + int(lens[i])])
            except Exception:  # noqa: S112 - a bad message: counted as failed (ok False)
                continue
            ok[i] = True
            if self.header:
                h = getattr(msg, "header", None)
                st = getattr(h, "stamp", None) if h is not None else None
                if st is not None:
                    hdr[i] = int(st.sec) * 10**9 + int(st.nanosec)
            for k, get in self.getters.items():
                try:
                    v = get(msg)
                except FieldMissingError as err:
                    self.missing.setdefault(k, str(err))
                    status[k][i] = 2
                    continue
                except (TypeError, ValueError):
                    continue
                if v is not None:
                    vals[k][i] = v
                    status[k][i] = 1
        return ok, vals, status, hdr


class RosSink:
    """Decodes batches of the wanted topics and keeps the mapped values.

    ``leaves``: leaf key (``sig@level``) → `SourcePath`; ``use_header``: take the header stamp
    as the time when it is positive.
    """

    def __init__(self, leaves: Mapping[str, SourcePath], use_header: bool) -> None:
        self.leaves = dict(leaves)
        self.topics = {sp.source for sp in leaves.values()}
        self.use_header = use_header
        self.by_topic: dict[str, dict[str, SourcePath]] = {}
        for k, sp in leaves.items():
            self.by_topic.setdefault(sp.source, {})[k] = sp
        self.channels: dict[Hashable, Channel] = {}
        self.decoders: dict[Hashable, Any] = {}
        self.data: dict[str, TopicData] = {t: TopicData() for t in self.topics}
        self.expected: dict[str, int] = {}
        self.warnings: list[str] = []
        self.missing: dict[str, str] = {}
        self.stores: dict[str, Any] = {}
        self.bad_defs: dict[tuple[str, str], str] = {}
        self.compiled: set[str] = set()

    # -- channels ---------------------------------------------------------------------------

    def wants(self, topic: str) -> bool:
        return topic in self.topics

    def add_channel(self, key: Hashable, ch: Channel) -> None:
        self.channels[key] = ch

    def expect(self, topic: str, n: int) -> None:
        if topic in self.topics:
            self.expected[topic] = self.expected.get(topic, 0) + n

    def warn(self, text: str) -> None:
        if text not in self.warnings:
            self.warnings.append(text)

    def _store(self, kind: str) -> Any:
        if kind not in self.stores:
            from rosbags.typesys import Stores, get_typestore  # lazy: start-up (rosbags)

            self.stores[kind] = get_typestore(Stores.ROS1_NOETIC if kind == "ros1"
                                              else Stores.ROS2_HUMBLE)
        return self.stores[kind]

    def _decoder(self, key: Hashable) -> Any:
        """A compiled `Program`, a `_Fallback`, or None (skip), made once per channel."""
        if key in self.decoders:
            return self.decoders[key]
        ch = self.channels[key]
        leaves = self.by_topic.get(ch.topic, {})
        topic = clean_text(ch.topic)
        dec: Any = None
        if ch.encoding == "json":
            dec = _Fallback(lambda d: json.loads(bytes(d)), leaves, self.use_header)
        elif ch.encoding not in ("cdr", "ros1"):
            self.warn(f"{topic}: message encoding {clean_text(ch.encoding)!r} is not "
                      "supported; skipped")
        else:
            kind = "ros1" if ch.encoding == "ros1" else "ros2"
            ts = self._store(kind)
            why = self._register(ts, kind, ch)
            if why is not None:
                self.warn(f"{topic}: {why}; skipped")
            else:
                dec = self._compile(ts, ch, kind, leaves)
        self.decoders[key] = dec
        return dec

    def _register(self, ts: Any, kind: str, ch: Channel) -> str | None:
        name = ch.msgtype
        sig = (kind, f"{name}\0{ch.definition}")
        if sig in self.bad_defs:
            return self.bad_defs[sig]
        if ch.definition and name not in ts.types:
            try:
                _register(ts, name, ch.definition)
            except Exception as err:
                line, _ = cut_error(err, 80)
                self.bad_defs[sig] = (f"schema {clean_text(name, 80)} cannot be parsed "
                                      f"({line.split(':')[0]})")
                return self.bad_defs[sig]
        if name not in ts.types:
            self.bad_defs[sig] = f"type {clean_text(name, 80)} is not known and the log " \
                                 "carries no definition of it"
            return self.bad_defs[sig]
        return None

    def _compile(self, ts: Any, ch: Channel, kind: str, leaves: Mapping[str, SourcePath]
                 ) -> Any:
        from trackan.io._cdr import Unsupported, compile_program  # lazy: start-up (numba)

        defs = ts.fielddefs  # the parsed field lists (get_msgdef would generate code)

        def lookup(n: str) -> Any:
            return defs[n][1] if n in defs else None

        try:
            prog = compile_program(ch.msgtype, lookup, kind == "ros1", leaves, self.use_header,
                                   lambda n: [c[0] for c in defs[n][0]] if n in defs else [])
        except Unsupported:
            name = ch.msgtype
            if kind == "ros1":
                return _Fallback(lambda d: ts.deserialize_ros1(d, name), leaves,
                                 self.use_header)
            return _Fallback(lambda d: ts.deserialize_cdr(d, name), leaves, self.use_header)
        self.compiled.add(ch.topic)
        return prog

    # -- batches ----------------------------------------------------------------------------

    def batch(self, key: Hashable, buf: np.ndarray, starts: np.ndarray, lens: np.ndarray,
              log_ns: np.ndarray) -> None:
        """Decode one batch of raw messages of channel ``key`` (all of one topic)."""
        ch = self.channels[key]
        if ch.topic not in self.topics or not starts.size:
            return
        td = self.data[ch.topic]
        dec = self._decoder(key)
        m = starts.size
        if dec is None:
            ok = np.zeros(m, dtype=np.bool_)
            hdr = np.full(m, -1, dtype=np.int64)
            vals = {k: np.zeros(m) for k in self.by_topic[ch.topic]}
            status = {k: np.zeros(m, dtype=np.int8) for k in self.by_topic[ch.topic]}
        elif isinstance(dec, _Fallback):
            ok, vals, status, hdr = dec.run(buf, starts, lens)
            for k, why in dec.missing.items():
                self.missing.setdefault(k, why)
        else:
            from trackan.io._cdr import walk  # lazy: start-up (numba)

            ok, v, st = walk(buf, np.ascontiguousarray(starts, dtype=np.int64),
                             np.ascontiguousarray(lens, dtype=np.int64), dec.prog,
                             dec.caps, dec.matches, dec.names, dec.nslots, dec.nregs, dec.ros1)
            vals = {k: v[:, s] for k, s in dec.slots.items()}
            status = {k: st[:, s] for k, s in dec.slots.items()}
            for k, f in dec.missing.items():
                vals[k] = np.zeros(m)
                status[k] = np.where(ok, 2, 0).astype(np.int8)
                self.missing.setdefault(k, f)
            for k, sp in self.by_topic[ch.topic].items():
                if k in dec.slots and np.any(st[:, dec.slots[k]] == 2):
                    self.missing.setdefault(k, f"[{sp.index if sp.index is not None else sp.name}]")
            if dec.header is not None:
                sec = v[:, dec.header[0]].astype(np.int64)
                nsec = v[:, dec.header[1]].astype(np.int64)
                hdr = np.where(ok, sec * 10**9 + nsec, -1)
            else:
                hdr = np.full(m, -1, dtype=np.int64)
        td.log_ns.append(np.asarray(log_ns, dtype=np.int64))
        td.ok.append(ok)
        td.hdr_ns.append(hdr)
        for k in self.by_topic[ch.topic]:
            td.vals.setdefault(k, []).append(vals[k])
            td.status.setdefault(k, []).append(status[k])

    # -- the result -------------------------------------------------------------------------

    def finish(self) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, Any], int]:
        """(leaf → (t [s from base], values), per topic (seen, failed, first_t, last_t),
        base [ns]). Messages are put in log-time order per topic (stable), as the libraries
        yield them; the base is the time of the earliest decoded message."""
        merged: dict[str, dict[str, Any]] = {}
        for tp, td in self.data.items():
            if not td.log_ns:
                continue
            log, ok, hdr = _cat(td.log_ns), _cat(td.ok), _cat(td.hdr_ns)
            order: np.ndarray | None = None
            if log.size > 1 and bool(np.any(log[1:] < log[:-1])):
                order = np.argsort(log, kind="stable")
                ok, hdr, log = ok[order], hdr[order], log[order]
            ns = np.where(hdr > 0, hdr, log) if self.use_header else log
            merged[tp] = {"log": log, "ok": ok, "ns": ns, "order": order}
        base = 0
        first_log = None
        for d in merged.values():
            idx = np.flatnonzero(d["ok"])
            if idx.size and (first_log is None or d["log"][idx[0]] < first_log):
                first_log = int(d["log"][idx[0]])
                base = int(d["ns"][idx[0]])
        series: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        per_topic: dict[str, Any] = {}
        for tp, d in merged.items():
            ok = d["ok"]
            t = (d["ns"] - base) * 1e-9
            good = np.flatnonzero(ok)
            per_topic[tp] = (int(ok.size), int(ok.size - good.size),
                             float(t[good[0]]) if good.size else None,
                             float(t[good[-1]]) if good.size else None)
            td = self.data[tp]
            for k in self.by_topic[tp]:
                vals, st = _cat(td.vals[k]), _cat(td.status[k])
                if d["order"] is not None:
                    vals, st = vals[d["order"]], st[d["order"]]
                keep = ok & (st == 1)
                series[k] = (t, vals) if keep.all() else (t[keep], vals[keep])
        for k in self.leaves:
            series.setdefault(k, (np.zeros(0), np.zeros(0)))
        return series, per_topic, base
