"""`uuv-hil log info` and `uuv-hil log recover`: reports, and one-line errors with exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

from uuv_hil import cli
from uuv_hil.recording.synthetic import write_synthetic_run


@pytest.fixture(name="uuv_hil")
def uuv_hil_fixture(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture):
    """Call `uuv-hil ARGS` in-process with only the log and replay commands registered."""
    monkeypatch.setattr(cli, "COMMANDS", ("log", "replay"))

    def call(*argv: str) -> tuple[int, str, str]:
        code = cli.main(list(argv))
        out, err = capsys.readouterr()
        return code, out, err

    return call


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "run.mcap"
    write_synthetic_run(path, duration_s=2.0, rate_hz=50.0, seed=2)
    return path


def test_info_shows_topics_counts_duration_scenario_and_verdict(uuv_hil, log: Path) -> None:
    code, out, _ = uuv_hil("log", "info", str(log))
    assert code == 0
    assert "scenario:   synthetic" in out
    assert "result:     PASSED" in out
    assert "duration:   2.000 s" in out
    assert "PASS  finished" in out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines() if "  /" in line}
    assert rows["/vehicle/state"] == ["101", "uuv_hil.VehicleState"]
    assert rows["/tf"] == ["102", "foxglove.FrameTransform"]
    assert set(rows) >= {"/events", "/mavlink/to_vehicle", "/mavlink/from_vehicle", "/controller"}


def test_recover_repairs_a_truncated_log(uuv_hil, log: Path, tmp_path: Path) -> None:
    with log.open("rb") as fh:
        last_chunk = make_reader(fh).get_summary().chunk_indexes[-1]
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(log.read_bytes()[: last_chunk.chunk_start_offset + 100])
    code, _, err = uuv_hil("log", "info", str(broken))
    assert code == 2
    assert err.count("\n") == 1 and "not finalised" in err and "log recover" in err

    fixed = tmp_path / "fixed.mcap"
    code, out, _ = uuv_hil("log", "recover", str(broken), str(fixed))
    assert code == 0 and "was cut short" in out and str(fixed) in out
    code, out, _ = uuv_hil("log", "info", str(fixed))
    assert code == 0
    assert "result:     unknown" in out and f"recovered:  from {broken}" in out


@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (("log", "info", "{tmp}/missing.mcap"), "no such file"),
        (("log", "info", "{tmp}"), "not a file"),
        (("log", "info", "{text}"), "not an MCAP file"),
        (("log", "recover", "{text}", "{tmp}/out.mcap"), "not an MCAP file"),
        (("log", "recover", "{log}", "{log}"), "different file"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    uuv_hil, log: Path, tmp_path: Path, args: tuple[str, ...], problem: str
) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("not a log\n")
    argv = [a.format(tmp=tmp_path, text=text, log=log) for a in args]
    code, _, err = uuv_hil(*argv)
    assert code == 2
    assert err.count("\n") == 1 and problem in err and "Traceback" not in err
