"""Whole topics at once: CDR messages as numpy columns, MCAP chunks written and read without an object per message.

A topic whose messages share one layout (the same sequence lengths and strings, as a robot's joint
states do) is a byte matrix with one row per message in which every numeric field sits in the same
columns. The layout is found by walking one message along its type's field definitions (the rosbags
type store, with the alignment rules of rosbags' CDR code); every field is then a slice of the
matrix. `ChunkedWriter` writes, for whole topics, the bytes `mcap.writer.Writer` writes when it is
given the same messages one by one (ZSTD chunks of 1 MiB, message indexes, the summary), and
`scan_mcap` reads a file's chunks into such matrices, checking the chunk CRCs.

Whatever these functions do not cover (a layout that changes within a topic, big-endian CDR,
sequences of messages, stamps out of order, an odd record) makes them return None, and the caller
takes the message-by-message path, so that results and error messages stay those of rosbags.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np

SIZES = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2, "int32": 4, "uint32": 4,
         "float32": 4, "int64": 8, "uint64": 8, "float64": 8}
DTYPES = {"bool": "u1", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1", "int16": "<i2", "uint16": "<u2",
          "int32": "<i4", "uint32": "<u4", "float32": "<f4", "int64": "<i8", "uint64": "<u8", "float64": "<f8"}
MAGIC = b"\x89MCAP0\r\n"
CHUNK_SIZE = 1024 * 1024  # bytes: mcap.writer.Writer's default
_MESSAGE_HEAD = 31  # opcode, record length, channel id, sequence, log time, publish time


@dataclass(frozen=True)
class Leaf:
    """One numeric field of a message: its base type, first byte (from the start of the message) and count."""

    kind: str
    offset: int
    count: int
    sequence: bool

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(DTYPES[self.kind])


@dataclass
class Layout:
    """Where a message's fields lie; ``fixed`` holds the byte ranges (length words, strings) that fix the layout."""

    size: int
    leaves: dict[str, Leaf] = field(default_factory=dict)
    strings: dict[str, str] = field(default_factory=dict)
    fixed: list[tuple[int, int]] = field(default_factory=list)


def layout(store, msgtype: str, raw: bytes | memoryview) -> Layout | None:
    """The layout of one little-endian CDR message of ``msgtype``, or None where it is not a flat one."""
    from rosbags.typesys.store import Nodetype

    raw = bytes(raw)
    if len(raw) < 4 or raw[:2] != b"\x00\x01":
        return None
    found = Layout(size=len(raw), fixed=[(0, 2)])
    pos = 0  # from the start of the payload, after the 4 bytes of encapsulation: CDR aligns from there

    def need(n: int) -> None:
        if pos + 4 + n > len(raw):
            raise IndexError

    def count() -> int:
        nonlocal pos
        pos = (pos + 3) & -4
        need(4)
        found.fixed.append((pos + 4, pos + 8))
        value = struct.unpack_from("<I", raw, pos + 4)[0]
        pos += 4
        return value

    def string(path: str) -> None:
        nonlocal pos
        size = count()
        need(size)
        if size < 1 or raw[pos + 4 + size - 1] != 0:
            raise ValueError(path)
        found.fixed.append((pos + 4, pos + 4 + size))
        found.strings[path] = raw[pos + 4 : pos + 4 + size - 1].decode()
        pos += size

    def block(path: str, kind: str, n: int, sequence: bool) -> None:
        nonlocal pos
        if n:
            pos = (pos + SIZES[kind] - 1) & -SIZES[kind]
        need(n * SIZES[kind])
        found.leaves[path] = Leaf(kind, pos + 4, n, sequence)
        pos += n * SIZES[kind]

    def visit(typename: str, prefix: str) -> None:
        for name, (node, desc) in store.fielddefs[typename][1]:
            path = prefix + name
            if node == Nodetype.NAME:
                visit(desc, path + ".")
            elif node == Nodetype.BASE:
                string(path) if desc[0] == "string" else block(path, desc[0], 1, False)
            else:
                inner, length = desc
                n = length if node == Nodetype.ARRAY else count()
                if inner[0] == Nodetype.NAME:
                    if node != Nodetype.ARRAY:
                        raise ValueError(path)  # a sequence of messages: left to rosbags
                    for k in range(n):
                        visit(inner[1], f"{path}[{k}].")
                elif inner[1][0] == "string":
                    for k in range(n):
                        string(f"{path}[{k}]")
                else:
                    block(path, inner[1][0], n, True)

    try:
        visit(msgtype, "")
    except (IndexError, ValueError, KeyError, UnicodeDecodeError, struct.error):
        return None
    if pos + 4 + 3 < len(raw):  # rosbags' size check
        return None
    merged: list[tuple[int, int]] = []
    for start, end in found.fixed:
        if merged and merged[-1][1] >= start:
            merged[-1] = (merged[-1][0], max(end, merged[-1][1]))
        else:
            merged.append((start, end))
    found.fixed = merged
    return found


def same_layout(found: Layout, matrix: np.ndarray, reference: bytes | None = None) -> bool:
    """Whether every row of ``matrix`` (one message per row) has the layout ``found`` of ``reference`` (row 0)."""
    if matrix.ndim != 2 or matrix.shape[1] != found.size:
        return False
    first = np.frombuffer(reference, np.uint8) if reference is not None else matrix[0]
    return all(np.array_equal(matrix[:, a:b], np.broadcast_to(first[a:b], (matrix.shape[0], b - a)))
               for a, b in found.fixed)


def columns(found: Layout, matrix: np.ndarray) -> dict[str, np.ndarray]:
    """Every numeric field of the messages in ``matrix``: shape (n,) for scalars, (n, count) for sequences."""
    out = {}
    for path, leaf in found.leaves.items():
        nbytes = leaf.count * leaf.dtype.itemsize
        block = np.ascontiguousarray(matrix[:, leaf.offset : leaf.offset + nbytes]).view(leaf.dtype)
        out[path] = block.reshape(len(matrix), leaf.count) if leaf.sequence else block.reshape(len(matrix))
    return out


def fits(found: Layout, values: dict[str, np.ndarray], n: int) -> bool:
    """Whether ``values`` (field -> n messages' values) fill fields of ``found``, each value representable in its
    field's type (rosbags refuses, message by message, what is not)."""
    for path, value in values.items():
        leaf = found.leaves.get(path)
        value = np.asarray(value)
        if leaf is None or value.shape != ((n, leaf.count) if leaf.sequence else (n,)):
            return False
        if leaf.kind != "bool" and leaf.dtype.kind in "iu" and not (
            value.dtype.kind in "iub" and np.array_equal(value.astype(leaf.dtype), value)
        ):
            return False
    return True


def encode(found: Layout, template: bytes, values: dict[str, np.ndarray], lo: int, hi: int) -> np.ndarray:
    """Rows ``lo:hi`` of a topic: ``template`` (message 0, serialised) with ``values`` (field -> all rows, checked by
    `fits`) put in."""
    matrix = np.tile(np.frombuffer(template, np.uint8), (hi - lo, 1))
    for path, value in values.items():
        leaf = found.leaves[path]
        part = np.asarray(value[lo:hi])
        cast = (part != 0).astype(np.uint8) if leaf.kind == "bool" else part.astype(leaf.dtype)
        nbytes = leaf.count * leaf.dtype.itemsize
        matrix[:, leaf.offset : leaf.offset + nbytes] = np.ascontiguousarray(cast).view(np.uint8).reshape(hi - lo, -1)
    return matrix


# ----------------------------------------------------------------- writing
@dataclass
class Topic:
    """One channel's messages for `ChunkedWriter.write`: ``rows(lo, hi)`` gives messages lo:hi as a byte matrix."""

    channel_id: int
    size: int
    rows: object  # Callable[[int, int], np.ndarray]


class ChunkedWriter:
    """The file `mcap.writer.Writer` (ZSTD, default options) writes, with messages given as whole topics.

    Call `start`, `register_schema` / `register_channel`, then `write` once with the stamps and topics
    (messages interleaved sample by sample, in topic order) and the metadata record.
    """

    def __init__(self, stream: BinaryIO, chunk_size: int = CHUNK_SIZE) -> None:
        from mcap.data_stream import RecordBuilder

        self._stream = stream
        self._chunk_size = chunk_size
        self._builder = RecordBuilder()
        self._prefix = RecordBuilder()  # schema and channel records: the first chunk starts with them
        self._schemas: list = []
        self._channels: list = []
        self._chunk_indexes: list = []
        self._metadata_indexes: list = []

    def _flush(self) -> None:
        self._stream.write(self._builder.end())

    def start(self, profile: str, library: str) -> None:
        from mcap.records import Header

        self._stream.write(MAGIC)
        Header(profile, library).write(self._builder)
        self._flush()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        from mcap.records import Schema

        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        schema.write(self._prefix)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]) -> int:
        from mcap.records import Channel

        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=metadata)
        self._channels.append(channel)
        channel.write(self._prefix)
        return channel.id

    def write(self, stamps: np.ndarray, topics: list[Topic], metadata: tuple[str, dict[str, str]]) -> None:
        """All messages (one per topic per stamp, log and publish time the stamp), the metadata record, the summary."""
        stamps = np.asarray(stamps, dtype=np.uint64)
        k, n = len(topics), len(stamps)
        sizes = np.array([_MESSAGE_HEAD + t.size for t in topics], dtype=np.int64)
        ends = np.cumsum(sizes)
        per_sample = int(ends[-1])
        dtype = np.dtype([item for i, t in enumerate(topics) for item in (
            (f"o{i}", "u1"), (f"n{i}", "<u8"), (f"c{i}", "<u2"), (f"s{i}", "<u4"), (f"l{i}", "<u8"),
            (f"p{i}", "<u8"), (f"d{i}", "u1", (t.size,)))])
        prefix = self._prefix.end()
        total, first, start = n * k, 0, 0  # messages; the chunk's first message; its byte offset in the stream
        counts = {t.channel_id: n for t in topics}
        last = None
        while first < total:
            threshold = start + self._chunk_size - len(prefix)  # mcap closes a chunk once it holds more bytes
            sample, rest = divmod(threshold, per_sample)
            index = int(np.searchsorted(ends, rest, side="right"))
            end = max(sample * k + index, first) if sample < n else total
            if end >= total:
                last = (first, total - 1, start, prefix)
                break
            self._chunk(first, end, start, prefix, stamps, topics, dtype, sizes, ends, per_sample)
            first, start, prefix = end + 1, (end // k) * per_sample + int(ends[end % k]), b""
        from mcap.records import DataEnd, Metadata, MetadataIndex

        name, data = metadata
        offset = self._stream.tell()
        Metadata(name=name, metadata=data).write(self._builder)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._builder.count, name=name))
        self._flush()
        if last is not None:
            self._chunk(*last, stamps, topics, dtype, sizes, ends, per_sample)
        DataEnd(0).write(self._builder)
        self._flush()
        self._summary(counts, int(stamps.min()) if n else 0, int(stamps.max()) if n else 0, total)

    def _chunk(self, first, end, start, prefix, stamps, topics, dtype, sizes, ends, per_sample) -> None:
        """One chunk of messages ``first..end`` (inclusive), its message indexes and its chunk index."""
        import zstandard
        from mcap.records import Chunk, ChunkIndex

        k = len(topics)
        s0, s1 = first // k, end // k
        rows = np.zeros(s1 - s0 + 1, dtype)
        for i, topic in enumerate(topics):
            rows[f"o{i}"] = 0x05
            rows[f"n{i}"] = sizes[i] - 9
            rows[f"c{i}"] = topic.channel_id
            rows[f"l{i}"] = rows[f"p{i}"] = stamps[s0 : s1 + 1]
            rows[f"d{i}"] = topic.rows(s0, s1 + 1)
        lo = int(ends[first % k] - sizes[first % k])
        hi = (s1 - s0) * per_sample + int(ends[end % k])
        data = prefix + rows.tobytes()[lo:hi]
        times = stamps[s0 : s1 + 1]
        compressed = zstandard.compress(data)
        chunk = Chunk(compression="zstd", data=compressed, message_start_time=int(times.min()),
                      message_end_time=int(times.max()), uncompressed_crc=zlib.crc32(data),
                      uncompressed_size=len(data))
        self._flush()
        chunk_start = self._stream.tell()
        chunk.write(self._builder)
        index = ChunkIndex(message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
                           chunk_start_offset=chunk_start, chunk_length=self._builder.count,
                           message_index_offsets={}, message_index_length=0, compression="zstd",
                           compressed_size=len(compressed), uncompressed_size=len(data))
        self._flush()
        index_start = self._stream.tell()
        pieces, length = [], 0
        for i in [(first % k + j) % k for j in range(min(k, end - first + 1))]:  # in the order mcap meets them
            samples = np.arange(s0 + (i < first % k), s1 + 1 - (i > end % k))
            offsets = len(prefix) + (samples - s0) * per_sample + int(ends[i] - sizes[i]) - lo
            entries = np.empty((len(samples), 2), "<u8")
            entries[:, 0], entries[:, 1] = stamps[samples], offsets
            piece = struct.pack("<BQHI", 0x07, 6 + 16 * len(samples), topics[i].channel_id, 16 * len(samples))
            index.message_index_offsets[topics[i].channel_id] = index_start + length
            pieces += [piece, entries.tobytes()]
            length += len(piece) + 16 * len(samples)
        index.message_index_length = length
        self._stream.write(b"".join(pieces))
        self._chunk_indexes.append(index)

    def _summary(self, counts: dict[int, int], start_time: int, end_time: int, total: int) -> None:
        from mcap.data_stream import RecordBuilder
        from mcap.opcode import Opcode
        from mcap.records import Footer, Statistics, SummaryOffset

        summary_start = self._stream.tell()
        summary = RecordBuilder()
        offsets = []
        groups = ((Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                  (Opcode.STATISTICS, [Statistics(
                      message_count=total, schema_count=len(self._schemas), channel_count=len(self._channels),
                      attachment_count=0, metadata_count=len(self._metadata_indexes),
                      chunk_count=len(self._chunk_indexes), message_start_time=start_time,
                      message_end_time=end_time, channel_message_counts=counts)]),
                  (Opcode.CHUNK_INDEX, self._chunk_indexes), (Opcode.ATTACHMENT_INDEX, []),
                  (Opcode.METADATA_INDEX, self._metadata_indexes))
        for opcode, records in groups:
            group_start = summary.count
            for record in records:
                record.write(summary)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + group_start,
                                         group_length=summary.count - group_start))
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()
        crc = zlib.crc32(struct.pack("<BQQQ", 0x02, 20, summary_start, summary_offset_start), zlib.crc32(data))
        self._stream.write(data)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=crc).write(self._builder)
        self._flush()
        self._stream.write(MAGIC)


# ----------------------------------------------------------------- reading
class TopicColumns:
    """One topic's messages decoded chunk by chunk into numeric columns (no message kept as bytes or objects)."""

    def __init__(self, store, msgtype: str, expected: int | None = None) -> None:
        self.store, self.msgtype = store, msgtype
        self.layout: Layout | None = None
        self.reference: bytes | None = None
        self.parts: dict[str, list[np.ndarray]] = {}
        self.log_times: list[np.ndarray] = []
        self.expected = expected  # messages the file's index counts: columns allocated once, filled chunk by chunk
        self.filled = 0

    def add(self, log_times: np.ndarray, payloads: np.ndarray) -> None:
        if self.layout is None:
            self.reference = bytes(payloads[0])
            self.layout = layout(self.store, self.msgtype, self.reference)
            if self.layout is None:
                raise _Unusual
        if not same_layout(self.layout, payloads, self.reference):
            raise _Unusual
        n = len(payloads)
        if self.expected is not None and self.filled + n > self.expected:  # more than counted: collect parts
            self.parts = {path: [whole[: self.filled]] for path, [whole] in self.parts.items()}
            self.expected = None
        for path, values in columns(self.layout, payloads).items():
            if self.expected is None:
                self.parts.setdefault(path, []).append(values)
                continue
            if path not in self.parts:
                self.parts[path] = [np.empty((self.expected, *values.shape[1:]), values.dtype)]
            self.parts[path][0][self.filled : self.filled + n] = values
        self.filled += n
        self.log_times.append(log_times)

    @property
    def strings(self) -> dict[str, str]:
        return self.layout.strings if self.layout is not None else {}

    def column(self, path: str) -> np.ndarray:
        """All messages' values of one field, in file order."""
        parts = self.parts[path]
        if self.expected is not None:
            return parts[0][: self.filled]
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def times(self) -> np.ndarray:
        return np.concatenate(self.log_times) if self.log_times else np.zeros(0, np.int64)

    def __len__(self) -> int:
        return sum(len(t) for t in self.log_times)


def scan_mcap(path, topics: dict[str, TopicColumns]) -> bool:
    """Decode ``topics`` (topic -> `TopicColumns` of its type) of an MCAP file, the chunk CRCs checked.

    False where the file needs the message-by-message reader: records out of the usual layout, a
    topic on several channels or of another type, a topic's messages of several layouts, log times of
    a topic that do not increase, or anything damaged (the other reader then names the damage).
    """
    try:
        with open(path, "rb") as stream:
            _scan(stream, topics)
    except Exception:  # damage of any kind (zstd, lz4, struct, mcap errors): the other reader names it
        return False
    return True


class _Unusual(Exception):
    pass


def _scan(stream: BinaryIO, topics: dict[str, TopicColumns]) -> None:
    import zstandard
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Schema

    if stream.read(8) != MAGIC:
        raise _Unusual
    crc = zlib.crc32(MAGIC)
    schemas: dict[int, str] = {}
    channels: dict[int, str] = {}
    wanted: dict[int, TopicColumns] = {}

    def record(opcode: int, content: bytes) -> None:
        if opcode == 0x03:
            schema = Schema.read(ReadDataStream(_Bytes(content)))
            schemas[schema.id] = schema.name
            return
        channel = Channel.read(ReadDataStream(_Bytes(content)))
        if channel.id in channels or channel.topic in channels.values():
            if channels.get(channel.id) != channel.topic:
                raise _Unusual  # a second channel on a topic, or an id reused
            return
        channels[channel.id] = channel.topic
        if channel.topic in topics:
            if channel.message_encoding != "cdr" or schemas.get(channel.schema_id) != topics[channel.topic].msgtype:
                raise _Unusual
            wanted[channel.id] = topics[channel.topic]

    while True:
        head = stream.read(9)
        if len(head) < 9:
            raise _Unusual
        opcode, length = struct.unpack("<BQ", head)
        content = stream.read(length)
        if len(content) != length:
            raise _Unusual
        if opcode == 0x0F:  # data end: the CRC of everything before it, where the writer kept one
            if length < 4 or (struct.unpack_from("<I", content)[0] not in (0, crc)):
                raise _Unusual
            break
        crc = zlib.crc32(content, zlib.crc32(head, crc))
        if opcode == 0x06:
            start, end, size, chunk_crc, clen = struct.unpack_from("<QQQII", content)
            compression = content[32 : 32 + clen].decode()
            (dlen,) = struct.unpack_from("<Q", content, 32 + clen)
            data = content[40 + clen : 40 + clen + dlen]
            if len(data) != dlen:
                raise _Unusual
            if compression == "zstd":
                data = zstandard.decompress(data, size)
            elif compression == "lz4":
                import lz4.frame

                data = lz4.frame.decompress(data)
            elif compression:
                raise _Unusual
            if len(data) != size or (chunk_crc and zlib.crc32(data) != chunk_crc):
                raise _Unusual
            _chunk_messages(data, record, wanted)
        elif opcode in (0x03, 0x04):
            record(opcode, content)
        elif opcode not in (0x01, 0x07, 0x09, 0x0C):  # messages outside chunks, unknown records: the other reader's
            raise _Unusual
    for decoder in topics.values():
        times = decoder.times()
        if times.size and not np.all(np.diff(times) > 0):
            raise _Unusual  # readers sort by log time; ties and reorderings are theirs to resolve


def _chunk_messages(data: bytes, record, wanted: dict[int, TopicColumns]) -> None:
    """The message records of one decompressed chunk, decoded per channel."""
    starts: dict[int, list[int]] = {}
    sizes: dict[int, int] = {}
    pos, total = 0, len(data)
    unpack = struct.unpack_from
    while pos < total:
        opcode, length = unpack("<BQ", data, pos)
        body = pos + 9
        if body + length > total:
            raise _Unusual
        if opcode == 0x05:
            if length < 26:
                raise _Unusual
            (channel_id,) = unpack("<H", data, body)
            if channel_id in wanted:
                if sizes.setdefault(channel_id, length) != length:
                    raise _Unusual
                starts.setdefault(channel_id, []).append(body)
        elif opcode in (0x03, 0x04):
            record(opcode, data[body : body + length])
        else:
            raise _Unusual
        pos = body + length
    buffer = np.frombuffer(data, np.uint8)
    for channel_id, where in starts.items():
        rows = np.lib.stride_tricks.sliding_window_view(buffer, sizes[channel_id])[np.asarray(where)]  # copies
        wanted[channel_id].add(rows[:, 6:14].copy().view("<u8").reshape(-1).astype(np.int64), rows[:, 22:])


class _Bytes:
    """A minimal readable stream over bytes for mcap's record readers."""

    def __init__(self, data: bytes) -> None:
        self._data, self._pos = data, 0

    def read(self, n: int) -> bytes:
        out = self._data[self._pos : self._pos + n]
        if len(out) != n:
            raise _Unusual
        self._pos += n
        return out
