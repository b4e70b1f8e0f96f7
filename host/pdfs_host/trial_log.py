"""Trial logs, chosen by extension, written as frames arrive and readable after a crash.

A log is a sequence of *rows* (dicts with a ``kind`` and that kind's columns, below) plus
*metadata* (firmware build id, policy hash, spec, the command's arguments, ...).

- ``.csv``: one header line, then one line per row, appended and flushed row by row (fsync
  about once a second). Columns a kind does not use are empty. The metadata goes to a JSON
  sidecar ``<name>.meta.json``, written (atomically) when the log opens and updated when it
  closes (``"complete": true``, end time, counters).
- ``.mcap``: MCAP, unchunked (each record reaches the file as it is written: an unclosed
  file loses nothing), JSON messages on one channel per kind (``/pdfs/<kind>``), metadata
  records ``pdfs.trial`` (at open) and ``pdfs.trial.end`` (at close) inside the file.

:func:`read_log` reads either back, tolerating a truncated or unclosed file (a torn last
line or record is dropped and ``truncated`` is set).

Row kinds and their columns (wire units as in docs/protocol.md; see docs/host.md):

========  ==================================================================================
tel       every TELEMETRY frame
fix       every tracker fix (tank frame)
cycle     every CYCLE frame (the observation and decision at a lead-oscillator wrap)
event     every EVENT frame
reply     every ACK / NACK / INFO / PARAM_VALUE received while logging
link      the host's cumulative CRC/framing/bad-message counters since the log opened
host      something the host did (``note``): start sent, fix relayed count, stop, ...
========  ==================================================================================
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from pdfs_core.spec import obs_v1
from pdfs_host.errors import PdfsError

OBS_NAMES = obs_v1.NAMES

# (column, type) in CSV order; type is int, float or str.
COLUMNS: tuple[tuple[str, type], ...] = (
    ("host_t", float), ("kind", str), ("seq", int),
    # board time (tel, cycle, event)
    ("t_us", int), ("board_t", float),
    # tel
    ("tel_seq", int),
    ("accel_x", int), ("accel_y", int), ("accel_z", int),
    ("gyro_x", int), ("gyro_y", int), ("gyro_z", int),
    ("bus_mv", int), ("current_0p1ma", int), ("power_mw", int),
    ("setpoint0_cdeg", int), ("setpoint1_cdeg", int), ("setpoint2_cdeg", int),
    ("freq_mhz", int), ("amp_cdeg", int), ("bias_cdeg", int),
    ("action0_x127", int), ("action1_x127", int), ("action2_x127", int),
    ("state", int), ("flags", int), ("tel_dropped", int), ("cycle", int),
    # cycle
    ("decided_by", int),
    *((f"obs_{n}", float) for n in OBS_NAMES),
    ("action0_x10000", int), ("action1_x10000", int), ("action2_x10000", int),
    # event
    ("event", int), ("value", int),
    # fix
    ("fix_t", float), ("x_m", float), ("y_m", float), ("yaw_rad", float),
    # reply
    ("reply", str), ("req_type", int), ("req_seq", int), ("error", int), ("detail", int),
    # link
    ("crc_errors", int), ("framing_errors", int), ("bad_messages", int),
    # host
    ("note", str),
)
COLUMN_TYPES = dict(COLUMNS)
COLUMN_NAMES = tuple(c for c, _ in COLUMNS)
_COLUMN_SET = frozenset(COLUMN_TYPES)
_COLUMN_INDEX = {c: i for i, c in enumerate(COLUMN_NAMES)}
KINDS = ("tel", "fix", "cycle", "event", "reply", "link", "host")


def sidecar_path(path: str | Path) -> Path:
    p = Path(path)
    return p.with_name(p.stem + ".meta.json")


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _parse(col: str, text: str) -> Any:
    typ = COLUMN_TYPES.get(col, str)
    if typ is int:
        return int(text)
    if typ is float:
        return float(text)
    return text


def _atomic_json(path: Path, doc: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w") as f:
        json.dump(doc, f, indent=1, sort_keys=True)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _check_row(row: dict) -> None:
    if row.get("kind") not in KINDS:
        raise ValueError(f"row kind {row.get('kind')!r} not one of {KINDS}")
    unknown = row.keys() - _COLUMN_SET
    if unknown:
        raise ValueError(f"unknown log columns {sorted(unknown)}")


class LogWriter:
    """Base of the writers: ``write(row)`` persists one row at once; ``close(end_meta)``."""

    FSYNC_PERIOD = 1.0

    def __init__(self, path: Path, meta: dict) -> None:
        self.path = path
        self.meta = dict(meta)
        self.rows = 0
        self._last_sync = time.monotonic()
        self.closed = False

    def write(self, row: dict) -> None:
        raise NotImplementedError

    def close(self, end_meta: dict | None = None) -> None:
        raise NotImplementedError

    def update_meta(self, more: dict) -> None:
        """Add metadata learnt during the trial (e.g. the target in the tank frame) now."""
        raise NotImplementedError

    def _maybe_sync(self, f) -> None:
        now = time.monotonic()
        if now - self._last_sync >= self.FSYNC_PERIOD:
            os.fsync(f.fileno())
            self._last_sync = now

    def __enter__(self) -> "LogWriter":
        return self

    def __exit__(self, *exc) -> None:
        if not self.closed:
            self.close({"complete": False} if exc[0] else None)


class CsvLogWriter(LogWriter):
    def __init__(self, path: Path, meta: dict) -> None:
        super().__init__(path, meta)
        self._meta_path = sidecar_path(path)
        self.meta.setdefault("format", "pdfs-trial-log-1")
        self.meta["log_file"] = path.name
        self.meta["complete"] = False
        _atomic_json(self._meta_path, self.meta)
        self._f = open(path, "w", newline="")
        self._w = csv.writer(self._f, lineterminator="\n")
        self._w.writerow(COLUMN_NAMES)
        self._f.flush()

    def write(self, row: dict) -> None:
        _check_row(row)
        # every column, empty where the row has no value: format only the row's own values
        # (a row uses a third of the columns or fewer)
        line = [""] * len(COLUMN_NAMES)
        for col, v in row.items():
            line[_COLUMN_INDEX[col]] = _fmt(v)
        self._w.writerow(line)
        self._f.flush()
        self.rows += 1
        self._maybe_sync(self._f)

    def update_meta(self, more: dict) -> None:
        self.meta.update(more)
        _atomic_json(self._meta_path, self.meta)

    def close(self, end_meta: dict | None = None) -> None:
        if self.closed:
            return
        self.closed = True
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
        self.meta.update({"complete": True, "rows": self.rows})
        self.meta.update(end_meta or {})
        _atomic_json(self._meta_path, self.meta)


class McapLogWriter(LogWriter):
    def __init__(self, path: Path, meta: dict) -> None:
        from mcap.writer import CompressionType, Writer

        super().__init__(path, meta)
        self.meta.setdefault("format", "pdfs-trial-log-1")
        self._f = open(path, "wb")
        self._w = Writer(self._f, use_chunking=False, compression=CompressionType.NONE)
        self._w.start(profile="", library="pdfs")
        self._channels: dict[str, int] = {}
        for kind in KINDS:
            schema = {"type": "object", "title": f"pdfs.{kind}",
                      "properties": {c: {"type": {int: "integer", float: "number", str: "string"}[t]}
                                     for c, t in COLUMNS}}
            sid = self._w.register_schema(f"pdfs.{kind}", "jsonschema", json.dumps(schema).encode())
            self._channels[kind] = self._w.register_channel(f"/pdfs/{kind}", "json", sid)
        self._w.add_metadata("pdfs.trial", _meta_strings(self.meta))
        self._f.flush()
        self._t0_ns = time.time_ns()
        self._seq = 0

    def write(self, row: dict) -> None:
        _check_row(row)
        data = json.dumps({k: v for k, v in row.items() if v is not None}, separators=(",", ":")).encode()
        log_ns = self._t0_ns + int(round(float(row.get("host_t", 0.0)) * 1e9))
        pub_ns = int(row["t_us"]) * 1000 if row.get("t_us") is not None else log_ns
        self._w.add_message(self._channels[row["kind"]], log_time=log_ns, data=data,
                            publish_time=pub_ns, sequence=self._seq)
        self._seq += 1
        self._f.flush()
        self.rows += 1
        self._maybe_sync(self._f)

    def update_meta(self, more: dict) -> None:
        self.meta.update(more)
        self._w.add_metadata("pdfs.trial", _meta_strings(self.meta))
        self._f.flush()

    def close(self, end_meta: dict | None = None) -> None:
        if self.closed:
            return
        self.closed = True
        end = {"complete": True, "rows": self.rows}
        end.update(end_meta or {})
        self._w.add_metadata("pdfs.trial.end", _meta_strings(end))
        self._w.finish()
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()


def _meta_strings(meta: dict) -> dict[str, str]:
    """MCAP metadata values are strings: scalars as text, the whole document as JSON."""
    out = {"json": json.dumps(meta, sort_keys=True)}
    for k, v in meta.items():
        if isinstance(v, (str, int, float, bool)) or v is None:
            out[k] = "" if v is None else str(v)
    return out


def open_writer(path: str | Path, meta: dict) -> LogWriter:
    """A writer chosen by the extension of ``path`` (.csv or .mcap)."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in (".csv", ".mcap"):
        raise PdfsError(f"log file {p} has extension {ext or '(none)'!r}",
                        hint="use .csv (with a .meta.json sidecar) or .mcap")
    if not p.parent.exists():
        raise PdfsError(f"the folder of the log file {p} does not exist", hint=f"create {p.parent} first")
    try:
        return CsvLogWriter(p, meta) if ext == ".csv" else McapLogWriter(p, meta)
    except OSError as exc:
        raise PdfsError(f"cannot write the log file {p}: {exc.strerror}",
                        hint="check the path and its permissions") from None


@dataclass
class TrialLog:
    path: Path
    meta: dict
    rows: list[dict] = field(default_factory=list)
    truncated: bool = False

    def of_kind(self, kind: str) -> list[dict]:
        return [r for r in self.rows if r["kind"] == kind]


def read_log(path: str | Path) -> TrialLog:
    p = Path(path)
    if not p.exists():
        raise PdfsError(f"log file {p} does not exist", hint="pass the file written by `pdfs trial --log`")
    ext = p.suffix.lower()
    if ext == ".csv":
        return _read_csv(p)
    if ext == ".mcap":
        return _read_mcap(p)
    raise PdfsError(f"log file {p} has extension {ext or '(none)'!r}", hint="pdfs logs are .csv or .mcap")


def _read_csv(p: Path) -> TrialLog:
    meta: dict = {}
    side = sidecar_path(p)
    if side.exists():
        try:
            meta = json.loads(side.read_text())
        except ValueError:
            meta = {}
    text = p.read_bytes().decode("utf-8", "replace")
    truncated = False
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a torn last line
        truncated = True
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        return TrialLog(p, meta, [], True)
    if "kind" not in header or "host_t" not in header:
        raise PdfsError(f"{p} is not a pdfs trial log (no kind/host_t columns)",
                        hint="pass a file written by `pdfs trial --log`")
    rows = []
    for line_no, values in enumerate(reader, start=2):
        if len(values) != len(header):
            truncated = True
            break
        try:
            row = {c: _parse(c, v) for c, v in zip(header, values) if v != ""}
        except ValueError:
            raise PdfsError(f"{p}:{line_no}: a value does not parse", hint="the log was edited or is damaged") from None
        rows.append(row)
    if not meta.get("complete"):
        truncated = True
    return TrialLog(p, meta, rows, truncated)


def _read_mcap(p: Path) -> TrialLog:
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    meta: dict = {}
    rows: list[dict] = []
    channels: dict[int, str] = {}
    truncated = True
    complete = False
    with open(p, "rb") as f:
        try:
            for rec in StreamReader(f, record_size_limit=1 << 24).records:
                if isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    if rec.channel_id in channels:
                        rows.append(json.loads(rec.data))
                elif isinstance(rec, Metadata) and rec.name in ("pdfs.trial", "pdfs.trial.end"):
                    meta.update(json.loads(rec.metadata.get("json", "{}")))
                    if rec.name == "pdfs.trial.end":
                        complete = True
            truncated = not complete
        except Exception:  # noqa: BLE001 - a torn record at the end of an unclosed file
            truncated = True
    if not rows and not meta:
        with open(p, "rb") as f:
            head = f.read(8)
        if len(head) < 8 and b"\x89MCAP0\r\n".startswith(head):
            raise PdfsError(f"{p} holds no record yet ({len(head)} bytes: the trial stopped, or is still "
                            "starting, before its first record)", hint="run the trial again, or read it once it runs")
        if head != b"\x89MCAP0\r\n":
            raise PdfsError(f"{p} is not an MCAP file", hint="pass a file written by `pdfs trial --log`")
    return TrialLog(p, meta, rows, truncated)


def write_rows(path: str | Path, meta: dict, rows: Iterable[dict]) -> None:
    """Write a whole log at once (tests, conversions)."""
    with open_writer(path, meta) as w:
        for r in rows:
            w.write(r)
