"""An `mcap.writer.Writer` whose messages and chunk closes cost a fraction of the library's.

The library's `add_message` builds a `Message` record object and writes it field by field
through `RecordBuilder` (a struct call and a buffer write each, then a seek back to fill in
the length), updating the chunk's message index and the statistics per message. Closing a
chunk (`Writer.__finalize_chunk`) makes a new zstd context, copies the compressed chunk
through a `RecordBuilder`, writes each message index field by field and flushes three times.

Here a message is one struct call and two buffer writes, its chunk's start and end time are
updated once per group of one log time, and the statistics once per chunk; a chunk is
compressed from its buffer in place (`zstandard.compress`, level 3, as the library), and its
record and all its message indexes go to the stream in one write. The zstd context is made
anew per chunk, as the library does: a reused `ZstdCompressor` gives the same bytes but was
about a fifth slower amid a run's other work (probably its tables are cold by then, where a
new context zeroes its own just before use). The file is byte for byte the one the library writes
(tests/test_mcap_writer.py checks it): this mirrors mcap 1.6.0 (`Writer.__finalize_chunk`,
`Chunk.write`, `MessageIndex.write`, `ChunkIndex`), reaching into the library's private
(name-mangled) writer state. Schemas, channels, metadata, attachments, the summary and
footer stay the library's.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from typing import Any

import zstandard
from mcap.opcode import Opcode
from mcap.records import ChunkIndex
from mcap.writer import CompressionType, IndexType, Writer

# opcode, record length, channel id, sequence, log time, publish time; then the data.
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_FIELDS_LEN = _MESSAGE_HEAD.size - 9  # the record length counts all but opcode+length
_OPCODE_MESSAGE = int(Opcode.MESSAGE)
_OPCODE_INDEX = int(Opcode.MESSAGE_INDEX)
_OPCODE_CHUNK = int(Opcode.CHUNK)
_INDEX_HEAD_LEN = 15  # opcode, record length, channel id, byte length of the pairs
_COMPRESSION_NAMES = {CompressionType.ZSTD: "zstd", CompressionType.NONE: ""}


class ChunkedWriter(Writer):
    """A chunked MCAP writer (the library's `Writer`) with fast messages and chunk closes;
    zstd or no compression."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # The library keeps these private; all live as long as the writer.
        chunk_builder = self._Writer__chunk_builder  # type: ignore[attr-defined]
        if chunk_builder is None:
            raise ValueError("ChunkedWriter writes chunks: use_chunking must stay True")
        compression = self._Writer__compression  # type: ignore[attr-defined]
        if compression not in _COMPRESSION_NAMES:
            raise ValueError(f"ChunkedWriter compresses with zstd or not at all, not {compression}")
        self._statistics = self._Writer__statistics  # type: ignore[attr-defined]
        self._stream = self._Writer__stream  # type: ignore[attr-defined]
        self._chunk_indexes: list[ChunkIndex] = self._Writer__chunk_indices  # type: ignore[attr-defined]
        self._max_chunk_bytes: int = self._Writer__chunk_size  # type: ignore[attr-defined]
        self._crcs: bool = self._Writer__enable_crcs  # type: ignore[attr-defined]
        self._data_crcs: bool = self._Writer__enable_data_crcs  # type: ignore[attr-defined]
        index_types = self._Writer__index_types  # type: ignore[attr-defined]
        self._write_indexes = bool(index_types & IndexType.MESSAGE)
        # The open chunk: the builder's buffer, kept across chunks (the library writes the
        # schemas and channels registered mid-chunk into it too), the (log time, offset) pairs
        # of each channel's messages in it, flat and in first-message order, and its times.
        self._buffer = chunk_builder.record_writer._buffer
        self._indexes: dict[int, list[int]] = {}
        self._start_time = self._end_time = 0
        self._compression = _COMPRESSION_NAMES[compression]
        self._compress = zstandard.compress if compression is CompressionType.ZSTD else None
        name = self._compression.encode()
        # opcode, record length, start and end time, uncompressed size and crc, compression;
        # then the compressed length and data.
        self._chunk_head = struct.Struct(f"<BQQQQII{len(name)}sQ")
        self._chunk_name = name

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """Append a Message record to the open chunk, as `Writer.add_message` does."""
        self.add_messages(log_time, publish_time, ((channel_id, data),), {channel_id: sequence})

    def add_messages(
        self,
        log_time: int,
        publish_time: int,
        records: Sequence[tuple[int, bytes]],
        sequences: dict[int, int],
    ) -> None:
        """Append Message records (channel id, data) of one log and publish time, in order,
        each numbered from sequences[channel id], which is advanced: `Writer.add_message`
        for each, but the chunk's times are updated once and the statistics at its close."""
        if not records:
            return
        indexes = self._indexes
        if not indexes:
            self._start_time = self._end_time = log_time
        elif log_time < self._start_time:
            self._start_time = log_time
        elif log_time > self._end_time:
            self._end_time = log_time
        buffer, pack, limit = self._buffer, _MESSAGE_HEAD.pack, self._max_chunk_bytes
        write = buffer.write
        offset = buffer.tell()
        for channel_id, data in records:
            sequence = sequences[channel_id]
            sequences[channel_id] = sequence + 1
            index = indexes.get(channel_id)
            if index is None:
                index = indexes[channel_id] = []
            index += (log_time, offset)
            length = _MESSAGE_FIELDS_LEN + len(data)
            write(pack(_OPCODE_MESSAGE, length, channel_id, sequence, log_time, publish_time))
            write(data)
            offset += 9 + length
            if offset > limit:  # as the library, which checks after every message
                self.close_chunk()
                self._start_time = self._end_time = log_time  # for the group's rest, if any
                offset = buffer.tell()

    def close_chunk(self) -> None:
        """Write the open chunk and its message indexes now (a no-op if it has no messages).

        The library closes a chunk only when it outgrows chunk_size or on `flush`/`finish`.
        """
        self._Writer__finalize_chunk()

    def _Writer__finalize_chunk(self) -> None:  # the library's private method, replaced
        """`Writer.__finalize_chunk` (which `flush`, `finish` and a chunk that outgrows
        chunk_size call): the same records and bookkeeping, fewer copies and writes."""
        indexes = self._indexes
        if not indexes:
            return
        stream, buffer = self._stream, self._buffer
        chunk_start = stream.tell()  # the library's record builder is empty between calls
        with buffer.getbuffer() as chunk_data:
            size = len(chunk_data)
            crc = zlib.crc32(chunk_data) if self._crcs else 0
            data = chunk_data if self._compress is None else self._compress(chunk_data)
            compressed_size = len(data)
            head = self._chunk_head.pack(
                _OPCODE_CHUNK,
                self._chunk_head.size - 9 + compressed_size,
                self._start_time,
                self._end_time,
                size,
                crc,
                len(self._chunk_name),
                self._chunk_name,
                compressed_size,
            )
            chunk_length = len(head) + compressed_size
            offsets, indexes_data = self._pack_message_indexes(chunk_start + chunk_length)
            # One write, so one system call for the lot (and one copy of the compressed data).
            written = b"".join((head, data, indexes_data))
        stream.write(written)
        if self._data_crcs:
            crc = self._Writer__data_section_crc  # type: ignore[attr-defined]
            self._Writer__data_section_crc = zlib.crc32(written, crc)
        buffer.seek(0)
        buffer.truncate()
        self._count_chunk()
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=self._start_time,
                message_end_time=self._end_time,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=len(indexes_data),
                compression=self._compression,
                compressed_size=compressed_size,
                uncompressed_size=size,
            )
        )
        indexes.clear()

    def _pack_message_indexes(self, start: int) -> tuple[dict[int, int], bytes]:
        """The open chunk's message index records (one per channel, in the order of their
        first message) to be written from stream offset start, if any are written at all,
        and their offsets by channel id."""
        if not self._write_indexes:
            return {}, b""
        offsets, records, position = {}, [], start
        for channel_id, pairs in self._indexes.items():
            pairs_length = 8 * len(pairs)
            offsets[channel_id] = position
            records.append(
                struct.pack(
                    f"<BQHI{len(pairs)}Q",
                    _OPCODE_INDEX,
                    _INDEX_HEAD_LEN - 9 + pairs_length,
                    channel_id,
                    pairs_length,
                    *pairs,
                )
            )
            position += _INDEX_HEAD_LEN + pairs_length
        return offsets, b"".join(records)

    def _count_chunk(self) -> None:
        """Add the open chunk's messages to the file's statistics, as the library's
        `add_message` would have message by message."""
        stats, counts, messages = self._statistics, self._statistics.channel_message_counts, 0
        for channel_id, pairs in self._indexes.items():
            counts[channel_id] += len(pairs) // 2
            messages += len(pairs) // 2
        if stats.message_count == 0 or self._start_time < stats.message_start_time:
            stats.message_start_time = self._start_time
        stats.message_end_time = max(stats.message_end_time, self._end_time)
        stats.message_count += messages
        stats.chunk_count += 1
