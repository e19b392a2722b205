"""Rerun recordings of a run: the grouping step by step and every reproduction.

The learning code never imports rerun; it hands :class:`GroupingState` objects
to an observer and the services call a :class:`Recorder`. Every process of a
run opens its own :class:`Recorder` with the run id as ``recording_id`` and
saves its own ``.rrd``; the launcher merges them (``rerun rrd merge``) with
the blueprint of :func:`blueprint` into one recording. ``docs/recordings.md``
lists the entities and timelines.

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
from pathlib import Path
from typing import Sequence

import numpy as np

os.environ.setdefault("RERUN_ANALYTICS", "off")
import rerun as rr  # noqa: E402
import rerun.blueprint as rrb  # noqa: E402

__all__ = ["APP_ID", "Recorder", "blueprint", "episode_timeline", "palette", "save_blueprint"]

APP_ID = "imitlang"
PATH_EVERY = 4  # the growing hand path is re-logged every this many ticks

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
        is then a no-op).
    blueprint_framings : sequence of str, optional
        Store the default blueprint (:func:`blueprint`) with these framings in
        the file, for a recording that is not merged with others.
    """

    def __init__(self, run_id: str, path: str | Path | None, blueprint_framings: Sequence[str] | None = None) -> None:
        self.enabled = path is not None
        self._framings: list = []
        self._n_strips: dict[str, int] = {}
        if not self.enabled:
            return
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(APP_ID, recording_id=run_id)
        self.rec.save(str(path), default_blueprint=None if blueprint_framings is None else blueprint(blueprint_framings))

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

    def grouping_result(self, text: str, step: int) -> None:
        """What the grouping found, as markdown, at its last step."""
        if not self.enabled:
            return
        self._grouping_time(step)
        self.rec.log("grouping/result", rr.TextDocument(text, media_type="text/markdown"))

    # -- reproduction ---------------------------------------------------
    def selection(self, episode: int, step: int, text: str, task_points: np.ndarray | None = None) -> None:
        """The task and framing chosen for an episode, and the task's data in the scene.

        Parameters
        ----------
        task_points : array, shape (n_samples, 2), optional
            The task's samples placed in this scene through its framing.
        """
        if not self.enabled:
            return
        self._episode_time(step, episode, 0)
        self.rec.log("reproduction/selection", rr.TextDocument(text, media_type="text/markdown"))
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
        self._episode_time(step, episode, tick)
        self.rec.log("reproduction/neighbours", rr.Points2D(neighbours, radii=0.012, colors=(255, 140, 0)))
        self.rec.log("reproduction/direction",
                     rr.Arrows2D(origins=[hand], vectors=[np.asarray(direction) * max(10 * amplitude, 0.1)],
                                 colors=(220, 30, 30)))

    def robot_tick(self, episode: int, tick: int, step: int, path: np.ndarray, object_position) -> None:
        """The robot after a tick; ``path`` has shape (tick + 1, 2)."""
        if not self.enabled:
            return
        self._episode_time(step, episode, tick)
        if tick == 0:
            self.rec.log("reproduction/object", rr.Points2D([object_position], radii=0.05, colors=(40, 40, 200)))
        self.rec.log("reproduction/hand", rr.Points2D([path[-1]], radii=0.03, colors=(20, 160, 20)))
        if tick % PATH_EVERY == 0:
            self.rec.log("reproduction/path", rr.LineStrips2D([path], colors=(20, 160, 20)))

    def episode_end(self, episode: int, tick: int, step: int, path: np.ndarray) -> None:
        """The whole path of an episode, shape (ticks + 1, 2)."""
        if not self.enabled:
            return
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
                                     if isinstance(v, (bool, int, float)) or v is None}))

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
            self.rec.send_columns(f"{prefix}/{name}", indexes=[rr.TimeColumn("sound_sample", sequence=np.arange(len(wave)))],
                                  columns=rr.Scalars.columns(scalars=wave))

    def close(self) -> None:
        """Flush and close the file."""
        if self.enabled:
            self.rec.flush()
            self.rec.disconnect()
            self.enabled = False
