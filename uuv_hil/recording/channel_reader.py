"""Read only some topics of a finalised MCAP log, skipping the other records unparsed.

The mcap reader parses every record of every chunk in Python, although a replay needs
a few topics and the /mavlink/* frames are a third of the records. This reader uses the
summary's chunk indexes and, per chunk, the MessageIndex records (each channel's message
offsets inside the uncompressed chunk): each chunk is read and decompressed once, its CRC
checked, and only the wanted Message records are unpacked. A file whose chunks lack
message indexes (or that has no chunks) is read with the mcap reader instead.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Collection, Iterator
from typing import IO, Any

import lz4.frame
import zstandard
from mcap.exceptions import DecoderNotFoundError, McapError, UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, ChunkIndex
from mcap.summary import Summary
from mcap_protobuf.decoder import DecoderFactory

# Every record starts with its opcode (u8) and the length of what follows (u64); then:
_PREFIX_SIZE = 9
# Chunk: message start and end time, uncompressed size, uncompressed CRC, compression length
# (the compression name, the u64 length of the compressed records and those follow).
_CHUNK = struct.Struct("<BQQQQII")
_U64 = struct.Struct("<Q")
# MessageIndex: channel id, byte length of its (log time u64, offset u64) entries.
_MESSAGE_INDEX = struct.Struct("<BQHI")
_ENTRY = struct.Struct("<QQ")
# Message: channel id, sequence, log time, publish time; the payload is the rest.
_MESSAGE = struct.Struct("<BQHIQQ")


class ChunkCrcError(McapError):
    """A chunk's uncompressed records do not match the CRC stored in it."""


def is_message_indexed(summary: Summary) -> bool:
    """Whether every chunk lists message indexes.

    Writers leave out chunks without messages, so a chunk listing none was written with
    message indexes turned off; the mcap reader then scans all of its records.
    """
    return bool(summary.chunk_indexes) and all(
        c.message_index_offsets for c in summary.chunk_indexes
    )


def iter_topic_messages(
    stream: IO[bytes], summary: Summary, topics: Collection[str]
) -> Iterator[tuple[int, int, bytes]]:
    """(channel id, log time, payload) of the messages on topics, in file order.

    The summary must be message-indexed (`is_message_indexed`). Raises McapError for a
    chunk whose CRC, record framing or index does not hold, struct.error for a truncated one.
    """
    wanted = {cid for cid, c in summary.channels.items() if c.topic in topics}
    zstd = zstandard.ZstdDecompressor()  # one for all chunks: a new one costs a third more
    for index in summary.chunk_indexes:
        channels = wanted.intersection(index.message_index_offsets)
        if channels:
            yield from _chunk_messages(stream, index, channels, zstd)


def _chunk_messages(
    stream: IO[bytes], index: ChunkIndex, channels: set[int], zstd: zstandard.ZstdDecompressor
) -> list[tuple[int, int, bytes]]:
    """The messages of channels in one chunk, in the order of their records."""
    stream.seek(index.chunk_start_offset)
    raw = stream.read(index.chunk_length + index.message_index_length)
    records = _chunk_records(raw, index, zstd)
    offsets: list[int] = []
    for channel in channels:
        start = index.message_index_offsets[channel] - index.chunk_start_offset
        opcode, _, channel_id, length = _MESSAGE_INDEX.unpack_from(raw, start)
        first = start + _MESSAGE_INDEX.size
        if opcode != Opcode.MESSAGE_INDEX or channel_id != channel or first + length > len(raw):
            raise McapError(f"no message index of channel {channel} at offset {start}")
        offsets += [offset for _, offset in _ENTRY.iter_unpack(raw[first : first + length])]
    messages = []
    for offset in sorted(offsets):
        opcode, length, channel_id, _, log_time, _ = _MESSAGE.unpack_from(records, offset)
        end = offset + _PREFIX_SIZE + length
        if opcode != Opcode.MESSAGE or channel_id not in channels or end > len(records):
            raise McapError(f"no message record at offset {offset} of a chunk")
        messages.append((channel_id, log_time, records[offset + _MESSAGE.size : end]))
    return messages


def _chunk_records(raw: bytes, index: ChunkIndex, zstd: zstandard.ZstdDecompressor) -> bytes:
    """The uncompressed records of the chunk that raw starts with, CRC-checked."""
    opcode, _, _, _, size, crc, name_length = _CHUNK.unpack_from(raw)
    if opcode != Opcode.CHUNK:
        raise McapError(f"no chunk record at offset {index.chunk_start_offset}")
    name_end = _CHUNK.size + name_length
    compression = raw[_CHUNK.size : name_end].decode()
    (data_length,) = _U64.unpack_from(raw, name_end)
    data = raw[name_end + _U64.size : name_end + _U64.size + data_length]
    if compression == "zstd":
        records = zstd.decompress(data, size)
    elif compression == "lz4":
        records = lz4.frame.decompress(data)
    elif not compression:
        records = data
    else:
        raise UnsupportedCompressionError(compression)
    if len(records) != size:
        raise McapError(f"chunk at offset {index.chunk_start_offset} is {len(records)} bytes")
    if crc and zlib.crc32(records) != crc:
        raise ChunkCrcError(f"chunk at offset {index.chunk_start_offset} fails its CRC")
    return records


def iter_decoded(
    reader: SeekingReader, stream: IO[bytes], topics: Collection[str]
) -> Iterator[tuple[Channel, int, Any]]:
    """(channel, log time, decoded protobuf) of the messages on topics, in file order.

    stream: the file of reader, at any position. The same messages as
    `reader.iter_decoded_messages(topics, log_time_order=False)`, read through the message
    indexes when the file has them.
    """
    summary = reader.get_summary()
    if summary is None or not is_message_indexed(summary):
        for _, channel, message, proto in reader.iter_decoded_messages(
            topics=list(topics), log_time_order=False
        ):
            yield channel, message.log_time, proto
        return
    factory = DecoderFactory()
    decoders: dict[int, Callable[[bytes], Any]] = {}
    for channel_id, log_time, data in iter_topic_messages(stream, summary, topics):
        channel = summary.channels[channel_id]
        if channel_id not in decoders:
            schema = summary.schemas.get(channel.schema_id)
            decoder = factory.decoder_for(channel.message_encoding, schema)
            if decoder is None:
                raise DecoderNotFoundError(f"no protobuf decoder for channel {channel.topic}")
            decoders[channel_id] = decoder
        yield channel, log_time, decoders[channel_id](data)
