"""The report (``imitlang.evaluation.report``: summary, format_summary, write_report, through ``imitlang inspect`` and
``imitlang report``) on a recording made in this process: what they say and draw.

The recording is seed 0 of paper2010 with oracle speech, two reproduction
scenes of it, written with :class:`imitlang.io.recording.Recorder` as the
roles of ``imitlang run`` write theirs (the learner's demonstrations,
grouping steps, result, selections and predictions; the robot's ticks and
paths; the demonstrator's ideal shapes and scores), in one file.
"""

import pytest

from imitlang.evaluation.dataset import make_demonstrations, make_scenes
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.report import format_summary, summary
from imitlang.evaluation.scoring import majority_labels, score_episode
from imitlang.io.recording import Recorder, load
from imitlang.learning.multitask_learner import Learner, learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.control import Episode, reproduce
from imitlang.world.ideal_shape import IdealShape
from imitlang.world.scenario import load_scenario
from imitlang.world.simulated_robot import SimulatedRobot

SEED = 0


def _record(path) -> dict:
    """Write the recording; returns what was recorded, as the tests expect to read it back."""
    scenario = load_scenario("paper2010")
    hearing = OracleHearing(scenario.trigger_words)
    config = learner_config("default")
    streams = SeedStreams.from_seed(SEED)
    demos, plan = make_demonstrations(scenario, hearing, streams)
    recorder = Recorder("report-test", path, blueprint_framings=[f.name for f in config.grouping.framings])
    learner = Learner(config, streams.learner, SEED)
    for d in demos:
        learner.add_demonstration(d)
    recorder.demonstrations(demos, config.grouping.framings)
    result = learner.learn(recorder.grouping_state)
    steps = len(result.history) - 1
    framings = [t.framing.name for t in learner.tasks]
    recorder.grouping_result(f"**{result.n_tasks} tasks found**", steps, result.labels, framings)
    found_as = majority_labels(result.labels, [t.name for t in plan], result.n_tasks)
    scenes = make_scenes(scenario, hearing, streams)
    step, successes = steps + 1, []
    for scene in (scenes[0], scenes[-1]):  # the first scene of task a, the last of task e
        shape = IdealShape.in_scene(scene.task, scene.object_position)
        recorder.ideal_shape(scene.episode, step, shape.outline)
        selection = learner.select(scene.context)
        policy = learner.policy(selection.task, scene.episode)
        # The selection without its task: Rerun keeps one type per AnyValues name in a process, and the
        # score's task (a name) would be dropped after an index (in a run the learner and the demonstrator
        # are two processes).
        recorder.selection(scene.episode, step, f"task {selection.task}")
        episode = Episode(SimulatedRobot(scene.hand_start, scene.object_position), scenario.reproduction_ticks,
                          shape.stop_rule())

        def on_tick(tick, hand, prediction, scene=scene, episode=episode):
            recorder.prediction(scene.episode, tick, step + tick, hand, prediction.direction, prediction.amplitude,
                                policy.in_scene(prediction.neighbours, scene.object_position))
            recorder.robot_tick(scene.episode, tick, step + tick, episode.path, scene.object_position)

        path = reproduce(policy, episode, on_tick)
        ticks = len(path) - 1
        recorder.episode_end(scene.episode, ticks, step + ticks, path)
        score = score_episode(scene.episode, scene.task, scene.object_position, found_as[selection.task],
                              selection.framing.name, path)
        recorder.result(scene.episode, ticks, step + ticks, "scored", score.model_dump())
        successes.append(score.success)
        step += ticks + 1
    recorder.close()
    return {"demonstrations": len(demos), "steps": steps, "labels": result.labels.tolist(), "framings": framings,
            "episodes": [s.episode for s in (scenes[0], scenes[-1])], "tasks": ["a", "e"], "successes": successes,
            "ticks": scenario.reproduction_ticks}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("recording") / "run.rrd"
    return path, _record(path)


def test_the_summary_holds_the_grouping_and_the_episodes_recorded(recorded):
    path, truth = recorded
    s = summary(load(path))
    assert s["demonstrations"] == truth["demonstrations"] == 20
    assert s["grouping_steps"] == truth["steps"]
    assert s["tasks_found"] == 5 and s["labels"] == truth["labels"] and s["framings"] == truth["framings"]
    assert 0.9 <= s["certain_fraction"] <= 1.0  # seed 0 settles (the grouping's own test checks the rule)
    assert [e["episode"] for e in s["episodes"]] == truth["episodes"]
    assert [e["task"] for e in s["episodes"]] == truth["tasks"]
    assert [e["success"] for e in s["episodes"]] == truth["successes"]
    assert all(0 < e["ticks"] <= truth["ticks"] and e["framing"] in ("absolute", "object") for e in s["episodes"])
    assert truth["successes"] == [True, True]  # the learner of seed 0 reproduces both (the episodes end by laps)
    assert s["reproduction_success"] == sum(truth["successes"]) / 2


def test_the_formatted_summary_is_one_line_per_task_and_per_episode(recorded):
    path, truth = recorded
    s = summary(load(path))
    lines = format_summary("run", s).splitlines()
    assert lines[0] == (f"run: 20 demonstrations, {truth['steps']} grouping steps, 5 tasks found, "
                        f"certain fraction {s['certain_fraction']:.3f}")
    for t, framing in enumerate(truth["framings"]):
        members = [i for i, label in enumerate(truth["labels"]) if label == t]
        assert lines[1 + t] == f"  task {t}: {framing:<9} demonstrations {members}"
    episodes = lines[7:9]
    assert [line.split()[:2] for line in episodes] == [[str(e), t] for e, t in zip(truth["episodes"], truth["tasks"])]
    assert [line.split()[-1] for line in episodes] == ["success" if ok else "failure" for ok in truth["successes"]]
    assert lines[-1] == f"  reproduced: {50 * sum(truth['successes']):.1f}% of 2 episodes"


def test_format_summary_of_a_recording_without_a_grouping():
    empty = {"demonstrations": 0, "grouping_steps": 0, "tasks_found": None, "labels": None, "framings": None,
             "certain_fraction": None, "episodes": [], "reproduction_success": None}
    assert format_summary("nothing", empty) == "nothing: no grouping recorded"


def test_inspect_prints_and_writes_the_summary_and_names_a_missing_file(recorded, tmp_path, capsys):
    import json

    from imitlang.cli import main

    path, truth = recorded
    assert main(["inspect", str(path), "--json", str(tmp_path / "s.json")]) == 0
    assert capsys.readouterr().out.strip() == format_summary("run", summary(load(path)))
    assert json.loads((tmp_path / "s.json").read_text())["labels"] == truth["labels"]
    assert main(["inspect", str(tmp_path / "nothing.rrd")]) == 2
    assert capsys.readouterr().err.strip() == f"imitlang: error: {tmp_path / 'nothing.rrd'}: no such file"


def test_report_writes_four_figures_and_report_md_two_runs_side_by_side(recorded, tmp_path, capsys):
    """``imitlang report`` (:func:`write_report`) of the recording given twice: the runs are named by their paths."""
    import matplotlib.image

    from imitlang.cli import main

    path, _ = recorded
    assert main(["report", str(path), str(path), "--out", str(tmp_path)]) == 0
    names = ["memberships.png", "tasks.png", "reproductions.png", "local_data.png", "report.md"]
    assert capsys.readouterr().out.startswith(f"wrote {', '.join(names)} in {tmp_path} (")
    for name in names[:4]:
        image = matplotlib.image.imread(tmp_path / name)
        assert min(image.shape[:2]) > 100 and image[..., :3].std() > 0.05, name  # something is drawn
    # a row of figures per run: two rows of 2.4 inches at 80 dpi
    assert matplotlib.image.imread(tmp_path / "memberships.png").shape[0] == 2 * 2.4 * 80
    table = "```\n" + format_summary(str(path), summary(load(path))) + "\n```\n"
    text = (tmp_path / "report.md").read_text()
    assert text.startswith(f"# Report\n\n## {path}\n\n{table}\n## {path}\n\n{table}")
    assert all(f"]({name})" in text for name in names[:4])
