"""The thesis scenarios pass their criteria and reproduce their golden summary and log.

A refactoring must not change a bit of what the eleven thesis runs produce: the golden
file holds, per scenario, a digest of its summary JSON and of every MCAP message's
deterministic part (channel topic, schema, channel metadata, log time, sequence number,
payload). Left out, because they are wall-clock or checkout facts: each message's
publish_time, the `run` metadata record (started_utc, git_commit, command_line, version),
the attachments' log/create times, and the summary's `log` path.

A change that is meant to move the thesis runs (new physics, a new frame) regenerates the
file, and the diff of tests/golden/thesis_digests.json goes into that commit:

    .venv/bin/python -m tests.test_thesis_golden
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from tests.conftest import THESIS_SCENARIOS
from uuv_hil.scenario.config import load_scenario
from uuv_hil.scenario.run_log import open_scenario_log
from uuv_hil.scenario.runner import run_scenario

GOLDEN = Path(__file__).resolve().parent / "golden" / "thesis_digests.json"
SCENARIOS = sorted(THESIS_SCENARIOS.glob("*.toml"))
# The summary's only field that is not the run's: where its log went.
NOT_DETERMINISTIC = ("log",)


def summary_digest(summary: dict[str, Any]) -> str:
    kept = {k: v for k, v in summary.items() if k not in NOT_DETERMINISTIC}
    return hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()


def log_digests(path: Path) -> dict[str, dict[str, Any]]:
    """Per topic: message count and a digest of schema, channel metadata and messages."""
    topics: dict[str, dict[str, Any]] = {}
    hashes: dict[str, Any] = {}
    with path.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            digest = hashes.get(channel.topic)
            if digest is None:
                digest = hashes[channel.topic] = hashlib.sha256()
                digest.update(schema.name.encode() + schema.data)
                digest.update(json.dumps(channel.metadata, sort_keys=True).encode())
                topics[channel.topic] = {"messages": 0}
            digest.update(message.log_time.to_bytes(8, "little"))
            digest.update(message.sequence.to_bytes(4, "little"))
            digest.update(len(message.data).to_bytes(4, "little") + message.data)
            topics[channel.topic]["messages"] += 1
    for topic, digest in hashes.items():
        topics[topic]["sha256"] = digest.hexdigest()
    return dict(sorted(topics.items()))


def fingerprint(scenario_path: Path, log_path: Path) -> dict[str, Any]:
    """Run one thesis scenario, logged, and digest what it produced."""
    scenario = load_scenario(scenario_path)
    recorder = open_scenario_log(scenario, log_path)
    summary: dict[str, Any] | None = None
    try:
        summary = run_scenario(scenario, recorder)
    finally:
        recorder.close(summary)
    return {
        "passed": summary["passed"],
        "checks": len(summary["checks"]),
        "summary_sha256": summary_digest(summary),
        "log": log_digests(log_path),
    }


@pytest.mark.timeout(300)
@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_thesis_run_passes_and_matches_its_golden_digest(path: Path, tmp_path: Path) -> None:
    golden = json.loads(GOLDEN.read_text())
    got = fingerprint(path, tmp_path / "run.mcap")
    assert got["checks"], "a thesis scenario without criteria proves nothing"
    assert got["passed"], f"{path.stem} fails its own criteria"
    assert got == golden[path.stem], (
        f"{path.stem} no longer reproduces its golden summary/log; if the change is meant "
        "to move the thesis runs, regenerate: python -m tests.test_thesis_golden"
    )


def regenerate(out: Path = GOLDEN) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        digests = {p.stem: fingerprint(p, Path(folder) / f"{p.stem}.mcap") for p in SCENARIOS}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(digests, indent=2, sort_keys=True) + "\n")
    print(f"wrote {out} ({len(digests)} scenarios)", file=sys.stderr)


if __name__ == "__main__":
    import argparse

    argparse.ArgumentParser(
        prog="python -m tests.test_thesis_golden",
        description=f"Run the eleven thesis scenarios and rewrite "
        f"{GOLDEN.relative_to(GOLDEN.parents[2])} with their digests: only for a change "
        "meant to move the thesis runs.",
    ).parse_args()
    regenerate()
