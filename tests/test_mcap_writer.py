"""ChunkedWriter's fast messages and chunk closes write the file the mcap library's Writer
writes."""

from __future__ import annotations

import io
import random
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

from uuv_hil.recording import recorder
from uuv_hil.recording.mcap_writer import ChunkedWriter
from uuv_hil.recording.synthetic import write_synthetic_run


def write(writer_type: type[Writer], seed: int, **options: Any) -> bytes:
    """Several channels (one registered mid-chunk), messages of random sizes and times (some
    out of order, some in groups of one time), chunks closed early (as by the Recorder) and
    on outgrowing chunk_size (some mid-group), metadata and an attachment between chunks."""
    rng = random.Random(seed)
    out = io.BytesIO()
    writer = writer_type(out, chunk_size=4096, **options)
    writer.start(profile="", library="test")
    schema = writer.register_schema("s", "protobuf", b"schema")
    channels = [writer.register_channel(f"/t{i}", "protobuf", schema) for i in range(3)]
    sequences = dict.fromkeys(channels, 0)
    log_time = 1_000_000_000
    for i in range(1500):
        if i == 700:
            channels.append(writer.register_channel("/late", "protobuf", schema, {"k": "v"}))
            sequences[channels[-1]] = 0
        log_time += rng.choice((0, 0, 1, 1_000, 20_000_000, -5_000))
        publish_time = rng.getrandbits(63)
        batch = []  # every third, records of several channels at one time (Recorder._write)
        for channel in [rng.choice(channels), *(rng.sample(channels, 2) if i % 3 == 0 else ())]:
            batch.append((channel, rng.randbytes(rng.choice((0, 1, 40, 300, 5000)))))
        if isinstance(writer, ChunkedWriter) and len(batch) > 1:
            writer.add_messages(log_time, publish_time, batch, sequences)  # which it advances
        else:
            for channel, data in batch:
                writer.add_message(channel, log_time, data, publish_time, sequences[channel])
                sequences[channel] += 1
        if i % 250 == 249:  # a chunk closed early, as by the Recorder's flusher
            if isinstance(writer, ChunkedWriter):
                writer.close_chunk()
            else:
                writer.flush()
        if i % 400 == 399:
            writer.flush()
            writer.add_metadata(f"m{i}", {"i": str(i)})
            writer.add_attachment(i, log_time, f"a{i}", "text/plain", b"x" * i)
    writer.finish()
    return out.getvalue()


def messages(reader: SeekingReader | NonSeekingReader) -> list[tuple]:
    return [
        (c.topic, m.channel_id, m.log_time, m.publish_time, m.sequence, m.data)
        for _, c, m in reader.iter_messages(log_time_order=False)
    ]


def message_indexes(data: bytes) -> list[MessageIndex]:
    reader = StreamReader(io.BytesIO(data), skip_magic=False)
    return [r for r in reader.records if isinstance(r, MessageIndex)]


OPTIONS = [
    {"compression": CompressionType.ZSTD},  # the Recorder's
    {"compression": CompressionType.NONE},
    {"compression": CompressionType.ZSTD, "enable_data_crcs": True},
    {"compression": CompressionType.NONE, "enable_crcs": False},
    {"compression": CompressionType.ZSTD, "index_types": IndexType.ALL & ~IndexType.MESSAGE},
]


@pytest.mark.parametrize("options", OPTIONS, ids=lambda o: "-".join(map(str, o.values())))
@pytest.mark.parametrize("seed", [1, 2])
def test_the_fast_paths_write_the_same_bytes_as_the_library(seed, options) -> None:
    plain = write(Writer, seed, **options)
    fast = write(ChunkedWriter, seed, **options)
    assert fast == plain
    # And what the bytes mean to both readers, should the comparison above ever be relaxed:
    for reader_type in (SeekingReader, NonSeekingReader):
        fast_reader, plain_reader = reader_type(io.BytesIO(fast)), reader_type(io.BytesIO(plain))
        assert messages(fast_reader) == messages(plain_reader) != []
    summary = SeekingReader(io.BytesIO(fast)).get_summary()
    assert vars(summary) == vars(SeekingReader(io.BytesIO(plain)).get_summary())
    stats = summary.statistics
    assert stats.message_count == 2500 == sum(stats.channel_message_counts.values())
    assert stats.chunk_count == len(summary.chunk_indexes) > 10
    sizes = [c.uncompressed_size for c in summary.chunk_indexes]
    assert min(sizes) < 4096 < max(sizes)  # closed early, and on outgrowing chunk_size
    indexes = message_indexes(fast)
    assert indexes == message_indexes(plain)
    if options.get("index_types") is None:
        assert sum(len(i.records) for i in indexes) == 2500
        assert {i.channel_id for i in indexes} == set(stats.channel_message_counts) != set()


def test_chunked_writer_refuses_what_it_does_not_write() -> None:
    with pytest.raises(ValueError, match="use_chunking"):
        ChunkedWriter(io.BytesIO(), use_chunking=False)
    with pytest.raises(ValueError, match="zstd or not at all"):
        ChunkedWriter(io.BytesIO(), compression=CompressionType.LZ4)


class PlainWriter(Writer):
    """The library's Writer, with ChunkedWriter's two methods done as the library would."""

    def add_messages(self, log_time: int, publish_time: int, records, sequences) -> None:
        for channel, data in records:
            self.add_message(channel, log_time, data, publish_time, sequences[channel])
            sequences[channel] += 1

    def close_chunk(self) -> None:
        self.flush()


def test_a_recorder_log_reads_back_as_through_the_plain_add_message(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # No wall-time chunk closes, so both runs chunk alike; only publish times may differ.
    monkeypatch.setattr(recorder, "FLUSH_INTERVAL_S", 3600.0)

    def content(path: Path) -> tuple:
        data = path.read_bytes()
        reader = SeekingReader(io.BytesIO(data))
        summary = reader.get_summary()
        rows = [row[:3] + row[4:] for row in messages(reader)]  # all but publish_time
        stats = summary.statistics
        chunks = [(c.message_start_time, c.message_end_time) for c in summary.chunk_indexes]
        counts = (stats.message_count, dict(stats.channel_message_counts))
        return rows, counts, chunks, message_indexes(data)

    write_synthetic_run(tmp_path / "fast.mcap", duration_s=3.0, rate_hz=200.0, seed=4)
    with monkeypatch.context() as plain:
        plain.setattr(recorder, "ChunkedWriter", PlainWriter)
        write_synthetic_run(tmp_path / "plain.mcap", duration_s=3.0, rate_hz=200.0, seed=4)
    fast = content(tmp_path / "fast.mcap")
    assert fast == content(tmp_path / "plain.mcap")
    assert len(fast[2]) > 3  # several chunks, closed on size and on simulation time
