"""Every message an MCAP file still holds, however it ends.

The mcap library reads whole records: a file cut inside a chunk (a crash or a
full disk while a writer flushed it, an interrupted copy) loses that chunk's
messages, which for a rosbag2 writer's one large chunk is the whole bag. This
module frames the records itself (https://mcap.dev/spec: magic, then records
of opcode uint8 + body length uint64 LE + body, little-endian fields, strings
and byte arrays with uint32 length prefixes) and reads a partly written chunk
through a streaming decompressor, which hands out the records that decode up
to the cut:

* uncompressed chunks: every record that ends before the cut;
* lz4 frames: every complete block (64 KiB of records for the mcap writer;
  incompressible blocks are stored raw and stream out byte by byte);
* zstd frames: every complete block (up to 128 KiB of records each).

What comes out of a cut stream is a prefix of what the whole chunk holds, so a
recovered message is always one that was written. Nothing can be checked
against the chunk's CRC until the chunk is whole, so corruption (as opposed to
an early end) is reported wherever it shows and never recovered around.

Pure functions of the file's bytes: no file names, no decoding of message data.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import Iterator

from mcap.records import Channel, Message, Schema

MAGIC = b"\x89MCAP0\r\n"

HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
METADATA, DATA_END = 0x0C, 0x0F
RECORD_NAMES = {
    0x01: "Header", 0x02: "Footer", 0x03: "Schema", 0x04: "Channel", 0x05: "Message",
    0x06: "Chunk", 0x07: "Message Index", 0x08: "Chunk Index", 0x09: "Attachment",
    0x0A: "Attachment Index", 0x0B: "Statistics", 0x0C: "Metadata", 0x0D: "Metadata Index",
    0x0E: "Summary Offset", 0x0F: "Data End",
}
# message_start_time, message_end_time, uncompressed_size, uncompressed_crc
_CHUNK_FIXED = struct.Struct("<QQQI")
_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time
# compressed bytes fed to a decompressor at a time: an error costs at most this
# much of the output before it
_FEED = 16 * 1024


class CorruptMcap(ValueError):
    """Bytes that are wrong, not merely missing; ``offset`` is in the file."""

    def __init__(self, offset: int, reason: str):
        super().__init__(f"at byte {offset}: {reason}")
        self.offset = offset
        self.reason = reason


def record_name(opcode: int) -> str:
    return RECORD_NAMES.get(opcode, f"record 0x{opcode:02x}")


def _valid_opcode(opcode: int) -> bool:
    # 0x00 and 0x10-0x7f are reserved; 0x80-0xff are for private records
    return 0x01 <= opcode <= 0x0F or opcode >= 0x80


@dataclass
class PartialChunk:
    """The chunk a file ends in."""

    offset: int                 # of its record in the file
    compression: str | None     # None: the cut falls inside its header
    uncompressed_size: int = 0  # what the whole chunk holds
    recovered_bytes: int = 0    # of it, in complete records
    messages: int = 0           # recovered from it
    message_start_time: int = 0
    message_end_time: int = 0   # the latest log time it holds
    last_log_time: int | None = None  # of the last message recovered from it

    @property
    def lost_bytes(self) -> int:
        return max(self.uncompressed_size - self.recovered_bytes, 0)

    def lost_messages_estimate(self) -> int | None:
        """At the mean size of the records recovered from it; None if none were."""
        if self.compression is None or self.messages == 0:
            return None
        return round(self.lost_bytes * self.messages / max(self.recovered_bytes, 1))


@dataclass
class ScanEnd:
    """How and where the readable data stops."""

    size: int                   # of the file
    offset: int = 0             # where reading stopped (the cut, or the footer's end)
    complete: bool = False      # the data section is whole (Data End or Footer read)
    footer: bool = False        # ... and so is the file
    inside: str | None = None   # the record the file ends inside, if any
    zero_tail: int = 0          # bytes of zeros the file ends in, taken as never written
    trailing: int = 0           # bytes after the closing magic, ignored
    chunks: int = 0             # complete chunks read
    messages: int = 0           # messages read in all
    partial: PartialChunk | None = None

    def describe(self) -> str:
        if self.complete:
            what = "its data section is complete"
            if not self.footer:
                what += f"; it ends at byte {self.offset} inside its summary"
            if self.trailing:
                what += f"; {self.trailing} bytes after its end are ignored"
            return what
        where = f"it ends at byte {self.offset}"
        if self.zero_tail:
            where += f", followed by {self.zero_tail} zero bytes that were never written"
        if self.inside:
            where += f", inside a {self.inside} record"
        else:
            where += " between records, without its summary"
        return where


class _Cursor:
    """Fields of one complete record body; running past its end is corruption."""

    __slots__ = ("buf", "pos", "end", "base")

    def __init__(self, buf, pos: int, end: int, base: int):
        self.buf, self.pos, self.end, self.base = buf, pos, end, base

    def _take(self, n: int) -> int:
        p = self.pos
        if n < 0 or p + n > self.end:
            raise CorruptMcap(self.base + p, "a field runs past the end of its record")
        self.pos = p + n
        return p

    def u16(self) -> int:
        return struct.unpack_from("<H", self.buf, self._take(2))[0]

    def u32(self) -> int:
        return struct.unpack_from("<I", self.buf, self._take(4))[0]

    def u64(self) -> int:
        return struct.unpack_from("<Q", self.buf, self._take(8))[0]

    def raw(self, n: int) -> bytes:
        p = self._take(n)
        return bytes(self.buf[p:p + n])

    def string(self) -> str:
        n = self.u32()
        at = self.base + self.pos
        try:
            return self.raw(n).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise CorruptMcap(at, f"a string is not UTF-8 ({exc})") from None

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        stop = self.pos + n
        if stop > self.end:
            raise CorruptMcap(self.base + self.pos, "a map runs past the end of its record")
        out: dict[str, str] = {}
        while self.pos < stop:
            k = self.string()
            out[k] = self.string()
        if self.pos != stop:
            raise CorruptMcap(self.base + self.pos, "a map's entries overrun its length")
        return out


class _Decompressor:
    """A streaming decoder for one chunk's compression."""

    def __init__(self, compression: str, offset: int):
        if compression == "":
            self._d = None
        elif compression == "lz4":
            import lz4.frame

            self._d = lz4.frame.LZ4FrameDecompressor()
        elif compression == "zstd":
            import zstandard

            self._d = zstandard.ZstdDecompressor().decompressobj()
        else:
            raise CorruptMcap(offset, f"chunk compression {compression!r} is not one of "
                                      f"'', 'lz4', 'zstd'")

    def feed(self, data: bytes) -> bytes:
        return data if self._d is None else self._d.decompress(data)

    @property
    def eof(self) -> bool:
        return self._d is None or bool(self._d.eof)


def _decompress(comp: str, data: bytes, offset: int, whole: bool) -> tuple[bytes, Exception | None]:
    """Output of ``data`` through a streaming decoder, and the error it stopped
    at (None if none). ``whole``: ``data`` should hold the entire frame."""
    dec = _Decompressor(comp, offset)
    if comp == "":
        return data, None
    out = []
    try:
        for i in range(0, len(data), _FEED):
            out.append(dec.feed(data[i:i + _FEED]))
        if whole and not dec.eof:
            raise ValueError(f"the {comp} frame ends early")
    except Exception as exc:  # lz4 raises RuntimeError, zstandard ZstdError
        return b"".join(out), exc
    return b"".join(out), None


@dataclass
class McapScan:
    """Reads the records of an MCAP file's bytes in file order.

    Iterate :meth:`messages` for ``(schema or None, channel, message)``; after
    it, ``profile``, ``library``, ``metadata`` and ``end`` describe the file.
    Raises :class:`CorruptMcap` at the first byte that is wrong.
    """

    buf: bytes
    profile: str = ""
    library: str = ""
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    end: ScanEnd | None = None

    # ---------------------------------------------------------------- records
    def _schema(self, c: _Cursor) -> None:
        at = c.base + c.pos
        sid = c.u16()
        name, encoding = c.string(), c.string()
        data = c.raw(c.u32())
        if sid == 0:
            raise CorruptMcap(at, "a Schema record has the reserved id 0")
        self.schemas[sid] = Schema(id=sid, name=name, encoding=encoding, data=data)

    def _channel(self, c: _Cursor) -> None:
        cid, sid = c.u16(), c.u16()
        topic, encoding = c.string(), c.string()
        meta = c.string_map()
        self.channels[cid] = Channel(id=cid, topic=topic, message_encoding=encoding,
                                     metadata=meta, schema_id=sid)

    def _message(self, buf, body: int, end: int, at: int):
        if end - body < _MESSAGE.size:
            raise CorruptMcap(at, "a Message record is shorter than its fixed fields")
        cid, seq, log_time, pub_time = _MESSAGE.unpack_from(buf, body)
        channel = self.channels.get(cid)
        if channel is None:
            raise CorruptMcap(at, f"a message on channel {cid}, which no Channel record "
                                  f"before it defines")
        msg = Message(channel_id=cid, log_time=log_time, data=bytes(buf[body + _MESSAGE.size:end]),
                      publish_time=pub_time, sequence=seq)
        return self.schemas.get(channel.schema_id) if channel.schema_id else None, channel, msg

    def _records(self, buf, start: int, stop: int, base: int, whole: bool):
        """Records in ``buf[start:stop]``; yields messages, returns where the last
        complete record ends. ``whole``: a record cut by ``stop`` is corruption."""
        pos = start
        while pos < stop:
            at = base + pos
            if stop - pos < _RECORD.size:
                if whole:
                    raise CorruptMcap(at, "a record header runs past the end of its chunk")
                break
            opcode, length = _RECORD.unpack_from(buf, pos)
            if not _valid_opcode(opcode):
                raise CorruptMcap(at, f"invalid record opcode 0x{opcode:02x}")
            body, end = pos + _RECORD.size, pos + _RECORD.size + length
            if end > stop:
                if whole:
                    raise CorruptMcap(at, f"a {record_name(opcode)} record of {length} bytes "
                                          f"runs past the end of its chunk")
                break
            if opcode == MESSAGE:
                yield self._message(buf, body, end, at)
            elif opcode == SCHEMA:
                self._schema(_Cursor(buf, body, end, base))
            elif opcode == CHANNEL:
                self._channel(_Cursor(buf, body, end, base))
            pos = end
        return pos

    def _chunk(self, at: int, body: int, avail: int, length: int):
        """The Chunk record at ``at``, body at ``body``, ``avail`` of its ``length``
        bytes present: yields its messages; a cut one becomes ``end.partial``."""
        buf, end = self.buf, self.end
        whole = avail >= length
        have = body + min(avail, length)
        fixed = _CHUNK_FIXED.size + 4
        if have - body < fixed:
            if whole:
                raise CorruptMcap(at, "a Chunk record is shorter than its header")
            end.partial = PartialChunk(at, None)
            return
        t0, t1, usize, crc = _CHUNK_FIXED.unpack_from(buf, body)
        (clen,) = struct.unpack_from("<I", buf, body + _CHUNK_FIXED.size)
        p = body + fixed
        if p + clen + 8 > have:
            if whole:
                raise CorruptMcap(at, "a Chunk record is shorter than its header")
            end.partial = PartialChunk(at, None)
            return
        try:
            comp = bytes(buf[p:p + clen]).decode("utf-8")
        except UnicodeDecodeError:
            raise CorruptMcap(at, "a Chunk's compression name is not UTF-8") from None
        (rlen,) = struct.unpack_from("<Q", buf, p + clen)
        data_at = p + clen + 8
        if data_at + rlen > body + length:
            raise CorruptMcap(at, f"a Chunk claims {rlen} bytes of records, more than its "
                                  f"record holds")
        data = bytes(buf[data_at:min(data_at + rlen, have)])
        if whole:
            out, err = _decompress(comp, data, at, whole=True)
            if err is not None:
                raise CorruptMcap(at, f"a {comp} chunk does not decompress "
                                      f"({type(err).__name__}: {err})")
            if len(out) != usize:
                raise CorruptMcap(at, f"a chunk decompresses to {len(out)} bytes, its header "
                                      f"says {usize}")
            if crc and zlib.crc32(out) != crc:
                raise CorruptMcap(at, "a chunk's records fail their CRC check")
            items = list(self._inner(out, at, whole=True))
            end.chunks += 1
            end.messages += len(items)
            yield from items
            return
        part = end.partial = PartialChunk(at, comp, usize, 0, 0, t0, t1)
        out, err = _decompress(comp, data, at, whole=False)
        if err is not None:
            # a stream that is merely cut decodes as far as it goes: these bytes are wrong
            raise CorruptMcap(at, f"the {comp} data of the chunk the file ends in does not "
                                  f"decompress ({type(err).__name__}: {err})")
        out = out[:usize]
        records = self._inner(out, at, whole=False)
        while True:
            try:
                item = next(records)
            except StopIteration as stop:
                part.recovered_bytes = stop.value
                return
            part.messages += 1
            part.last_log_time = item[2].log_time
            end.messages += 1
            yield item

    def _inner(self, out: bytes, at: int, whole: bool):
        """The records of a chunk (decompressed ``out``); returns the length of its
        complete records."""
        try:
            return (yield from self._records(out, 0, len(out), 0, whole))
        except CorruptMcap as exc:
            raise CorruptMcap(at, f"in the Chunk record, {exc.offset} bytes into its "
                                  f"{len(out)} bytes of records: {exc.reason}") from None

    def _whole_if_crc(self, at: int, body: int, length: int):
        """The messages of a chunk that runs into the zero tail, if its CRC vouches
        for every byte of it (the zeros were written after all); else None."""
        if length < _CHUNK_FIXED.size or not _CHUNK_FIXED.unpack_from(self.buf, body)[3]:
            return None
        saved = (self.end.chunks, self.end.messages, dict(self.schemas), dict(self.channels))
        try:
            return list(self._chunk(at, body, length, length))
        except CorruptMcap:
            self.end.chunks, self.end.messages, self.schemas, self.channels = saved
            return None

    # ----------------------------------------------------------------- driver
    def messages(self) -> Iterator[tuple[Schema | None, Channel, Message]]:
        buf = self.buf
        size = len(buf)
        end = self.end = ScanEnd(size=size)
        if size < 8 and MAGIC.startswith(bytes(buf)):
            end.offset, end.inside = size, "magic bytes"
            return
        if bytes(buf[:8]) != MAGIC:
            raise CorruptMcap(0, "not an MCAP file (bad magic bytes)")
        data_end = _last_nonzero(buf, 8)
        end.zero_tail = size - data_end
        pos, first = 8, True
        while True:
            at = pos
            if pos >= data_end:
                end.offset = data_end
                return
            if data_end - pos < _RECORD.size:
                end.offset, end.inside = data_end, "record header"
                return
            opcode, length = _RECORD.unpack_from(buf, pos)
            if not _valid_opcode(opcode):
                raise CorruptMcap(at, f"invalid record opcode 0x{opcode:02x}")
            if first and opcode != HEADER:
                raise CorruptMcap(at, f"the first record is a {record_name(opcode)}, "
                                      f"not a Header")
            first = False
            body = pos + _RECORD.size
            stop = body + length
            if stop > data_end and opcode == CHUNK and stop <= size:
                # a chunk may end in zero bytes of its own (an lz4 frame always does)
                items = self._whole_if_crc(at, body, length)
                if items is not None:
                    yield from items
                    data_end, end.zero_tail = stop, size - stop
                    pos = stop
                    continue
            if stop > data_end:
                if opcode == CHUNK:
                    yield from self._chunk(at, body, data_end - body, length)
                end.offset, end.inside = data_end, record_name(opcode)
                return
            if opcode == CHUNK:
                yield from self._chunk(at, body, length, length)
            elif opcode == MESSAGE:
                item = self._message(buf, body, stop, at)
                end.messages += 1
                yield item
            elif opcode == SCHEMA:
                self._schema(_Cursor(buf, body, stop, 0))
            elif opcode == CHANNEL:
                self._channel(_Cursor(buf, body, stop, 0))
            elif opcode == METADATA:
                c = _Cursor(buf, body, stop, 0)
                name = c.string()
                self.metadata[name] = c.string_map()
            elif opcode == HEADER:
                c = _Cursor(buf, body, stop, 0)
                self.profile, self.library = c.string(), c.string()
            elif opcode == DATA_END:
                end.complete = True
            elif opcode == FOOTER:
                end.complete = end.footer = True
                closing = bytes(buf[stop:min(stop + 8, data_end)])
                if closing != MAGIC:
                    if stop + 8 <= data_end or not MAGIC.startswith(closing):
                        raise CorruptMcap(stop, "the Footer is not followed by the closing "
                                                "magic bytes")
                    end.footer = False  # the closing magic is cut
                end.offset = min(stop + 8, size)
                end.trailing = max(size - (stop + 8), 0)
                return
            pos = stop


def _last_nonzero(buf, floor: int) -> int:
    """One past the last byte that is not zero (at least ``floor``)."""
    hi = len(buf)
    while hi > floor:
        lo = max(floor, hi - 65536)
        kept = bytes(buf[lo:hi]).rstrip(b"\0")
        if kept:
            return lo + len(kept)
        hi = lo
    return floor
