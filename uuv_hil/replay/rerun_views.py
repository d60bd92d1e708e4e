"""Rerun entities and blueprint of a run, shared by `uuv-hil replay` and the live viewer.

Entities (timeline `sim_time`, a duration in seconds):
  world                    NED view coordinates (x north, y east, z down)
  world/vehicle            pose: Transform3D (translation eta[:3], attitude quaternion)
  world/vehicle/hull       box spanning the thrusters (static)
  world/vehicle/thrust     one arrow per thruster, actual force along its axis (1 cm per N)
  world/trajectory         path so far (static line, decimated)
  position/{surge,sway,heave}/{actual,reference}   x, y, z (m), as the thesis plots them
  attitude/{roll,pitch,yaw}/{actual,reference}     phi, theta, psi (deg)
  thrusters/{actual,commanded}                     one series per thruster (N)
  depth                    z (m, positive down)
  events                   TextLog of /events (STATUSTEXT and run events)
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from firmware_stub.config import ConfigError
from uuv_hil.replay.series import RunSeries, Thrusters, read_series

APPLICATION_ID = "uuv_hil"
TIMELINE = "sim_time"
POSITION_AXES = (("surge", "x (m)", 0), ("sway", "y (m)", 1), ("heave", "z (m)", 2))
ATTITUDE_AXES = (("roll", "phi (deg)", 3), ("pitch", "theta (deg)", 4), ("yaw", "psi (deg)", 5))
ARROW_M_PER_N = 0.01
TRAJECTORY_POINTS = 2000  # the static path is decimated to at most this many vertices
ACTUAL_COLOR, REFERENCE_COLOR = (31, 119, 180), (214, 39, 40)


def display_available() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def require_display(option: str) -> None:
    """Refuse to spawn a viewer that cannot open (rr.spawn would block, then fail)."""
    if not display_available():
        raise ConfigError(
            option,
            "",
            "no display ($DISPLAY and $WAYLAND_DISPLAY are unset): write an .rrd with --rrd "
            "and open it where there is a screen, or --connect to a running viewer",
        )


def grpc_url(address: str) -> str:
    """rerun+http://HOST:PORT/proxy from HOST:PORT (full URLs pass through)."""
    return address if "://" in address else f"rerun+http://{address}/proxy"


def blueprint(thrusters: Thrusters) -> rrb.Blueprint:
    """3D view and events on the left; thesis-style position and attitude plots; actuators."""

    def plots(axes: tuple[tuple[str, str, int], ...], root: str) -> list[rrb.TimeSeriesView]:
        return [
            rrb.TimeSeriesView(origin=f"{root}/{name}", name=f"{name}: {label}")
            for name, label, _ in axes
        ]

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="vehicle (NED)"),
                rrb.TextLogView(origin="events", name="events"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(*plots(POSITION_AXES, "position"), name="position"),
            rrb.Vertical(*plots(ATTITUDE_AXES, "attitude"), name="attitude"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="thrusters/actual", name="thruster force, actual (N)"),
                rrb.TimeSeriesView(origin="thrusters/commanded", name="thruster force, command"),
                rrb.TimeSeriesView(origin="depth", name="depth (m)"),
            ),
            column_shares=[3, 2, 2, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=True,
    )


def send_static(rec: rr.RecordingStream, thrusters: Thrusters) -> None:
    """Frames, the hull and the series' names and colours (once per recording)."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
    span = np.abs(thrusters.positions_m).max(axis=0) if thrusters.names else np.zeros(3)
    half_sizes = np.maximum(span, [0.15, 0.1, 0.05])
    rec.log(
        "world/vehicle/hull",
        rr.Boxes3D(half_sizes=[half_sizes], colors=[(240, 200, 40)], fill_mode="solid"),
        static=True,
    )
    for root, axes in (("position", POSITION_AXES), ("attitude", ATTITUDE_AXES)):
        for name, _, _ in axes:
            for role, color in (("actual", ACTUAL_COLOR), ("reference", REFERENCE_COLOR)):
                series = rr.SeriesLines(names=f"{name} {role}", colors=[color])
                rec.log(f"{root}/{name}/{role}", series, static=True)
    for role in ("actual", "commanded"):
        rec.log(f"thrusters/{role}", rr.SeriesLines(names=thrusters.names), static=True)
    rec.log("depth", rr.SeriesLines(names="depth", colors=[ACTUAL_COLOR]), static=True)


def _scalars(rec: rr.RecordingStream, path: str, t: np.ndarray, values: np.ndarray) -> None:
    if t.size:
        rec.send_columns(
            path,
            indexes=[rr.TimeColumn(TIMELINE, duration=t)],
            columns=rr.Scalars.columns(scalars=values),
        )


def _send_eta(rec: rr.RecordingStream, role: str, t: np.ndarray, eta: np.ndarray) -> None:
    """Positions in m and angles in degrees, one entity per degree of freedom."""
    shown = np.column_stack([eta[:, :3], np.degrees(eta[:, 3:])])
    for root, axes in (("position", POSITION_AXES), ("attitude", ATTITUDE_AXES)):
        for name, _, i in axes:
            _scalars(rec, f"{root}/{name}/{role}", t, shown[:, i])


def send_series(rec: rr.RecordingStream, run: RunSeries, thrusters: Thrusters) -> None:
    """Every sampled quantity of run as columns (one send_columns call per entity)."""
    t = run.t
    if t.size:
        times = [rr.TimeColumn(TIMELINE, duration=t)]
        q = run.quaternion
        rec.send_columns(
            "world/vehicle",
            indexes=times,
            columns=rr.Transform3D.columns(
                translation=run.eta[:, :3], quaternion=q[:, [1, 2, 3, 0]]
            ),
        )
        n = len(thrusters.names)
        if n and run.thrust_actual_n.shape[1] == n:
            vectors = run.thrust_actual_n[:, :, None] * thrusters.directions[None] * ARROW_M_PER_N
            origins = np.broadcast_to(thrusters.positions_m, vectors.shape)
            arrows = rr.Arrows3D.columns(
                vectors=vectors.reshape(-1, 3), origins=origins.reshape(-1, 3)
            )
            rec.send_columns(
                "world/vehicle/thrust", indexes=times, columns=arrows.partition([n] * t.size)
            )
    _send_eta(rec, "actual", t, run.eta)
    _send_eta(rec, "reference", run.controller_t, run.reference_eta)
    _scalars(rec, "thrusters/actual", t, run.thrust_actual_n)
    _scalars(rec, "thrusters/commanded", t, run.thrust_commanded_n)
    _scalars(rec, "depth", t, run.eta[:, 2])
    if run.event_t.size:
        rec.send_columns(
            "events",
            indexes=[rr.TimeColumn(TIMELINE, duration=run.event_t)],
            columns=rr.TextLog.columns(text=run.event_text, level=run.event_level),
        )


def send_trajectory(rec: rr.RecordingStream, positions: np.ndarray) -> None:
    """The path travelled, as one static line (decimated for long runs)."""
    if len(positions) < 2:
        return
    keep = np.unique(np.linspace(0, len(positions) - 1, TRAJECTORY_POINTS).round().astype(int))
    rec.log(
        "world/trajectory",
        rr.LineStrips3D([positions[keep]], colors=[ACTUAL_COLOR], radii=[0.005]),
        static=True,
    )


def open_stream(
    name: str,
    thrusters: Thrusters,
    *,
    rrd: Path | None = None,
    spawn: bool = False,
    connect: str | None = None,
) -> rr.RecordingStream:
    """A recording stream with the blueprint and the static entities, to one sink.

    Sink: the .rrd file if given, else a spawned viewer if spawn, else the viewer at connect
    (default 127.0.0.1:9876).
    """
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=name)
    layout = blueprint(thrusters)
    if rrd is not None:
        rec.save(rrd, default_blueprint=layout)
    elif spawn:
        require_display("--spawn")
        rec.spawn(default_blueprint=layout)
    else:
        rec.connect_grpc(grpc_url(connect or "127.0.0.1:9876"), default_blueprint=layout)
    send_static(rec, thrusters)
    return rec


def replay(
    log: Path, *, rrd: Path | None = None, spawn: bool = False, connect: str | None = None
) -> RunSeries:
    """Convert log to an .rrd file, or show it in a spawned or running viewer."""
    if spawn:
        require_display("--spawn")
    run, thrusters, _ = read_series(log)
    rec = open_stream(log.stem, thrusters, rrd=rrd, spawn=spawn, connect=connect)
    send_series(rec, run, thrusters)
    send_trajectory(rec, run.eta[:, :3])
    try:
        rec.flush(timeout_sec=60.0)
    except RuntimeError as exc:  # the gRPC sink found no viewer
        raise ConfigError(connect or "--spawn", "", f"Rerun viewer unreachable ({exc})") from None
    finally:
        rec.disconnect()
    return run
