"""Rerun recordings of a run: the grouping step by step and every reproduction.

The learning code never imports rerun; it hands :class:`GroupingState` objects
to an observer and the services call a :class:`Recorder`. Every process of a
run opens its own :class:`Recorder` with the run id as ``recording_id`` and
saves its own ``.rrd``; the launcher merges them (``rerun rrd merge``) with
the blueprint of :func:`blueprint` into one recording. ``docs/recordings.md``
lists the entities and timelines. :func:`load` reads a recording back as
plain arrays (the grouping step by step, the tasks found, the demonstrations
and every episode), for analysis and figures (:mod:`imitlang.evaluation.report`).

Timelines
---------
``grouping_step``
    0 (initial memberships) .. 50.
``reproduction_tick``
    Ticks since the first reproduction began, over all episodes, so one view
    replays every episode in turn; ``episode`` and ``tick`` (within the
    episode) are logged alongside.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

os.environ.setdefault("RERUN_ANALYTICS", "off")
import rerun as rr  # noqa: E402
import rerun.blueprint as rrb  # noqa: E402
from rerun.chunk import ChunkStore, RrdReader  # noqa: E402

__all__ = ["APP_ID", "Recorder", "blueprint", "episode_timeline", "palette", "save_blueprint", "send_blueprint", "load",
           "RecordedRun",
           "RecordedEpisode", "warm_up"]

APP_ID = "imitlang"
PATH_EVERY = 4  # the growing hand path is re-logged every this many ticks
#: Ticks of an entity kept before they are sent in one batch (``send_columns``): a send costs more than many
#: ticks of the closed loop, and a live viewer still sees the robot move a fraction of a second behind.
TICKS_PER_BATCH = 100
_NEIGHBOURS, _DIRECTION, _HAND, _PATH = (0.012, (255, 140, 0)), (220, 30, 30), (0.03, (20, 160, 20)), (20, 160, 20)

_TAB20 = np.array([
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
    (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207), (174, 199, 232), (255, 187, 120),
    (152, 223, 138), (255, 152, 150), (197, 176, 213), (196, 156, 148), (247, 182, 210), (199, 199, 199),
    (219, 219, 141), (158, 218, 229)], dtype=np.uint8)


def episode_timeline(episode: int) -> str:
    """The timeline of one episode alone, e.g. ``episode_03``."""
    return f"episode_{int(episode):02d}"


def palette(labels: Sequence[int]) -> np.ndarray:
    """RGB colour of each label, shape (n, 3), uint8."""
    return _TAB20[np.asarray(labels, dtype=int) % len(_TAB20)]


def blueprint(framings: Sequence[str] = ("absolute", "object")) -> rrb.Blueprint:
    """The default layout: a grouping tab, a reproduction tab, a data tab."""
    grouping = rrb.Horizontal(
        rrb.TensorView(origin="grouping/memberships", name="memberships (demonstration x candidate task)"),
        rrb.Vertical(
            rrb.TimeSeriesView(origin="grouping/tension", name="tension per candidate task"),
            rrb.TimeSeriesView(origin="grouping/mass", name="mass per candidate task"),
        ),
        rrb.Vertical(*[rrb.Spatial2DView(origin=f"grouping/framing_{f}", name=f"demonstrations in framing {f}")
                       for f in framings]),
        name="Grouping",
    )
    reproduction = rrb.Horizontal(
        rrb.Spatial2DView(origin="reproduction", name="reproduction (hand, object, local samples, direction)"),
        rrb.Vertical(
            rrb.TextDocumentView(origin="reproduction/selection", name="selected task and framing"),
            rrb.TextDocumentView(origin="reproduction/result", name="result"),
        ),
        column_shares=[3, 1],
        name="Reproduction",
    )
    data = rrb.Horizontal(
        rrb.Spatial2DView(origin="demonstrations", name="demonstrations (table frame)"),
        rrb.Vertical(
            rrb.TensorView(origin="speech/demonstration_vectors", name="speech vectors"),
            rrb.TextDocumentView(origin="speech/description", name="speech"),
            rrb.TimeSeriesView(origin="speech/environment", name="environment sounds"),
        ),
        name="Demonstrations and speech",
    )
    return rrb.Blueprint(rrb.Tabs(grouping, reproduction, data),
                         rrb.TimePanel(timeline="grouping_step"), collapse_panels=False)


def send_blueprint(viewer: str, run_id: str, framings: Sequence[str] = ("absolute", "object")) -> None:
    """Send the default blueprint of a run to the viewer at ``viewer`` (for a run streamed live)."""
    stream = rr.RecordingStream(APP_ID, recording_id=run_id)
    stream.connect_grpc(viewer)
    stream.send_blueprint(blueprint(framings))
    stream.flush()
    stream.disconnect()


def save_blueprint(path: str | Path, run_id: str, framings: Sequence[str] = ("absolute", "object")) -> Path:
    """Write an .rrd holding only the run's default blueprint (for the merge)."""
    rec = rr.RecordingStream(APP_ID, recording_id=run_id)
    rec.save(str(path), default_blueprint=blueprint(framings))
    rec.flush()
    rec.disconnect()
    return Path(path)


class Recorder:
    """One process's part of the run's recording.

    Parameters
    ----------
    run_id : str
        Used as the Rerun ``recording_id``, the same in every process.
    path : str or Path or None
        The ``.rrd`` this process writes; None records nothing (every method
        is then a no-op) unless ``viewer`` is given.
    blueprint_framings : sequence of str, optional
        Store the default blueprint (:func:`blueprint`) with these framings in
        the file, for a recording that is not merged with others.
    viewer : str, optional
        Also stream everything, as it is logged, to the Rerun viewer (or
        gRPC server) at this URL, e.g. ``rerun+http://127.0.0.1:9876/proxy``.
    """

    def __init__(self, run_id: str, path: str | Path | None, blueprint_framings: Sequence[str] | None = None,
                 viewer: str | None = None) -> None:
        self.enabled = path is not None or viewer is not None
        self._framings: list = []
        self._n_strips: dict[str, int] = {}
        self._ticks: dict[str, _TickRows] = {}  # per entity: the ticks not sent yet
        if not self.enabled:
            return
        self.rec = rr.RecordingStream(APP_ID, recording_id=run_id)
        default = None if blueprint_framings is None else blueprint(blueprint_framings)
        sinks = []
        if viewer is not None:
            sinks.append(rr.GrpcSink(viewer))
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(path)))
        self.rec.set_sinks(*sinks, default_blueprint=default)

    # -- time -----------------------------------------------------------
    def _grouping_time(self, step: int) -> None:
        self.rec.reset_time()
        self.rec.set_time("grouping_step", sequence=int(step))

    def _episode_time(self, step: int, episode: int, tick: int) -> None:
        self.rec.reset_time()
        self.rec.set_time("reproduction_tick", sequence=int(step))
        self.rec.set_time("episode", sequence=int(episode))
        self.rec.set_time("tick", sequence=int(tick))
        self.rec.set_time(episode_timeline(episode), sequence=int(tick))

    def _tick_row(self, entity: str, episode: int, tick: int, step: int, row) -> None:
        """Keep one tick of ``entity``; send its rows when the episode changes or :data:`TICKS_PER_BATCH` are kept."""
        rows = self._ticks.get(entity)
        if rows is not None and rows.episode != episode:
            self._send_ticks(entity)
            rows = None
        if rows is None:
            rows = self._ticks[entity] = _TickRows(episode)
        rows.steps.append(int(step))
        rows.ticks.append(int(tick))
        rows.rows.append(row)
        if len(rows.rows) >= TICKS_PER_BATCH:
            self._send_ticks(entity)

    def _send_ticks(self, entity: str) -> None:
        """Send the kept ticks of ``entity`` in one ``send_columns``, on the same timelines as a log per tick."""
        rows = self._ticks.pop(entity, None)
        if rows is None or not rows.rows:
            return
        indexes = [rr.TimeColumn("reproduction_tick", sequence=rows.steps),
                   rr.TimeColumn("episode", sequence=[rows.episode] * len(rows.steps)),
                   rr.TimeColumn("tick", sequence=rows.ticks),
                   rr.TimeColumn(episode_timeline(rows.episode), sequence=rows.ticks)]
        self.rec.send_columns(entity, indexes=indexes, columns=_tick_columns(entity, rows.rows))

    def _send_all_ticks(self) -> None:
        for entity in list(self._ticks):
            self._send_ticks(entity)

    # -- demonstrations and grouping (learner) --------------------------
    def demonstrations(self, demos, framings, entity: str = "grouping") -> None:
        """Each demonstration's hand path, seen in each framing (static).

        Parameters
        ----------
        demos : list of Demonstration
        framings : sequence of Framing
        """
        if not self.enabled:
            return
        self._framings = list(framings)
        for framing in framings:
            strips = [framing.hand_positions(d.hand, d.object_position)[:, :2] for d in demos]
            self.rec.log(f"{entity}/framing_{framing.name}/demos",
                         rr.LineStrips2D(strips, labels=[d.id for d in demos]), static=True)
            # No static colours: static components hide temporal ones, and the
            # colours change at every grouping step (grouping_state).
        self.rec.log("grouping/tension", rr.SeriesLines(names=[f"candidate {t}" for t in range(len(demos))]),
                     static=True)
        self.rec.log("grouping/mass", rr.SeriesLines(names=[f"candidate {t}" for t in range(len(demos))]),
                     static=True)

    def arrival_state(self, arrival: int, state) -> None:
        """One step of the regrouping after an arrival (incremental grouping): its memberships under
        ``grouping/arrivals/<arrival>``, on the ``grouping_step`` and ``arrival`` timelines."""
        if not self.enabled:
            return
        self._grouping_time(state.step)
        self.rec.set_time("arrival", sequence=int(arrival))
        m = np.asarray(state.memberships, dtype=np.float32)
        self.rec.log(f"grouping/arrivals/{arrival:03d}/memberships",
                     rr.Tensor(m, dim_names=["demonstration", "candidate_task"], value_range=(0.0, 1.0)))

    def grouping_state(self, state) -> None:
        """One grouping step: memberships, tension, mass, group colours.

        Parameters
        ----------
        state : GroupingState
            ``memberships`` of shape (n_demos, n_candidates).
        """
        if not self.enabled:
            return
        self._grouping_time(state.step)
        m = np.asarray(state.memberships, dtype=np.float32)
        self.rec.log("grouping/memberships",
                     rr.Tensor(m, dim_names=["demonstration", "candidate_task"], value_range=(0.0, 1.0)))
        self.rec.log("grouping/tension", rr.Scalars(np.asarray(state.tension, dtype=float)))
        self.rec.log("grouping/mass", rr.Scalars(np.asarray(state.mass, dtype=float)))
        colors = palette(np.argmax(m, axis=1))
        for framing in self._framings:
            self.rec.log(f"grouping/framing_{framing.name}/demos", rr.LineStrips2D.from_fields(colors=colors))

    def grouping_result(self, text: str, step: int, labels: Sequence[int] | None = None,
                        framings: Sequence[str] | None = None) -> None:
        """What the grouping found, at its last step: markdown for the viewer and, as data
        (``grouping/tasks``), each demonstration's task and each task's framing."""
        if not self.enabled:
            return
        self._grouping_time(step)
        self.rec.log("grouping/result", rr.TextDocument(text, media_type="text/markdown"))
        if labels is not None and framings is not None:
            self.rec.log("grouping/tasks", rr.AnyValues(labels=[int(v) for v in labels],
                                                        framings=[str(f) for f in framings]))

    # -- reproduction ---------------------------------------------------
    def selection(self, episode: int, step: int, text: str, task_points: np.ndarray | None = None,
                  task: int | None = None, framing: str | None = None) -> None:
        """The task and framing chosen for an episode, and the task's data in the scene.

        Parameters
        ----------
        task_points : array, shape (n_samples, 2), optional
            The task's samples placed in this scene through its framing.
        task, framing : int and str, optional
            The selected task (index among the tasks found) and its framing,
            also logged as data (``reproduction/selected``).
        """
        if not self.enabled:
            return
        self._episode_time(step, episode, 0)
        self.rec.log("reproduction/selection", rr.TextDocument(text, media_type="text/markdown"))
        if task is not None:
            # not ``task``: an episode's score has a ``task`` of another type (the true task's name), and Rerun
            # holds one type per field name in a process
            self.rec.log("reproduction/selected", rr.AnyValues(found_task=int(task), framing=str(framing)))
        if task_points is not None:
            self.rec.log("reproduction/task_data", rr.Points2D(task_points, radii=0.006, colors=(150, 150, 150)))

    def prediction(self, episode: int, tick: int, step: int, hand, direction, amplitude: float,
                   neighbours: np.ndarray) -> None:
        """One ILO-GMR decision.

        Parameters
        ----------
        hand, direction : array, shape (2,)
        neighbours : array, shape (N, 2)
            The N local samples, placed in the scene through the task's framing.
        """
        if not self.enabled:
            return
        self._tick_row("reproduction/neighbours", episode, tick, step, np.array(neighbours, dtype=np.float32))
        self._tick_row("reproduction/direction", episode, tick, step,
                       (np.array(hand, dtype=np.float32),
                        np.asarray(direction, dtype=np.float32) * max(10 * amplitude, 0.1)))

    def robot_tick(self, episode: int, tick: int, step: int, path: np.ndarray, object_position) -> None:
        """The robot after a tick; ``path`` has shape (tick + 1, 2)."""
        if not self.enabled:
            return
        if tick == 0:
            self._episode_time(step, episode, tick)
            self.rec.log("reproduction/object", rr.Points2D([object_position], radii=0.05, colors=(40, 40, 200)))
        self._tick_row("reproduction/hand", episode, tick, step, np.array(path[-1], dtype=np.float32))
        if tick % PATH_EVERY == 0:
            self._tick_row("reproduction/path", episode, tick, step, np.array(path, dtype=np.float32))

    def episode_end(self, episode: int, tick: int, step: int, path: np.ndarray) -> None:
        """The whole path of an episode, shape (ticks + 1, 2)."""
        if not self.enabled:
            return
        self._send_all_ticks()
        self._episode_time(step, episode, tick)
        self.rec.log("reproduction/path", rr.LineStrips2D([path], colors=(20, 160, 20)))
        self.rec.log(f"episodes/ep_{episode:03d}/path", rr.LineStrips2D([path], colors=(20, 160, 20)))

    def ideal_shape(self, episode: int, step: int, outline: np.ndarray) -> None:
        """The shape the scene was set for, shape (n, 2) (the evaluator's view)."""
        if not self.enabled:
            return
        self._episode_time(step, episode, 0)
        self.rec.log("reproduction/ideal_shape", rr.LineStrips2D([np.vstack([outline, outline[:1]])],
                                                                 colors=(200, 200, 200)))

    def result(self, episode: int, tick: int, step: int, text: str, score: dict) -> None:
        """The scored outcome of an episode."""
        if not self.enabled:
            return
        self._episode_time(step, episode, tick)
        self.rec.log("reproduction/result", rr.TextDocument(text, media_type="text/markdown"))
        self.rec.log(f"episodes/ep_{episode:03d}/score",
                     rr.AnyValues(**{k: (v if v is not None else float("nan")) for k, v in score.items()
                                     if isinstance(v, (bool, int, float, str)) or v is None}))

    # -- data (demonstrator) --------------------------------------------
    def raw_demonstrations(self, ids: Sequence[str], hands: Sequence[np.ndarray], objects: np.ndarray,
                           speech: np.ndarray, speech_text: str) -> None:
        """Demonstrations as given (static).

        Parameters
        ----------
        hands : list of array, shape (n_samples, 2)
        objects : array, shape (n_demos, 2)
        speech : array, shape (n_demos, k)
        """
        if not self.enabled:
            return
        self.rec.log("demonstrations/paths", rr.LineStrips2D(list(hands), labels=list(ids)), static=True)
        self.rec.log("demonstrations/objects", rr.Points2D(objects, labels=list(ids), radii=0.04), static=True)
        self.rec.log("speech/demonstration_vectors",
                     rr.Tensor(np.asarray(speech, dtype=np.float32), dim_names=["demonstration", "prototype"],
                               value_range=(float(np.min(speech)), float(np.max(speech)))), static=True)
        self.rec.log("speech/description", rr.TextDocument(speech_text, media_type="text/markdown"), static=True)

    def sounds(self, waves: Sequence[np.ndarray], names: Sequence[str], prefix: str = "speech/environment") -> None:
        """Waveforms (environment sounds or prototypes) as time series on ``sound_sample``."""
        if not self.enabled:
            return
        for name, wave in zip(names, waves):
            wave = np.asarray(wave, dtype=float)[::8]  # 1/8 of the samples is plenty to see them
            self.rec.send_columns(f"{prefix}/{name}",
                                  indexes=[rr.TimeColumn("sound_sample", sequence=np.arange(len(wave)))],
                                  columns=rr.Scalars.columns(scalars=wave))

    def close(self) -> None:
        """Send what is kept, flush and close the file."""
        if self.enabled:
            self._send_all_ticks()
            self.rec.flush()
            self.rec.disconnect()
            self.enabled = False


def warm_up() -> None:
    """Build, logging nothing, what the per-tick recording logs: Rerun loads an archetype's modules and
    converters when the first one is made, which would otherwise be at the first tick of the first episode.
    A process that will record episodes calls this on a thread while it waits."""
    rr.Points2D([(0.0, 0.0)], radii=0.05, colors=(40, 40, 200))
    for entity, row in (("reproduction/hand", np.zeros(2, np.float32)), ("reproduction/path", np.zeros((2, 2))),
                        ("reproduction/neighbours", np.zeros((1, 2), np.float32)),
                        ("reproduction/direction", (np.zeros(2, np.float32), np.zeros(2, np.float32)))):
        _tick_columns(entity, [row])


@dataclass
class _TickRows:
    """Ticks of one entity in one episode, not sent yet: the reproduction timeline, the tick, the data."""

    episode: int
    steps: list = field(default_factory=list)
    ticks: list = field(default_factory=list)
    rows: list = field(default_factory=list)


def _tick_columns(entity: str, rows: list) -> list:
    """The component columns of ``rows`` of one of the per-tick entities, one row per tick."""
    def repeat(value, n):
        return np.tile(np.asarray(value), (n, 1)) if np.ndim(value) else np.full(n, value, dtype=np.float32)

    if entity == "reproduction/neighbours":
        points = np.concatenate(rows)
        radius, colour = _NEIGHBOURS
        return rr.Points2D.columns(positions=points, radii=repeat(radius, len(points)),
                                   colors=repeat(colour, len(points))).partition([len(r) for r in rows])
    if entity == "reproduction/direction":
        return rr.Arrows2D.columns(origins=np.array([o for o, _ in rows]), vectors=np.array([v for _, v in rows]),
                                   colors=repeat(_DIRECTION, len(rows)))
    if entity == "reproduction/hand":
        radius, colour = _HAND
        return rr.Points2D.columns(positions=np.array(rows), radii=repeat(radius, len(rows)),
                                   colors=repeat(colour, len(rows)))
    return rr.LineStrips2D.columns(strips=rows, colors=repeat(_PATH, len(rows)))


# --------------------------------------------------------------------- reading a run back


@dataclass
class RecordedEpisode:
    """One reproduction as a recording holds it.

    Attributes
    ----------
    episode : int
    path : array, shape (ticks + 1, 2)
        The hand's path.
    object_position : array, shape (2,) or None
    ideal_shape : array, shape (n, 2) or None
        The outline the scene was set for (the evaluator's view).
    selected_task : int or None
        Index among the tasks found (the learner's choice).
    framing : str or None
    neighbours : dict of int to array, shape (N, 2)
        The local samples ILO-GMR used at each tick, placed in the scene.
    score : dict
        The demonstrator's scored outcome (``success``, ``ticks``, ``laps``,
        ``reproduction_error``, the true ``task`` and the ``selected_task``
        found-task name, ...).
    """

    episode: int
    path: np.ndarray | None = None
    object_position: np.ndarray | None = None
    ideal_shape: np.ndarray | None = None
    selected_task: int | None = None
    framing: str | None = None
    neighbours: dict = field(default_factory=dict)
    score: dict = field(default_factory=dict)


@dataclass
class RecordedRun:
    """What a recording holds, as plain arrays (:func:`load`).

    Attributes
    ----------
    memberships : array, shape (n_steps + 1, n_demos, n_candidates)
        Every grouping step, step 0 the initial memberships. A teaching
        session records one grouping per demonstration, one after the other
        on the ``grouping_step`` timeline: these are the last one's steps
        (every one is in ``arrivals``).
    tension, mass : array, shape (n_steps + 1, n_candidates)
    labels : array of int, shape (n_demos,) or None
        Each demonstration's task found.
    framings : list of str or None
        Each task's framing.
    demonstration_ids : list of str
    demonstrations : list of array, shape (n_samples, 2)
        The hand paths as given (demonstrator), or as grouped (learner).
    objects : array, shape (n_demos, 2) or None
    speech : array, shape (n_demos, k) or None
        The demonstrations' speech vectors (as the demonstrator recorded them).
    framed : dict of str to list of array, shape (n_samples, 2)
        Each demonstration's path seen in each framing of the grouping.
    episodes : list of RecordedEpisode
    arrivals : dict of int to array, shape (n_steps + 1, arrival, arrival)
        For an incremental grouping, the memberships of each regrouping,
        by the number of demonstrations held then.
    """

    memberships: np.ndarray
    tension: np.ndarray
    mass: np.ndarray
    labels: np.ndarray | None
    framings: list | None
    demonstration_ids: list
    demonstrations: list
    objects: np.ndarray | None
    speech: np.ndarray | None
    framed: dict
    episodes: list
    arrivals: dict = field(default_factory=dict)

    def certainty(self, high: float = 0.95, low: float = 0.005) -> np.ndarray:
        """Fraction of memberships above ``high`` or below ``low`` at each step, shape (n_steps + 1,)
        (the paper's figure 2)."""
        m = self.memberships
        return np.mean((m > high) | (m < low), axis=(1, 2))


#: The Rerun components :func:`load` reads, named by Rerun's own archetype descriptors; a
#: dataframe column is ``<entity path>:<component>`` (:meth:`rerun.catalog.Schema.column_for`).
_TENSOR = rr.Tensor.descriptor_data().component
_SCALARS = rr.Scalars.descriptor_scalars().component
_STRIPS = rr.LineStrips2D.descriptor_strips().component
_STRIP_LABELS = rr.LineStrips2D.descriptor_labels().component
_POSITIONS = rr.Points2D.descriptor_positions().component


class _Query:
    """One dataframe query of a recording: a row per value of a timeline, a column per entity and component.

    Parameters
    ----------
    store : rerun.chunk.ChunkStore
    index : str or None
        The timeline; None for the static data (one row). A timeline the
        recording lacks gives no rows.
    contents : list of str
        Entity path filters (``/grouping/**``: the entity and all below it).
    """

    def __init__(self, store: ChunkStore, index: str | None, contents: list[str]) -> None:
        self.schema = store.schema()
        self.table = None
        if index is None or index in {c.name for c in self.schema.index_columns()}:
            try:
                self.table = store.reader(index=index, contents=contents).to_arrow_table()
            except ModuleNotFoundError as exc:  # Rerun's dataframe queries run on DataFusion
                raise ValueError(f"reading a recording needs the {exc.name!r} package "
                                 "(pip install 'rerun-sdk[catalog]')") from None
        self.rows = 0 if self.table is None else self.table.num_rows

    def _column(self, name: str | None):
        return None if name is None or self.table is None or name not in self.table.column_names \
            else self.table.column(name)

    def _component(self, entity: str, component: str):
        found = self.schema.column_for(entity, component)
        return self._column(None if found is None else found.name)

    def values(self, entity: str, component: str) -> list:
        """The component of ``entity`` on each row, as Python values (None where it was not logged)."""
        column = self._component(entity, component)
        return [None] * self.rows if column is None else column.to_pylist()

    def timeline(self, name: str) -> list:
        """The value of timeline ``name`` on each row (None where the row has none)."""
        column = self._column(name)
        return [None] * self.rows if column is None else column.to_pylist()

    def points(self, entity: str) -> list:
        """The ``Points2D`` positions of ``entity`` on each row: array, shape (n, 2), or None where none were logged.

        Through numpy rather than Python lists: the local samples of every tick
        are most of a recording.
        """
        column = self._component(entity, _POSITIONS)
        if column is None:
            return [None] * self.rows
        rows = column.combine_chunks()
        xy = rows.values.flatten().to_numpy(zero_copy_only=False).astype(float).reshape(-1, 2)
        bounds = rows.offsets.to_numpy()
        valid = rows.is_valid().to_numpy(zero_copy_only=False)
        return [xy[a:b] if ok else None for a, b, ok in zip(bounds[:-1], bounds[1:], valid)]


def _tensor(batch) -> np.ndarray:
    """The array of a batch of one ``TensorData`` (its shape and its buffer)."""
    return np.asarray(batch[0]["buffer"], dtype=float).reshape(batch[0]["shape"])


def _first(values):
    return values[0] if isinstance(values, list) and len(values) == 1 else values


def _only(rows: list):
    """The value on the one row of a static query (None if there is none)."""
    return rows[0] if rows else None


def _open(path: Path) -> ChunkStore:
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    try:
        return RrdReader(str(path)).stream().collect()
    except Exception as exc:  # noqa: BLE001 - whatever the reader says, in one line
        raise ValueError(f"{path} is not a Rerun recording ({str(exc).splitlines()[0][:200]})") from None


def load(path: str | Path) -> RecordedRun:
    """Read a recording (``.rrd``) back as data: the grouping, the demonstrations, the episodes.

    Works on a recording of ``imitlang run`` (merged from the processes), of
    one role, of ``imitlang teach``, or of ``imitlang group --record``; it
    needs nothing but the file. It reads through Rerun's dataframe queries
    (:meth:`rerun.chunk.ChunkStore.reader`: one row per value of a timeline,
    the last value logged at it), by the entities of ``docs/recordings.md``
    and the components of Rerun's archetypes: the static data, then the
    grouping by ``grouping_step``, what is logged once an episode by
    ``episode``, and the local samples by ``reproduction_tick``.

    Raises
    ------
    ValueError
        The file is missing or is not a Rerun recording (one line naming it).
    """
    path = Path(path)
    store = _open(path)
    entities = store.schema().entity_paths()

    static = _Query(store, None, ["/demonstrations/**", "/speech/demonstration_vectors", "/grouping/**"])
    demos, ids = [], []
    if strips := _only(static.values("/demonstrations/paths", _STRIPS)):
        demos = [np.asarray(s, dtype=float) for s in strips]
        ids = list(_only(static.values("/demonstrations/paths", _STRIP_LABELS)) or [])
    objects = _only(static.points("/demonstrations/objects"))
    speech = _only(static.values("/speech/demonstration_vectors", _TENSOR))
    speech = _tensor(speech) if speech else None
    framed = {}
    for entity in entities:
        if entity.startswith("/grouping/framing_") and entity.endswith("/demos"):
            if strips := _only(static.values(entity, _STRIPS)):
                framed[entity.split("/")[2][len("framing_"):]] = [np.asarray(s, dtype=float) for s in strips]
                ids = ids or list(_only(static.values(entity, _STRIP_LABELS)) or [])

    grouping = _Query(store, "grouping_step", ["/grouping/memberships", "/grouping/tension", "/grouping/mass",
                                               "/grouping/tasks", "/grouping/arrivals/**"])
    step = grouping.timeline("grouping_step")
    steps = {s: _tensor(m) for s, m in zip(step, grouping.values("/grouping/memberships", _TENSOR)) if m}
    tension = {s: v for s, v in zip(step, grouping.values("/grouping/tension", _SCALARS)) if v}
    mass = {s: v for s, v in zip(step, grouping.values("/grouping/mass", _SCALARS)) if v}
    labels = framings = None
    for found, framing in zip(grouping.values("/grouping/tasks", "labels"),
                              grouping.values("/grouping/tasks", "framings")):
        if found is not None:
            labels, framings = np.asarray(found, dtype=int), list(framing)
    arrivals = {}
    for entity in entities:
        if entity.startswith("/grouping/arrivals/"):
            regrouping = {s: _tensor(m) for s, m in zip(step, grouping.values(entity, _TENSOR)) if m}
            if regrouping:
                arrivals[int(entity.split("/")[3])] = np.stack([regrouping[s] for s in sorted(regrouping)])
    arrivals = dict(sorted(arrivals.items()))

    episodes: dict[int, RecordedEpisode] = {}

    def episode(n) -> RecordedEpisode:
        return episodes.setdefault(int(n), RecordedEpisode(int(n)))

    once = _Query(store, "episode", ["/reproduction/selected", "/reproduction/object", "/reproduction/ideal_shape",
                                     "/episodes/**"])
    number = once.timeline("episode")
    selected = [found if found is not None else task  # ``task`` in recordings made before 2026-12-17
                for found, task in zip(once.values("/reproduction/selected", "found_task"),
                                       once.values("/reproduction/selected", "task"))]
    for n, task, framing in zip(number, selected, once.values("/reproduction/selected", "framing")):
        if task is not None:
            episode(n).selected_task, episode(n).framing = int(_first(task)), str(_first(framing))
    for n, position in zip(number, once.points("/reproduction/object")):
        if position is not None and len(position):
            episode(n).object_position = position[0]
    for n, outline in zip(number, once.values("/reproduction/ideal_shape", _STRIPS)):
        if outline:
            episode(n).ideal_shape = np.asarray(outline[0], dtype=float)
    for entity in entities:
        if entity.startswith("/episodes/") and entity.endswith("/path"):
            for n, strips in zip(number, once.values(entity, _STRIPS)):
                if strips:
                    episode(n).path = np.asarray(strips[0], dtype=float)
        elif entity.startswith("/episodes/") and entity.endswith("/score"):
            fields = {c.component: once.values(entity, c.component)
                      for c in once.schema.columns_for(entity_path=entity)}
            for row, n in enumerate(number):
                if any(values[row] is not None for values in fields.values()):
                    episode(n).score = {k: _first(values[row]) for k, values in fields.items()}

    ticks = _Query(store, "reproduction_tick", ["/reproduction/neighbours"])
    for n, tick, neighbours in zip(ticks.timeline("episode"), ticks.timeline("tick"),
                                   ticks.points("/reproduction/neighbours")):
        if neighbours is not None:
            episode(n).neighbours[int(tick)] = neighbours

    if not steps and not episodes and not demos:
        raise ValueError(f"{path} holds no grouping, demonstrations or episodes of imitlang")
    order = sorted(steps)
    if order:  # the last grouping's steps: an earlier one of a teaching session holds fewer demonstrations
        order = [s for s in order if steps[s].shape == steps[order[-1]].shape]
    n_candidates = steps[order[0]].shape[1] if order else 0
    return RecordedRun(
        memberships=np.stack([steps[s] for s in order]) if order else np.zeros((0, 0, 0)),
        tension=np.array([tension.get(s, [np.nan] * n_candidates) for s in order], dtype=float),
        mass=np.array([mass.get(s, [np.nan] * n_candidates) for s in order], dtype=float),
        labels=labels, framings=framings, demonstration_ids=ids, demonstrations=demos, objects=objects,
        speech=speech, framed=framed, episodes=[episodes[k] for k in sorted(episodes)], arrivals=arrivals)
