"""Teach a running ``imitlang teach`` through the page's HTTP API, and time each answer.

What the page does, without a browser: skip the environment sounds (the
synthesizer's), draw ``--per-task`` circles around the object with "flower"
said by the synthesizer and as many squares on the table with "point"
(paper2010's tasks a and c as its simulated demonstrator draws them), each
from the hand's start the page offers, then ask for a reproduction with
each word. Prints the time of every request and the tasks the learner found
(the figures of docs/teaching.md).

Run::

    imitlang teach --port 0 --url-file teach.url &
    python tools/teach_api.py teach.url [--per-task 3]
"""

from __future__ import annotations

import argparse
import json
import time
import urllib.error
import urllib.request

import numpy as np

from imitlang.world.hand_paths import demonstrate
from imitlang.world.scenario import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("url_file")
    parser.add_argument("--per-task", type=int, default=3)
    args = parser.parse_args()
    base, token = open(args.url_file).read().strip().split("/?token=")

    def call(path, body=None):
        request = urllib.request.Request(base + path, data=None if body is None else json.dumps(body).encode(),
                                         headers={"X-Imitlang-Token": token, "Content-Type": "application/json"})
        start = time.perf_counter()
        try:
            with urllib.request.urlopen(request, timeout=300) as r:
                answer = json.loads(r.read())
        except urllib.error.HTTPError as exc:
            answer = json.loads(exc.read())
        return answer, time.perf_counter() - start

    answer, seconds = call("/api/environment", {"sounds": []})
    print(f"environment: {answer} in {seconds:.2f} s")
    scenario = load_scenario("paper2010")
    tasks = {t.name: t for t in scenario.tasks}
    position = call("/api/next")[0]
    for k in range(2 * args.per_task):
        task = tasks["a" if k < args.per_task else "c"]  # a circle round the object, a square on the table
        word = task.trigger_word
        path = demonstrate(task, np.array(position["hand"]), np.array(position["object"]), scenario.noise,
                           np.random.default_rng(k))
        points = np.c_[path, np.linspace(0.0, 2.0, len(path))].tolist()
        answer, seconds = call("/api/demonstration", {"said": "synthesizer", "word": word, "points": points,
                                                      "object": position["object"]})
        learned = answer.get("learned")
        print(f"demonstration {k} ({word}): {seconds:.2f} s; "
              + (f"{learned['n_tasks']} tasks, labels {learned['labels']}" if learned else answer.get("error", "")))
        position = call("/api/next")[0]
    for word in ("flower", "point"):
        answer, seconds = call("/api/reproduce", {"said": "synthesizer", "word": word, "hand": position["hand"],
                                                  "object": position["object"]})
        print(f"reproduce with {word!r}: task {answer.get('task')} ({answer.get('framing')}) in {seconds:.2f} s")
        start = time.perf_counter()
        while call("/api/state")[0]["moving"] is not None:  # the robot's episode
            time.sleep(0.2)
        print(f"  the robot's episode took {time.perf_counter() - start:.1f} s more")


if __name__ == "__main__":
    main()
