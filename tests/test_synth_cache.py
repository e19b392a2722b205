"""The cache of synthesized sounds (issue 26, item 1): keys, atomic entries, damage, eviction, and the same results."""

import json
import os

import numpy as np
import pytest

from imitlang.cli import build_parser, main
from imitlang.evaluation.setup import experiment_setup, make_hearing
from imitlang.numerics.seeds import SeedStreams
from imitlang.speech import espeak, synth_cache
from imitlang.speech.espeak import Request
from imitlang.speech.synth_cache import (
    SoundCache,
    cache_folder,
    entry_path,
    evict,
    folder_entries,
    read_entry,
    request_key,
    write_entry,
)
from imitlang.world.scenario import load_scenario

ENGINE = {"engine": "espeak-ng", "version": "1.52.0", "loader": "0.2.4", "sample_rate": 22050, "deterministic": True}
REQUEST = Request("flower", "en+m3", 160, 50, 50)


class FakeEngine:
    """A stand-in for espeak-ng that counts what it is asked for: a wave that depends on every parameter."""

    def __init__(self):
        self.requests = []

    def __call__(self, requests, processes=None):
        self.requests += list(requests)
        return [(np.full(100 + len(r.text), (r.rate + r.pitch + r.pitch_range) / 1000, np.float32), 22050)
                for r in requests]


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    """An empty cache folder, named by ``IMITLANG_CACHE_DIR`` for everything made in the test."""
    monkeypatch.setenv(synth_cache.CACHE_DIR_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache" / "sounds"


@pytest.fixture
def forks(monkeypatch):
    """How many children espeak-ng synthesized in (one per utterance made, cached or not)."""
    count = [0]
    fork_child = espeak._fork_child

    def counted(*args):
        count[0] += 1
        return fork_child(*args)

    monkeypatch.setattr(espeak, "_fork_child", counted)
    return count


needs_fork = pytest.mark.skipif(not espeak.DETERMINISTIC, reason="no os.fork: espeak-ng is not bit-reproducible")


# -- keys and folder ------------------------------------------------------------------------------------------------
def test_the_key_changes_with_every_parameter_and_with_the_engine():
    base = request_key(REQUEST, ENGINE)
    assert base == request_key(tuple(REQUEST), dict(ENGINE)) and len(base) == 64
    variants = [request_key(REQUEST._replace(**{field: value}), ENGINE) for field, value in
                [("text", "flowers"), ("voice", "en+f2"), ("rate", 161), ("pitch", 51), ("pitch_range", 49)]]
    variants += [request_key(REQUEST, {**ENGINE, field: value}) for field, value in
                 [("version", "1.51.1"), ("loader", "0.2.5"), ("sample_rate", 16000), ("deterministic", False)]]
    assert len({base, *variants}) == 1 + len(variants)


def test_the_key_changes_with_the_format_version(monkeypatch):
    before = request_key(REQUEST, ENGINE)
    monkeypatch.setattr(synth_cache, "FORMAT_VERSION", synth_cache.FORMAT_VERSION + 1)
    assert request_key(REQUEST, ENGINE) != before


def test_the_folder_is_the_environment_variables_or_the_users_cache_folder(tmp_path):
    assert cache_folder({synth_cache.CACHE_DIR_ENV: str(tmp_path)}) == tmp_path / "sounds"
    default = cache_folder({})
    assert default.name == "sounds" and default.parent.name == "imitlang"


# -- entries --------------------------------------------------------------------------------------------------------
def test_an_entry_gives_back_the_very_samples(tmp_path):
    wave = np.random.default_rng(0).standard_normal(5000).astype(np.float32)
    path = entry_path(tmp_path, "k")
    size = write_entry(path, wave, 22050)
    assert size == path.stat().st_size
    back, rate = read_entry(path)
    assert rate == 22050 and back.dtype == np.float32 and back.tobytes() == wave.tobytes()


def test_an_entry_is_written_whole_or_not_at_all(tmp_path, monkeypatch):
    path = entry_path(tmp_path, "k")
    write_entry(path, np.ones(10, np.float32), 22050)
    replaced = []
    real_replace = os.replace
    monkeypatch.setattr(synth_cache.os, "replace", lambda a, b: (replaced.append((a, b)), real_replace(a, b)))
    write_entry(path, np.zeros(10, np.float32), 22050)
    (source, target), = replaced
    assert os.path.dirname(source) == str(tmp_path) and target == path  # a temporary of the same folder, renamed

    def half_then_fail(f, **arrays):
        f.write(b"PK\x03\x04 half an entry")
        raise OSError("disk full")

    monkeypatch.setattr(synth_cache.np, "savez", half_then_fail)
    with pytest.raises(OSError, match="disk full"):
        write_entry(path, np.full(10, 2, np.float32), 22050)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temporary left behind
    assert read_entry(path)[0].tolist() == [0.0] * 10  # the entry before is untouched


@pytest.mark.parametrize("damage", ["flip", "truncate", "garbage", "empty", "wrong-type"])
def test_a_damaged_entry_is_made_again_and_rewritten(tmp_path, damage):
    engine = FakeEngine()
    cache = SoundCache(tmp_path, engine=engine, engine_info=ENGINE)
    wave, _ = cache.synthesize(*REQUEST)
    path = entry_path(tmp_path, cache.key(REQUEST))
    data = bytearray(path.read_bytes())
    if damage == "flip":
        data[len(data) // 2] ^= 0xFF
    elif damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "garbage":
        data = bytearray(b"not a sound at all")
    elif damage == "empty":
        data = bytearray()
    path.write_bytes(bytes(data))
    if damage == "wrong-type":
        write_entry(path, np.zeros((2, 3), np.float32), 22050)
    assert read_entry(path) is None
    again, rate = cache.synthesize(*REQUEST)  # no error: made anew
    assert len(engine.requests) == 2 and again.tobytes() == wave.tobytes() and rate == 22050
    assert read_entry(path)[0].tobytes() == wave.tobytes()  # and rewritten


def test_a_folder_that_cannot_be_written_only_stops_the_caching(tmp_path, caplog):
    (tmp_path / "file").write_text("not a folder")
    engine = FakeEngine()
    cache = SoundCache(tmp_path / "file" / "sounds", engine=engine, engine_info=ENGINE)
    first, second = cache.synthesize(*REQUEST), cache.synthesize(*REQUEST)
    assert first[0].tobytes() == second[0].tobytes() and len(engine.requests) == 2
    assert "cannot write the cache of sounds" in caplog.text


# -- eviction -------------------------------------------------------------------------------------------------------
def test_eviction_keeps_the_limit_and_removes_the_least_recently_used(tmp_path):
    sizes = {}
    for i in range(6):
        path = entry_path(tmp_path, f"e{i}")
        sizes[path.name] = write_entry(path, np.zeros(1000, np.float32), 22050)
        os.utime(path, ns=(10**18 + i * 10**9, 10**18 + i * 10**9))  # e0 oldest ... e5 newest
    assert read_entry(entry_path(tmp_path, "e0")) is not None  # reading e0 makes it the most recently used
    assert [p.name for _, _, p in folder_entries(tmp_path)] == [f"e{i}.npz" for i in (1, 2, 3, 4, 5, 0)]
    one = sizes["e0.npz"]
    assert evict(tmp_path, 6 * one) == (6 * one, [])  # within the limit: nothing removed
    kept, removed = evict(tmp_path, 4 * one)
    assert [p.name for p in removed] == ["e1.npz", "e2.npz"] and kept == 4 * one
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e0.npz", "e3.npz", "e4.npz", "e5.npz"]
    kept, removed = evict(tmp_path, 3 * one, target_bytes=one)
    assert [p.name for p in removed] == ["e3.npz", "e4.npz", "e5.npz"] and kept == one


def test_a_cache_stays_within_its_limit_and_keeps_what_it_just_used(tmp_path):
    engine = FakeEngine()
    one = write_entry(tmp_path / "probe.npz", np.zeros(106, np.float32), 22050)
    (tmp_path / "probe.npz").unlink()
    cache = SoundCache(tmp_path, limit_bytes=5 * one, engine=engine, engine_info=ENGINE)
    for rate in range(100, 120):
        cache.synthesize("flower", "en+m3", rate, 50, 50)
        assert sum(size for _, size, _ in folder_entries(tmp_path)) <= 5 * one
    kept = {p.name for _, _, p in folder_entries(tmp_path)}
    assert entry_path(tmp_path, cache.key(REQUEST._replace(rate=119))).name in kept  # the newest stays
    assert entry_path(tmp_path, cache.key(REQUEST._replace(rate=100))).name not in kept  # the oldest went


def test_an_unfinished_write_is_cleared_once_stale(tmp_path):
    stale, fresh = tmp_path / ".abc-1.tmp", tmp_path / ".abc-2.tmp"
    for path in (stale, fresh):
        path.write_bytes(b"half")
    os.utime(stale, (1, 1))
    evict(tmp_path, 1 << 20)
    assert not stale.exists() and fresh.exists()


# -- espeak-ng through the cache ------------------------------------------------------------------------------------
@needs_fork
def test_a_second_synthesis_of_a_cached_word_does_not_call_the_engine(tmp_path, forks):
    direct, rate = espeak.synthesize(*REQUEST)
    assert forks[0] == 1
    cache = SoundCache(tmp_path)
    first, _ = cache.synthesize(*REQUEST)
    assert forks[0] == 2 and (cache.hits, cache.misses) == (0, 1)
    second, second_rate = SoundCache(tmp_path).synthesize(*REQUEST)  # another cache object on the folder
    assert forks[0] == 2  # read back: no synthesis
    assert direct.tobytes() == first.tobytes() == second.tobytes() and rate == second_rate == 22050


@needs_fork
def test_many_at_once_are_the_same_as_one_at_a_time(tmp_path, forks):
    requests = [Request(w, v, r, p, i) for w, v, r, p, i in [
        ("flower", "en+m3", 160, 50, 50), ("triangle", "en+f2", 190, 30, 70), ("point", "en-us+m1", 130, 66, 41),
        ("flower", "en+m3", 160, 50, 50), ("table", "en-gb-x-rp+m2", 200, 35, 60)]]
    serial = [espeak.synthesize(*r) for r in requests]
    parallel = espeak.synthesize_many(requests, processes=3)
    assert [w.tobytes() for w, _ in parallel] == [w.tobytes() for w, _ in serial]
    cache = SoundCache(tmp_path)
    cache.synthesize(*requests[1])  # one of them there already
    forks[0] = 0
    cached = cache.synthesize_many(requests, processes=2)
    assert forks[0] == 3  # the duplicate made once, the one there not at all
    assert [w.tobytes() for w, _ in cached] == [w.tobytes() for w, _ in serial]
    assert cached[0][0] is not cached[3][0]  # each caller its own array
    forks[0] = 0
    assert [w.tobytes() for w, _ in cache.synthesize_many(requests)] == [w.tobytes() for w, _ in serial]
    assert forks[0] == 0


def test_what_cannot_be_synthesized_is_refused_and_not_cached(tmp_path):
    cache = SoundCache(tmp_path)
    with pytest.raises(ValueError, match="empty text"):
        cache.synthesize("  ")
    with pytest.raises(ValueError, match="does not know the voice"):
        cache.synthesize("flower", "xx-no-such-voice")
    with pytest.raises(ValueError, match="does not know the voice"):
        espeak.synthesize_many([REQUEST, REQUEST._replace(voice="xx-no-such-voice")], processes=2)
    assert folder_entries(tmp_path) == []


# -- the options, and the speech of a seed the same with and without the cache --------------------------------------
def test_no_cache_reaches_the_synthesizer(cache_dir):
    args = build_parser().parse_args(["evaluate", "--seeds", "0"])
    assert args.no_cache is False
    assert experiment_setup(args, 0)[2].source.cache.folder == cache_dir
    args = build_parser().parse_args(["evaluate", "--seeds", "0", "--no-cache"])
    assert experiment_setup(args, 0)[2].source.cache is None
    for command in (["speech-eval"], ["run"], ["demonstrator", "--run", "r"]):
        assert build_parser().parse_args([*command, "--no-cache"]).no_cache is True


def _environment(scenario, cache):
    """The sounds seed 0 hears before learning (the first 50 of its speech stream), as the evaluation makes them."""
    source = make_hearing(scenario, "audio", cache=cache).source
    sounds = source.environment_sample(scenario.speech.environment_sounds, scenario.trigger_words,
                                       SeedStreams.from_seed(0).speech)
    return [(s.word, s.settings, s.wave) for s in sounds]


@needs_fork
def test_the_sounds_of_a_seed_are_the_same_cold_warm_and_without_the_cache(cache_dir, forks):
    scenario = load_scenario("paper2010")
    cold = _environment(scenario, True)
    made = forks[0]
    assert made == sum(word is not None for word, _, _ in cold) == 47  # 3 of the 50 are silences
    assert 0 < len(folder_entries(cache_dir)) <= made
    warm = _environment(scenario, True)
    assert forks[0] == made  # nothing synthesized
    entries = {p.name: mtime for mtime, _, p in folder_entries(cache_dir)}
    bypassed = _environment(scenario, False)
    assert forks[0] == 2 * made  # all made anew, and the cache neither read nor written:
    assert {p.name: mtime for mtime, _, p in folder_entries(cache_dir)} == entries
    for other in (warm, bypassed):
        assert [(w, s) for w, s, _ in other] == [(w, s) for w, s, _ in cold]
        assert [x.tobytes() for _, _, x in other] == [x.tobytes() for _, _, x in cold]


@pytest.mark.slow
@needs_fork
def test_evaluate_writes_the_same_results_cold_warm_and_without_the_cache(cache_dir, tmp_path, forks):
    def evaluate(name, *extra):
        out = tmp_path / f"{name}.json"
        assert main(["evaluate", "--scenario", "paper2010", "--seeds", "0", "--json", str(out), *extra]) == 0
        return json.loads(out.read_text())

    cold = evaluate("cold")  # the environment, the demonstrations and the scenes: every sound of the seed
    made = forks[0]
    assert made == 87
    assert evaluate("warm") == cold and forks[0] == made
    entries = sorted(p.name for _, _, p in folder_entries(cache_dir))
    assert evaluate("no-cache", "--no-cache") == cold and forks[0] == 2 * made
    assert sorted(p.name for _, _, p in folder_entries(cache_dir)) == entries
