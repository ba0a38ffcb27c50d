"""The cooperation signals and the discrete events of a replay, logged to Rerun.

What is logged at which rate (T control samples at the control rate, k = round(control rate /
signal_rate) samples per bin, bins [j k, (j + 1) k)):

- continuous signals (σ̂, κ, η, phase per agent; formation error, tilt per link; with
  orientation, each agent's orientation errors and each pose link's errors; closed loop, each
  agent's commanded-vs-measured distance): per bin the
  sample of its minimum and the sample of its maximum, at their own control step (one point
  when they coincide), plus the first and the last sample; a bin with NaN also keeps its first
  NaN, so that a gap stays a gap. The line through these points has every spike of the
  control-rate signal at its true time and height; only the wiggles inside a bin are gone
  (at 100 Hz, inside 10 ms: less than a pixel on a 150 s plot, and visible again by zooming
  down to the 10 ms scale). k = 1 (signal_rate >= control rate) keeps every sample.
- the arms' clearance (least capsule distance per pair kind, ``robot.clearance``) [mm] at
  the check's own STRIDE-th samples, every one of them.
- discrete events at their exact control step, not binned: the leader (a StateChange to the
  leading agent's name at every change), each arm's IK flags (a StateChange at every change of
  the set of raised flags: "ok" or e.g. "joint limit + velocity limit"), each push (a
  Scalars point of ‖dx‖ at its step) and, closed loop, each held agent's holds (a StateChange
  "held" / "free" at their first and first free step).

``SIGNAL_RATE``, the default, was chosen by measurement on the Exp 2 main job (150 s at 1 kHz,
2 arms, 11 series, measured again with the final stream): every sample (signal_rate 1000 Hz)
makes a 31.5 MB .rrd; min/max at 100 Hz keeps < 2 points per bin of 10 samples and brings the
whole file to 7.5 MB (200 Hz: 11.7 MB, over the 10 MB target); saving takes ~0.5 s either way.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from gpdmp_cli.core.team.model import SIGNAL_RATE
from gpdmp_cli.viz.rerun.robot import entity_part, link_part
from gpdmp_cli.viz.rerun.scene import PoseSignals, SceneAgent, Signals
from gpdmp_cli.viz.rerun.scene_events import Events, change_steps, ik_state_label
from gpdmp_cli.viz.rerun.style import PALETTE, TIMELINE, agent_color, link_color, pale

__all__ = ["SIGNAL_RATE", "log_events", "log_signals", "minmax_indices"]

#: Per-agent continuous signals: (key, attribute of Signals).
AGENT_SERIES = (("sigma", "sigma"), ("kappa", "kappa"), ("eta", "eta"), ("phase", "phase"))
IK_OK = "ok"
IK_OK_COLOR = np.array([150, 200, 150], dtype=np.uint8)
IK_FLAG_COLOR = np.array([214, 39, 40], dtype=np.uint8)
HELD, FREE = "held", "free"


def minmax_indices(values: np.ndarray, k: int) -> np.ndarray:
    """Sorted unique sample indices that keep, for each bin of ``k`` samples of ``values``
    (T,), its minimum and its maximum (NaN ignored), its first NaN if any, and samples 0 and
    T - 1; a bin of only NaN keeps its first sample (a NaN). Of a run of kept samples with the
    same value only the first and the last stay: the line through them is the same."""
    v = np.asarray(values, dtype=np.float64)
    n = v.shape[0]
    if k <= 1 or n <= 2:
        return np.arange(n)
    n_bins = -(-n // k)
    padded = np.concatenate([v, np.full(n_bins * k - n, v[-1])]).reshape(n_bins, k)
    nan = np.isnan(padded)
    lo = np.argmin(np.where(nan, np.inf, padded), axis=1)  # all NaN: 0, the first (NaN) sample
    hi = np.argmax(np.where(nan, -np.inf, padded), axis=1)
    starts = np.arange(n_bins) * k
    has_nan = nan.any(axis=1)
    first_nan = starts[has_nan] + np.argmax(nan[has_nan], axis=1)
    idx = np.unique(
        np.minimum(np.concatenate([starts + lo, starts + hi, first_nan, [0, n - 1]]), n - 1)
    )
    kept = v[idx]
    inside = (kept[1:-1] == kept[:-2]) & (kept[1:-1] == kept[2:])  # NaN != NaN: kept
    return idx[np.concatenate([[True], ~inside, [True]])]


def _series(
    rec: rr.RecordingStream,
    entity: str,
    t: np.ndarray,
    values: np.ndarray,
    k: int,
    style: rr.SeriesLines,
) -> None:
    """One continuous signal (T,) at times t (T,) [s], binned min/max (module docstring)."""
    idx = minmax_indices(values, k)
    rec.log(entity, style, static=True)
    rec.send_columns(
        entity,
        indexes=[rr.TimeColumn(TIMELINE, duration=t[idx])],
        columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)[idx]),
    )


def log_signals(
    rec: rr.RecordingStream,
    agents: Sequence[SceneAgent],
    signals: Signals,
    t: np.ndarray,
    k: int,
) -> None:
    """Every continuous signal under /signals/<key>/<agent or link>, with k samples per bin;
    t (T,) [s] since the first sample."""
    for key, attr in AGENT_SERIES:
        values = np.asarray(getattr(signals, attr), dtype=np.float64)
        for i, agent in enumerate(agents):
            style = rr.SeriesLines(names=agent.name, colors=agent_color(i))
            _series(rec, f"signals/{key}/{entity_part(agent.name)}", t, values[:, i], k, style)
    scale = signals.length_scale
    per_link = {"formation_error": scale * signals.formation_error, "tilt": signals.tilt}
    for key, link_values in per_link.items():
        if link_values is None:
            continue
        for link, (a, b) in enumerate(signals.links):
            part = link_part(agents[a].name, agents[b].name)
            style = rr.SeriesLines(
                names=f"{agents[a].name}-{agents[b].name}", colors=link_color(link)
            )
            _series(rec, f"signals/{key}/{part}", t, link_values[:, link], k, style)
    if signals.pose is not None:
        _pose_signals(rec, agents, signals.links, signals.pose, t, k)
    if signals.measured_error is not None:
        for i, agent in enumerate(agents):
            style = rr.SeriesLines(names=agent.name, colors=agent_color(i))
            entity = f"signals/measured_error/{entity_part(agent.name)}"
            _series(rec, entity, t, scale * signals.measured_error[:, i], k, style)
    if signals.clearance is not None:
        c = signals.clearance
        for j, (kind, d) in enumerate(c.distance.items()):
            style = rr.SeriesLines(names=f"{kind} [mm]", colors=link_color(j))
            _series(rec, f"signals/clearance/{kind}", c.t - signals.t[0], 1e3 * d, 1, style)


def _pose_signals(
    rec: rr.RecordingStream,
    agents: Sequence[SceneAgent],
    links: np.ndarray,
    pose: PoseSignals,
    t: np.ndarray,
    k: int,
) -> None:
    """Per agent with orientation its angle to the demonstrations (and an arm's IK angle, in
    the agent's pale colour) [deg]; per pose link (of links (L, 2)) its relative position
    and rotation errors."""
    per_agent = {"orientation_error": (pose.orientation_error, "", 0.0)}
    if pose.ik_orientation_error is not None:
        per_agent["ik_orientation_error"] = (pose.ik_orientation_error, " IK", 0.5)
    for key, (values, suffix, paleness) in per_agent.items():
        for i, agent in enumerate(agents):
            if agent.quat is None or np.all(np.isnan(values[:, i])):
                continue
            color = pale(agent_color(i), paleness) if paleness else agent_color(i)
            style = rr.SeriesLines(names=f"{agent.name}{suffix}", colors=color)
            _series(rec, f"signals/{key}/{entity_part(agent.name)}", t, values[:, i], k, style)
    per_link = {
        "relative_position_error": pose.relative_position_error,
        "relative_rotation_error": pose.relative_rotation_error,
    }
    for key, link_values in per_link.items():
        for link, (a, b) in enumerate(links):
            if not pose.pose_link[link]:
                continue
            part = link_part(agents[a].name, agents[b].name)
            style = rr.SeriesLines(
                names=f"{agents[a].name}-{agents[b].name}", colors=link_color(link)
            )
            _series(rec, f"signals/{key}/{part}", t, link_values[:, link], k, style)


def _states(
    rec: rr.RecordingStream,
    entity: str,
    t: np.ndarray,
    steps: np.ndarray,
    states: Sequence[str],
    palette: dict[str, np.ndarray],
) -> None:
    """A StateChange lane: ``states`` at ``steps``, coloured by ``palette`` (state -> RGB)."""
    known = sorted(set(states))
    config = rr.StateConfiguration(values=known, colors=[palette[s] for s in known])
    rec.log(entity, config, static=True)
    rec.send_columns(
        entity,
        indexes=[rr.TimeColumn(TIMELINE, duration=t[steps])],
        columns=rr.StateChange.columns(state=list(states)),
    )


def log_events(
    rec: rr.RecordingStream,
    agents: Sequence[SceneAgent],
    signals: Signals,
    events: Events,
    t: np.ndarray,
) -> None:
    """The leader (/signals/leader), the IK flags (/signals/ik/<agent>), the holds
    (/signals/hold/<agent>) and the pushes (/signals/push/<agent>), each at its exact control
    step; t (T,) [s]."""
    names = [a.name for a in agents]
    leader = np.asarray(signals.leader)
    steps = change_steps(leader)
    leaders = [names[int(i)] if 0 <= i < len(names) else "none" for i in leader[steps]]
    palette = {name: agent_color(i) for i, name in enumerate(names)} | {"none": PALETTE[7]}
    _states(rec, "signals/leader", t, steps, leaders, palette)
    for flags in events.ik:
        codes = flags.codes
        steps = change_steps(codes)
        states = [ik_state_label(int(c)) or IK_OK for c in codes[steps]]
        ik_palette = {s: IK_OK_COLOR if s == IK_OK else IK_FLAG_COLOR for s in states}
        _states(rec, f"signals/ik/{entity_part(names[flags.agent])}", t, steps, states, ik_palette)
    hold_palette = {HELD: IK_FLAG_COLOR, FREE: IK_OK_COLOR}
    for hold in events.holds:
        steps = change_steps(hold.held)
        states = [HELD if h else FREE for h in hold.held[steps]]
        _states(rec, f"signals/hold/{entity_part(names[hold.agent])}", t, steps, states,
                hold_palette)  # fmt: skip
    for i, name in enumerate(names):
        mine = [p for p in events.pushes if p.agent == i]
        if not mine:
            continue
        entity = f"signals/push/{entity_part(name)}"
        style = rr.SeriesPoints(names=f"push {name}", colors=agent_color(i), marker_sizes=6.0)
        rec.log(entity, style, static=True)
        rec.send_columns(
            entity,
            indexes=[rr.TimeColumn(TIMELINE, duration=t[[p.step for p in mine]])],
            columns=rr.Scalars.columns(scalars=[signals.length_scale * p.size for p in mine]),
        )
