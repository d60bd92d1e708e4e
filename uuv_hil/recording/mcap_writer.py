"""An `mcap.writer.Writer` whose `add_message` costs one struct call instead of a dozen.

The library's `add_message` builds a `Message` record object, writes it field by field
through `RecordBuilder` (a struct call and a buffer write each, then a seek back to fill in
the length) and updates the chunk's message index and the statistics in `ChunkBuilder`.
Here the record's fixed part is packed at once and the same bookkeeping is done inline, and
a chunk's message indexes are packed at once when it closes; the file is byte for byte the
one the library writes (tests/test_mcap_writer.py checks it). Everything else (chunk
compression, chunk index, summary, footer) is the library's.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from itertools import chain
from typing import Any

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

# opcode, record length, channel id, sequence, log time, publish time; then the data.
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_FIELDS_LEN = _MESSAGE_HEAD.size - 9  # the record length counts all but opcode+length
_HEAD_PACK = _MESSAGE_HEAD.pack
_OPCODE_MESSAGE = int(Opcode.MESSAGE)
# opcode, record length, channel id, byte length of the (log time, offset) pairs; then those.
_INDEX_HEAD = struct.Struct("<BQHI")
_INDEX_FIELDS_LEN = _INDEX_HEAD.size - 9
_OPCODE_INDEX = int(Opcode.MESSAGE_INDEX)


class _PackedMessageIndex(MessageIndex):
    """A chunk's message index of one channel, written with one struct call.

    `MessageIndex.write` makes two calls per message; a chunk holds thousands.
    """

    def write(self, stream: RecordBuilder) -> None:
        pairs = len(self.records) * 16
        head = _INDEX_HEAD.pack(_OPCODE_INDEX, _INDEX_FIELDS_LEN + pairs, self.channel_id, pairs)
        body = struct.pack(f"<{2 * len(self.records)}Q", *chain.from_iterable(self.records))
        stream.write(head + body)


class ChunkedWriter(Writer):
    """A chunked MCAP writer (the library's `Writer`) with a fast `add_message`."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # The library keeps these private; both objects live as long as the writer.
        self._chunk = self._Writer__chunk_builder  # type: ignore[attr-defined]
        self._statistics = self._Writer__statistics  # type: ignore[attr-defined]
        if self._chunk is None:
            raise ValueError("ChunkedWriter writes chunks: use_chunking must stay True")
        self._max_chunk_bytes: int = self._Writer__chunk_size  # type: ignore[attr-defined]

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """Append a Message record to the open chunk, as `Writer.add_message` does."""
        self.add_messages(log_time, publish_time, ((channel_id, data, sequence),))

    def add_messages(
        self, log_time: int, publish_time: int, records: Sequence[tuple[int, bytes, int]]
    ) -> None:
        """Append Message records (channel id, data, sequence) of one log and publish time,
        in order: `Writer.add_message` for each, with the statistics updated once."""
        stats, chunk = self._statistics, self._chunk
        if stats.message_count == 0 or log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.message_count += len(records)
        counts, indices, pack = stats.channel_message_counts, chunk.message_indices, _HEAD_PACK
        for channel_id, data, sequence in records:
            counts[channel_id] += 1
            if chunk.num_messages == 0 or log_time < chunk.message_start_time:
                chunk.message_start_time = log_time
            if log_time > chunk.message_end_time:
                chunk.message_end_time = log_time
            # The chunk's RecordBuilder buffer (replaced at each chunk close): its properties
            # and write() are a Python call each, which is what this class saves.
            buffer = chunk.record_writer._buffer
            offset = buffer.tell()
            index = indices.get(channel_id)
            if index is None:
                index = indices[channel_id] = _PackedMessageIndex(channel_id, [])
            index.records.append((log_time, offset))
            chunk.num_messages += 1
            length = _MESSAGE_FIELDS_LEN + len(data)
            buffer.write(
                pack(_OPCODE_MESSAGE, length, channel_id, sequence, log_time, publish_time)
            )
            buffer.write(data)
            if buffer.tell() > self._max_chunk_bytes:
                self.close_chunk()
                indices = chunk.message_indices

    def close_chunk(self) -> None:
        """Write the open chunk and its message indexes now (a no-op if it has no messages).

        The library closes a chunk only when it outgrows chunk_size or on `flush`/`finish`.
        """
        self._Writer__finalize_chunk()  # type: ignore[attr-defined]
