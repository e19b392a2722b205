"""Speech sources and hearing from them (synthesizer and FSDD)."""

import functools
import json

import numpy as np
import pytest

from imitlang.speech import SynthesizerSource, WavDirectorySource, make_source
from imitlang.speech.hearing import AudioHearing

SYNTH_WORDS = ["flower", "triangle", "point"]


def hear(source, words, rng, trigger_words, n_environment=50, k=3):
    """An AudioHearing that has heard the demonstrations' ``words``; their vectors as ``.speech``."""
    hearing = AudioHearing(source, trigger_words, n_environment, k)
    hearing.speech = hearing.hear_demonstrations(words, rng)
    return hearing


def _cluster_words(exp):
    """Word of each prototype: the majority word of its environment cluster."""
    words = []
    for c in range(exp.encoder.k):
        ws = [exp.environment[i].word for i in np.flatnonzero(exp.encoder.labels_ == c)]
        words.append(max(set(ws), key=lambda w: (ws.count(w), str(w))))
    return words


def _identification(exp, words, n_each, rng, with_separability=False):
    """Share of utterances whose nearest prototype is labelled with their word.

    With ``with_separability``, also the mean over the words of d' on the
    word's own prototype dimension: (mean over the word's utterances - mean
    over the other words' utterances) / pooled standard deviation.
    """
    proto_words = _cluster_words(exp)
    hits = 0
    vectors = {}
    for w in words:
        vectors[w] = []
        for _ in range(n_each):
            _, v = exp.hear(w, rng)
            hits += proto_words[int(np.argmax(v))] == w
            vectors[w].append(v)
    rate = hits / (n_each * len(words))
    if not with_separability:
        return rate
    dprimes = []
    for w in words:
        if w not in proto_words:
            dprimes.append(0.0)
            continue
        j = proto_words.index(w)
        same = np.array(vectors[w])[:, j]
        other = np.concatenate([np.array(vectors[o])[:, j] for o in words if o != w])
        dprimes.append((same.mean() - other.mean()) / np.sqrt((same.var() + other.var()) / 2 + 1e-12))
    return rate, float(np.mean(dprimes))


def test_synth_utterances_differ_and_are_described():
    src = SynthesizerSource(words=SYNTH_WORDS)
    rng = np.random.default_rng(0)
    a, b = src.utterance("flower", rng), src.utterance("flower", rng)
    assert a.sample_rate == 22050 and a.wave.dtype == np.float32 and a.word == "flower"
    assert a.wave.shape != b.wave.shape or not np.allclose(a.wave, b.wave)
    assert a.settings != b.settings
    desc = src.description()
    assert desc["kind"] == "synthesizer" and json.dumps(desc)
    assert len(src.other_words(SYNTH_WORDS)) >= 30


def test_synthesis_is_deterministic():
    from imitlang.speech.espeak import DETERMINISTIC, synthesize

    if not DETERMINISTIC:
        pytest.skip("no os.fork on this platform: espeak-ng output is not bit-reproducible")
    a, _ = synthesize("flower", "en+m3", 160, 50, 50)
    for _ in range(3):  # espeak-ng's own state advances with every synthesis
        synthesize("triangle", "en+f2", 190, 30, 70)
        b, _ = synthesize("flower", "en+m3", 160, 50, 50)
        assert np.array_equal(a, b)


def test_seeded_experiment_is_repeatable():
    def run():
        return hear(make_source("synthesizer", words=SYNTH_WORDS), ["flower", None, "point", "triangle", None],
                    np.random.default_rng(7), SYNTH_WORDS, n_environment=6)

    a, b = run(), run()
    assert np.array_equal(a.speech, b.speech)
    assert [s.word for s in a.demonstration_sounds] == [s.word for s in b.demonstration_sounds]
    assert all(np.array_equal(x.wave, y.wave) for x, y in zip(a.environment, b.environment))
    desc = a.description()["source"]
    assert desc["kind"] == "synthesizer" and desc["deterministic"] is True


def test_environment_composition(tmp_path):
    others = ["table", "apple", "green", "music", "window", "yellow", "garden"]
    _write_wavs(tmp_path, tuple(f"{w}_ann_{i}.wav" for w in SYNTH_WORDS + others for i in range(15)), sr=2000)
    src = WavDirectorySource(tmp_path)
    env = src.environment_sample(50, SYNTH_WORDS, np.random.default_rng(1))
    words = [s.word for s in env]
    assert len(env) == 50
    assert sorted(words.count(w) for w in SYNTH_WORDS) == [13, 14, 14]
    assert words.count(None) == 3
    others = [w for w in words if w is not None and w not in SYNTH_WORDS]
    assert len(others) == 6 and len(set(others)) == 6


@functools.lru_cache(maxsize=None)
def _synth_rates():
    """(identification rate, d') per seed, computed once for the tests below."""
    rates = []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        exp = hear(make_source("synthesizer", words=SYNTH_WORDS), ["flower", None, "point", "triangle", None],
                   rng, SYNTH_WORDS)
        assert exp.speech.shape == (5, 3) and np.all(np.isfinite(exp.speech))
        assert exp.demonstration_sounds[1].word not in SYNTH_WORDS
        assert sorted(_cluster_words(exp)) == sorted(SYNTH_WORDS)
        rates.append(_identification(exp, SYNTH_WORDS, 20, rng, with_separability=True))
        json.dumps(exp.description())
    return tuple(rates)


@pytest.mark.slow
def test_synth_experiment_reaches_target():
    assert np.mean([r for r, _ in _synth_rates()]) >= 0.95


@pytest.mark.slow
def test_synth_speech_vectors_separate_words():
    # d' of each trigger word on its own prototype dimension against the other trigger words
    dprimes = [d for _, d in _synth_rates()]
    assert np.mean(dprimes) >= 4.0, dprimes


def test_make_source_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown speech source kind"):
        make_source("radio")
    with pytest.raises(ValueError, match="path"):
        make_source("directory")
    with pytest.raises(FileNotFoundError, match="--speech-dir .*no such folder"):
        make_source("directory", path=tmp_path / "nope")
    with pytest.raises(FileNotFoundError, match="no WAV file"):
        WavDirectorySource(tmp_path)


def test_random_words_of_the_demonstrations_do_not_repeat_before_all_are_used(tmp_path):
    # 3 trigger words and 7 others (like FSDD digits with 1, 5, 9 as trigger words), four takes each
    names = [f"{w}_ann_{i}.wav" for w in "0123456789" for i in range(4)]
    _write_wavs(tmp_path, tuple(names))
    src = WavDirectorySource(tmp_path)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        words = src.random_other_words(["1", "5", "9"], 8, rng)
        assert len(words) == 8 and not set(words) & {"1", "5", "9"}
        assert len(set(words[:7])) == 7  # a full round of the 7 other words before any repeats
    exp = hear(src, ["1", None, None, None, None, None, None, None, None], np.random.default_rng(0), ["1"],
               n_environment=3, k=1)
    heard = [s.word for s in exp.demonstration_sounds[1:]]
    assert len(set(heard)) == 8  # 9 other words: eight different ones
    assert src.random_other_words(["1"], 0, rng) == []
    with pytest.raises(ValueError, match="no word other than"):
        src.random_other_words(src.words(), 1, rng)


def _write_wavs(folder, names, sr=8000):
    import soundfile

    rng = np.random.default_rng(0)
    for name in names:
        soundfile.write(str(folder / name), (0.1 * rng.standard_normal(sr // 4)).astype(np.float32), sr)


def test_directory_mapping_file_and_exhaustion(tmp_path):
    _write_wavs(tmp_path, ["r1.wav", "r2.wav", "r3.wav"])
    (tmp_path / "map.csv").write_text("file,word,speaker\nr1.wav,flower,ann\nr2.wav,flower,bob\nr3.wav,point,ann\n")
    src = WavDirectorySource(tmp_path, mapping_file=tmp_path / "map.csv")
    assert src.words() == ["flower", "point"] and src.speakers() == ["ann", "bob"]
    rng = np.random.default_rng(0)
    got = {src.utterance("flower", rng).source for _ in range(2)}
    assert len(got) == 2
    with pytest.raises(RuntimeError, match="no unused recording of word 'flower'"):
        src.utterance("flower", rng)
    with pytest.raises(KeyError, match="words present"):
        src.utterance("tulip", rng)
    (tmp_path / "map.json").write_text(json.dumps({"r1.wav": {"word": "a", "speaker": "x"}}))
    assert WavDirectorySource(tmp_path, mapping_file=tmp_path / "map.json").words() == ["a"]


def test_fsdd_parsing_and_no_reuse(fsdd):
    src = WavDirectorySource(fsdd, prototype_speakers=["jackson", "nicolas"])
    assert src.words() == [str(d) for d in range(10)]
    assert src.speakers() == ["jackson", "nicolas", "theo", "yweweler"]
    assert src.utterance_speakers == ["theo", "yweweler"]
    with pytest.raises(KeyError, match=r"words present: \['0', '1'"):
        src.utterance("flower", np.random.default_rng(0))
    rng = np.random.default_rng(0)
    env = src.environment_sample(50, ["1", "5", "9"], rng)
    assert all(s.speaker in ("jackson", "nicolas") for s in env if s.word is not None)
    utt = [src.utterance("1", rng) for _ in range(100)]
    assert all(s.speaker in ("theo", "yweweler") for s in utt)
    paths = [s.source for s in env + utt if s.word is not None]
    assert len(paths) == len(set(paths))
    with pytest.raises(RuntimeError, match="no unused recording"):
        src.utterance("1", rng)
    assert src.description()["kind"] == "directory"


@pytest.mark.slow
def test_fsdd_held_out_speakers_identify_words(fsdd):
    rates = []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        src = WavDirectorySource(fsdd, prototype_speakers=["jackson", "nicolas"])
        exp = hear(src, ["1", None, "5", "9"], rng, ["1", "5", "9"])
        assert all(s.speaker in ("theo", "yweweler") for s in exp.demonstration_sounds)
        # no two trigger words on one prototype
        assert sorted(_cluster_words(exp)) == ["1", "5", "9"], _cluster_words(exp)
        json.dumps(exp.description())
        rates.append(_identification(exp, ["1", "5", "9"], 25, rng))
    assert np.mean(rates) >= 0.95, rates


@pytest.mark.slow
def test_synthesis_is_the_same_in_another_process_whatever_it_did_before():
    # espeak-ng's noise comes from random generators a process shares with
    # other libraries; a seeded experiment must give the same waves in the
    # demonstrator process as in evaluate.
    import hashlib
    import subprocess
    import sys

    code = (
        "import ctypes, hashlib, sys\n"
        "from imitlang.speech.espeak import synthesize\n"
        "libc = ctypes.CDLL(None)\n"
        "[libc.rand() for _ in range(int(sys.argv[1]))]\n"
        "print(hashlib.md5(synthesize('triangle', 'en+f3', 145, 56, 53)[0].tobytes()).hexdigest())\n"
    )
    runs = {subprocess.run([sys.executable, "-c", code, str(n)], capture_output=True, text=True, check=True)
            .stdout.strip() for n in (0, 7)}
    from imitlang.speech.espeak import synthesize

    here = hashlib.md5(synthesize("triangle", "en+f3", 145, 56, 53)[0].tobytes()).hexdigest()
    assert runs == {here}


def test_speech_commands_layout_speakers_rates_and_channels(tmp_path):
    """One folder per word, speakers from {speaker}_nohash_{n}.wav, any rate and format soundfile reads."""
    import soundfile

    rng = np.random.default_rng(0)
    for word in ("yes", "no"):
        (tmp_path / word).mkdir()
        for speaker, rate, subtype, channels in (("0a7c2a8d", 16000, "PCM_16", 1), ("b3f9c1e2", 44100, "PCM_24", 2)):
            for n in range(2):
                wave = 0.1 * rng.standard_normal((rate // 4, channels))
                soundfile.write(str(tmp_path / word / f"{speaker}_nohash_{n}.wav"), wave, rate, subtype=subtype)
        soundfile.write(str(tmp_path / word / "unnamed.wav"), 0.1 * rng.standard_normal(4000), 8000)
    src = WavDirectorySource(tmp_path)
    assert src.words() == ["no", "yes"] and src.speakers() == ["0a7c2a8d", "b3f9c1e2"]
    sound = src.utterance("yes", rng)
    assert sound.wave.ndim == 1 and sound.sample_rate in (8000, 16000, 44100)
    only = WavDirectorySource(tmp_path, speakers=["b3f9c1e2"])
    assert only.speakers() == ["b3f9c1e2"] and all(only.utterance("no", rng).speaker == "b3f9c1e2"
                                                   for _ in range(2))
    with pytest.raises(ValueError, match="unknown speakers"):
        WavDirectorySource(tmp_path, speakers=["nobody"])


def test_an_unreadable_recording_is_named_before_anything_starts(tmp_path, capsys):
    from imitlang.cli import main

    _write_wavs(tmp_path, ("1_ann_0.wav", "1_ann_1.wav", "2_ann_0.wav", "3_ann_0.wav"))
    (tmp_path / "2_ann_1.wav").write_bytes(b"RIFF not really a wave file")
    with pytest.raises(ValueError, match="2_ann_1.wav"):
        WavDirectorySource(tmp_path)
    assert main(["evaluate", "--seeds", "0", "--speech-dir", str(tmp_path), "--trigger-words", "1,2,3"]) == 2
    err = capsys.readouterr().err.strip()
    assert "2_ann_1.wav" in err and len(err.splitlines()) == 1


def test_the_paper_variant_hears_as_printed(tmp_path):
    """k-medoids of MFCC trajectories under DTW, the medoids as prototypes, exp(-d / scale) similarities."""
    from imitlang.evaluation.setup import make_hearing
    from imitlang.speech.prototypes import PrintedSpeechEncoder, encoder_from_settings
    from imitlang.world.scenario import load_scenario

    _write_wavs(tmp_path, tuple(f"{w}_ann_{i}.wav" for w in "123456" for i in range(25)), sr=4000)
    scenario = load_scenario("paper2010").with_trigger_words(["1", "2", "3"])
    hearing = make_hearing(scenario, "audio", tmp_path, printed=True)
    speech = hearing.hear_demonstrations(["1", None, "3", "2"], np.random.default_rng(3), np.random.default_rng(4))
    encoder = hearing.encoder
    assert isinstance(encoder, PrintedSpeechEncoder)
    assert all(np.array_equal(p, encoder.trajectory(s)) for p, s in zip(encoder.prototypes_, encoder.prototype_sounds_))
    d = encoder.distances(hearing.demonstration_sounds[0])
    np.testing.assert_allclose(speech[0], np.exp(-d / encoder.scale_))
    again = encoder_from_settings(hearing.encoder_settings).fit(hearing.environment, np.random.default_rng(4))
    np.testing.assert_array_equal(again.prototype_indices_, encoder.prototype_indices_)
    assert hearing.description()["printed"] is True
    with pytest.raises(ValueError, match="unknown speech encoder"):
        encoder_from_settings({"encoder": "Whisper"})


def test_random_trigger_words_differ_by_seed_and_come_from_the_vocabulary():
    from imitlang.evaluation.setup import random_trigger_words
    from imitlang.world.scenario import load_scenario
    from imitlang.world.vocabulary import TRIGGER_VOCABULARY

    scenario = load_scenario("paper2010")
    words = [random_trigger_words(scenario, seed) for seed in range(5)]
    assert all(len(set(w)) == 3 and set(w) <= set(TRIGGER_VOCABULARY) for w in words)
    assert len({tuple(w) for w in words}) == 5 and words[0] == random_trigger_words(scenario, 0)


def test_speech_eval_reports_identification(tmp_path, capsys):
    from imitlang.cli import main

    _write_wavs(tmp_path, tuple(f"{w}_ann_{i}.wav" for w in "0123456789" for i in range(30)), sr=4000)
    out = tmp_path / "id.json"
    assert main(["speech-eval", "--seeds", "0", "--utterances", "3", "--speech-dir", str(tmp_path),
                 "--trigger-words", "1,2,3", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert 0 <= result["prototype"] <= 1 and set(result["per_word"]) == {"1", "2", "3"}
    assert "identified by the nearest prototype" in capsys.readouterr().out
