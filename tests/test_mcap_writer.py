"""ChunkedWriter's fast add_message writes the file the mcap library's Writer writes."""

from __future__ import annotations

import io
import random
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from uuv_hil.recording import recorder
from uuv_hil.recording.mcap_writer import ChunkedWriter
from uuv_hil.recording.synthetic import write_synthetic_run


def write(writer_type: type[Writer], seed: int, compression: CompressionType) -> bytes:
    """Three channels, messages of random sizes and times (some out of order, some in batches
    of one time), explicit chunk closes and size-triggered ones, metadata and an attachment
    between chunks."""
    rng = random.Random(seed)
    out = io.BytesIO()
    writer = writer_type(out, chunk_size=4096, compression=compression)
    writer.start(profile="", library="test")
    schema = writer.register_schema("s", "protobuf", b"schema")
    channels = [writer.register_channel(f"/t{i}", "protobuf", schema) for i in range(3)]
    sequences = dict.fromkeys(channels, 0)
    log_time = 1_000_000_000
    for i in range(1500):
        log_time += rng.choice((0, 0, 1, 1_000, 20_000_000, -5_000))
        publish_time = rng.getrandbits(63)
        batch = []  # every third, records of several channels at one time (Recorder._write)
        for channel in [rng.choice(channels), *(rng.sample(channels, 2) if i % 3 == 0 else ())]:
            data = rng.randbytes(rng.choice((0, 1, 40, 300, 5000)))
            batch.append((channel, data, sequences[channel]))
            sequences[channel] += 1
        if isinstance(writer, ChunkedWriter) and len(batch) > 1:
            writer.add_messages(log_time, publish_time, batch)
        else:
            for channel, data, sequence in batch:
                writer.add_message(channel, log_time, data, publish_time, sequence)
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


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.NONE])
@pytest.mark.parametrize("seed", [1, 2])
def test_fast_path_writes_the_same_bytes_as_add_message(seed, compression) -> None:
    plain = write(Writer, seed, compression)
    fast = write(ChunkedWriter, seed, compression)
    assert fast == plain
    # And what the bytes mean to both readers, should the comparison above ever be relaxed:
    for reader_type in (SeekingReader, NonSeekingReader):
        fast_reader, plain_reader = reader_type(io.BytesIO(fast)), reader_type(io.BytesIO(plain))
        assert messages(fast_reader) == messages(plain_reader) != []
    summary = SeekingReader(io.BytesIO(fast)).get_summary()
    stats = summary.statistics
    assert stats.message_count == 2500 == sum(stats.channel_message_counts.values())
    assert len(summary.chunk_indexes) > 10
    indexes = message_indexes(fast)
    assert indexes == message_indexes(plain)
    assert sum(len(i.records) for i in indexes) == 2500


def test_chunked_writer_refuses_to_write_unchunked() -> None:
    with pytest.raises(ValueError, match="use_chunking"):
        ChunkedWriter(io.BytesIO(), use_chunking=False)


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

    def one_by_one(writer: ChunkedWriter, log_time: int, publish_time: int, records) -> None:
        for channel, data, sequence in records:
            Writer.add_message(writer, channel, log_time, data, publish_time, sequence)

    with monkeypatch.context() as plain:
        plain.setattr(ChunkedWriter, "add_messages", one_by_one)
        write_synthetic_run(tmp_path / "plain.mcap", duration_s=3.0, rate_hz=200.0, seed=4)
    fast = content(tmp_path / "fast.mcap")
    assert fast == content(tmp_path / "plain.mcap")
    assert len(fast[2]) > 3  # several chunks, closed on size and on simulation time
