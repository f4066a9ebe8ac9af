"""The writer process: drains the shared ring into an unchunked, flushed MCAP file.

Started by :class:`~wamctl.record.writer.RecordingWriter` as
``python -m wamctl.record._worker FILE_FD RING_FD``; reads one JSON configuration line on
stdin (layout, metadata), writes the MCAP header, metadata, schemas and channels, prints
``{"ready": true}`` and then loops: write every handed-off block (records sorted by time),
flush the file, advance the ring's read index, sleep ``POLL`` seconds on stdin. ``close`` on
stdin ends the recording cleanly (``/rec/status`` ``closed``); EOF on stdin without it means
the control process died (``aborted``). Either way the remaining blocks are written and the
MCAP footer closes the file; the summary is printed as one JSON line. SIGINT is ignored (a
Ctrl-C meant for the control process must not tear the file) and SIGTERM finishes the file
like a dead parent.
"""

from __future__ import annotations

import json
import mmap
import os
import select
import signal
import sys
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from wamctl import __version__
from wamctl.record import topics as T
from wamctl.record.layout import (
    DROP_KINDS,
    H_CAN,
    H_DROPS,
    H_HAND,
    H_TEXT,
    H_TICKS,
    H_TRACKER,
    R_READ,
    R_TICKS_FLUSHED,
    R_WRITE,
    R_WRITER_PID,
    TX_FLAG,
    Layout,
)

POLL = 0.005


def _ns(t: float) -> int:
    v = round(t * 1e9)
    return v if v > 0 else 0


def _dumps(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":")).encode()


class Worker:
    def __init__(self, file_fd: int, ring_fd: int, config: dict[str, Any]) -> None:
        self.layout = Layout.from_dict(config["layout"])
        self.mm = mmap.mmap(ring_fd, self.layout.total_bytes)
        os.close(ring_fd)
        self.ring = self.layout.ring_header(self.mm)
        self.blocks = [self.layout.views(self.mm, s) for s in range(self.layout.n_slots)]
        self.f = os.fdopen(file_fd, "wb", buffering=1 << 20)
        w = Writer(self.f, use_chunking=False, compression=CompressionType.NONE)
        self.w = w
        w.start(profile="", library=f"wamctl {__version__}")
        w.add_metadata(T.METADATA_NAME, dict(config["metadata"]))
        rec = {
            "format": T.FORMAT,
            "n_dof": str(self.layout.n_dof),
            "json_keys": json.dumps(config["recording"].get("json_keys", [])),
            "flush_interval_s": repr(config["recording"].get("flush_interval", 0.05)),
            "created_unix": repr(config["recording"].get("created_unix", 0.0)),
            "layout": json.dumps(self.layout.to_dict()),
            "wamctl_version": __version__,
        }
        w.add_metadata(T.RECORDING_NAME, rec)
        self.ch: dict[str, int] = {}
        for topic, (name, schema) in T.schemas(self.layout.n_dof).items():
            sid = w.register_schema(name=name, encoding="jsonschema", data=T.schema_bytes(schema))
            self.ch[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        self.tf = None
        self.tf_period_ns = 0
        self.tf_next_ns = 0
        if config.get("tf_hz"):
            from wamctl.record.tf import TF, SCHEMA_NAME, LinkTransforms, frame_transforms_schema

            self.tf = LinkTransforms()
            self.tf_period_ns = round(1e9 / float(config["tf_hz"]))
            sid = w.register_schema(name=SCHEMA_NAME, encoding="jsonschema",
                                    data=T.schema_bytes(frame_transforms_schema()))
            self.ch[TF] = w.register_channel(topic=TF, message_encoding="json", schema_id=sid)
        self.f.flush()
        self.objects: dict[int, str] = {}
        self.samples = 0
        self.messages = 0
        self.t_first: float | None = None
        self.t_last = 0.0
        self.t_max = 0.0
        self.drops = [0] * len(DROP_KINDS)
        self.ring[R_WRITER_PID] = os.getpid()

    # ------------------------------------------------------------------ one block

    def write_block(self, v: dict[str, np.ndarray]) -> None:
        h = v["header"]
        nt, nh, nc, no, nx = (int(h[H_TICKS]), int(h[H_HAND]), int(h[H_CAN]),
                              int(h[H_TRACKER]), int(h[H_TEXT]))
        out: list[tuple[int, int, bytes]] = []
        js, tp = self.ch[T.JOINT_STATE], self.ch[T.TOOL_POSE]
        if nt:
            tt = v["tt"][:nt].tolist()
            q, dq, tau = v["tq"][:nt].tolist(), v["tdq"][:nt].tolist(), v["ttau"][:nt].tolist()
            pos, quat = v["tpos"][:nt].tolist(), v["tquat"][:nt].tolist()
            for i in range(nt):
                ns = _ns(tt[i])
                out.append((ns, js, _dumps({"q": q[i], "dq": dq[i], "tau": tau[i]})))
                out.append((ns, tp, _dumps({"position": pos[i], "quaternion": quat[i]})))
                if self.tf is not None and ns >= self.tf_next_ns:
                    out.append((ns, self.ch["/tf"], _dumps(self.tf.message(ns, q[i]))))
                    self.tf_next_ns += self.tf_period_ns  # a fixed grid in sample time ...
                    if self.tf_next_ns <= ns:  # ... restarted after a gap
                        self.tf_next_ns = ns + self.tf_period_ns
            if self.t_first is None:
                self.t_first = tt[0]
            self.t_last = tt[-1]
        if nh:
            ch = self.ch[T.HAND]
            ht, hp, hs = v["ht"][:nh].tolist(), v["hpos"][:nh].tolist(), v["hstrain"][:nh].tolist()
            for i in range(nh):
                out.append((_ns(ht[i]), ch, _dumps({"position": hp[i], "strain": hs[i]})))
        if nc:
            ch = self.ch[T.CAN]
            ct = v["ct"][:nc].tolist()
            cid = v["cid"][:nc].tolist()
            meta = v["cmeta"][:nc].tolist()
            data = v["cdata"][:nc].tolist()
            for i in range(nc):
                m = meta[i]
                hexdata = data[i].to_bytes(8, "little")[: m & 0x0F].hex()
                d = "tx" if m & TX_FLAG else "rx"
                data_json = b'{"id":%d,"data":"%s","dir":"%s"}' % (
                    cid[i], hexdata.encode(), d.encode())
                out.append((_ns(ct[i]), ch, data_json))
        if nx:
            text = bytes(v["text"][:nx]).decode()
            for line in text.splitlines():
                kind, t, payload = json.loads(line)
                if kind == "name":
                    self.objects[int(t)] = payload
                elif kind == "mp":
                    out.append((_ns(t), self.ch[T.MP], _dumps(payload)))
                elif kind == "event":
                    out.append((_ns(t), self.ch[T.EVENT], _dumps(payload)))
        if no:
            ch = self.ch[T.TRACKER]
            rows = v["orows"][:no].tolist()
            cur_t: float | None = None
            objs: dict[str, Any] = {}
            for r in rows:  # rows of one tracker() call share t: one message per call
                if cur_t is not None and r[0] != cur_t:
                    out.append((_ns(cur_t), ch, _dumps({"objects": objs})))
                    objs = {}
                cur_t = r[0]
                name = self.objects.get(int(r[1]), f"object{int(r[1])}")
                objs[name] = {"position": r[2:5], "quaternion": r[5:9]}
            if objs:
                out.append((_ns(cur_t), ch, _dumps({"objects": objs})))
        drops = [int(x) for x in h[H_DROPS:H_DROPS + len(DROP_KINDS)]]
        if drops != self.drops:
            self.drops = drops
            t_d = out[0][0] if out else _ns(self.t_max)
            msg = dict(zip(DROP_KINDS, drops, strict=True))
            msg["total"] = sum(drops)
            out.append((t_d, self.ch[T.DROPPED], _dumps(msg)))
        out.sort(key=lambda r: r[0])
        add = self.w.add_message
        for ns, ch, data in out:
            add(channel_id=ch, log_time=ns, data=data, publish_time=ns)
        if out and out[-1][0] > self.t_max * 1e9:
            self.t_max = out[-1][0] / 1e9
        self.messages += len(out)
        self.samples += nt

    def drain(self) -> bool:
        """Write every handed-off block, flush, release them. True if there were any."""
        r, wr = int(self.ring[R_READ]), int(self.ring[R_WRITE])
        if r >= wr:
            return False
        n = self.layout.n_slots
        for k in range(r, wr):
            self.write_block(self.blocks[k % n])
        self.f.flush()
        self.ring[R_TICKS_FLUSHED] = self.samples
        self.ring[R_READ] = wr
        return True

    def finish(self, state: str, reason: str | None,
               final_drops: dict[str, int] | None = None) -> dict[str, Any]:
        self.drain()
        if final_drops is not None:
            drops = [int(final_drops.get(k, 0)) for k in DROP_KINDS]
            if drops != self.drops:  # drops after the last block (the ring was full at close)
                self.drops = drops
                msg = dict(zip(DROP_KINDS, drops, strict=True))
                msg["total"] = sum(drops)
                self.w.add_message(channel_id=self.ch[T.DROPPED], log_time=_ns(self.t_max),
                                   data=_dumps(msg), publish_time=_ns(self.t_max))
                self.messages += 1
        status: dict[str, Any] = {"state": state, "samples": self.samples,
                                  "messages": self.messages + 1,
                                  "dropped": dict(zip(DROP_KINDS, self.drops, strict=True))}
        if reason:
            status["reason"] = reason
        self.w.add_message(channel_id=self.ch[T.STATUS], log_time=_ns(self.t_max),
                           data=_dumps(status), publish_time=_ns(self.t_max))
        self.messages += 1
        self.w.finish()
        self.f.flush()
        self.f.close()
        duration = 0.0 if self.t_first is None else self.t_last - self.t_first
        return {"state": state, "samples": self.samples, "messages": self.messages,
                "duration_s": duration, "dropped": status["dropped"], "error": None}


def _read_config(fd: int) -> tuple[dict[str, Any], bytes]:
    buf = b""
    while b"\n" not in buf:
        chunk = os.read(fd, 1 << 16)
        if not chunk:
            raise EOFError("no configuration on stdin")
        buf += chunk
    line, rest = buf.split(b"\n", 1)
    return json.loads(line), rest


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stop = {"term": False}

    def _term(signum, frame):  # finish the file like a dead parent
        stop["term"] = True

    signal.signal(signal.SIGTERM, _term)
    try:
        os.nice(5)  # below the control process; never above it
    except OSError:
        pass
    out = sys.stdout.buffer
    stdin = sys.stdin.fileno()
    try:
        config, pending = _read_config(stdin)
        worker = Worker(int(argv[0]), int(argv[1]), config)
    except Exception as exc:
        out.write(_dumps({"ready": False, "error": f"{type(exc).__name__}: {exc}"}) + b"\n")
        out.flush()
        return 1
    out.write(b'{"ready": true}\n')
    out.flush()
    state, reason = None, None
    received = pending
    if b"close" in received:
        state = "closed"
    while state is None:
        if worker.drain():
            continue
        if stop["term"]:
            state, reason = "aborted", "writer process got SIGTERM"
            break
        try:
            r, _, _ = select.select([stdin], [], [], POLL)
        except InterruptedError:
            continue
        if r:
            chunk = os.read(stdin, 4096)
            received += chunk
            if not chunk:
                state, reason = "aborted", "recording process ended without close()"
            elif b"close" in received:
                state = "closed"
    final = None
    if state == "closed":
        # "close {drop counts}\n" (the whole line may arrive in pieces: read to its end)
        while b"\n" not in received.split(b"close", 1)[1]:
            chunk = os.read(stdin, 4096)
            if not chunk:
                break
            received += chunk
        rest = received.split(b"close", 1)[1].split(b"\n", 1)[0].strip()
        try:
            final = json.loads(rest) if rest else None
        except ValueError:
            final = None
    summary = worker.finish(state, reason, final)
    try:
        out.write(_dumps(summary) + b"\n")
        out.flush()
    except (BrokenPipeError, OSError):
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
