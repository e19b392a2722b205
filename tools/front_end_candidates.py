"""Speaker-independent front ends, first candidates: the same word across speakers (issue 23, item 1).

For 12 takes of each of FSDD's ten digits by each of its speakers, the nearest neighbour of an utterance among
*another* speaker's utterances: the fraction of the same digit, averaged over the ordered speaker pairs (and the
worst pair). A front end that carries the word and not the voice finds the same digit across speakers as often as
within one. Candidates:

* ``default``: the default encoder's frames (``WavDirectorySource.encoder_options``) standardised over all frames;
* ``speaker CMVN``: the same frames standardised per speaker (the speakers known: an upper bound for any
  unsupervised speaker normalisation);
* ``warped +-a``: vocal tract length normalisation by search: the distance of two utterances is the least over
  frequency warps of one of them (the power spectrum's axis scaled by 1 - a .. 1 + a, steps of 0.04);
* ``phones``: the phone string of pocketsphinx 5's allphone decoder (its English acoustic model, shipped in the
  wheel; the audio resampled to the model's 16 kHz), compared by edit distance over the total length; only
  when ``pocketsphinx`` is installed (``pip install pocketsphinx``; not a dependency of imitlang).

``--band`` measures what the telephone band costs the phone decoder: synthesized digits (13 voices) at full band
and resampled through 8 kHz, the nearest neighbour's word among all the others.

Run::

    python tools/front_end_candidates.py --speech-dir ../shared/data/fsdd/recordings
    python tools/front_end_candidates.py --band
"""

from __future__ import annotations

import argparse
import itertools
import os
from pathlib import Path

import numpy as np

import imitlang.speech.prototypes as prototypes
from imitlang.speech import mfcc
from imitlang.speech.dtw import dtw_to_many, pairwise_dtw
from imitlang.speech.prototypes import SpeechEncoder
from imitlang.speech.sound import Sound
from imitlang.speech.sources import SynthesizerSource, WavDirectorySource

TAKES = 12
WARPS = (0.84, 0.88, 0.92, 0.96, 1.0, 1.04, 1.08, 1.12, 1.16)


def cross_speaker_nn(d: np.ndarray, words: np.ndarray, speakers: np.ndarray) -> tuple[float, float]:
    """Mean and worst, over ordered speaker pairs (a, b), of the fraction of a's utterances whose nearest among
    b's is the same word."""
    rates = []
    for a, b in itertools.permutations(np.unique(speakers), 2):
        ia, ib = np.flatnonzero(speakers == a), np.flatnonzero(speakers == b)
        rates.append(np.mean(words[ib[np.argmin(d[np.ix_(ia, ib)], axis=1)]] == words[ia]))
    return float(np.mean(rates)), float(np.min(rates))


def _standardised(raw, groups, energy_weight):
    out = [None] * len(raw)
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        frames = np.concatenate([raw[i] for i in idx])
        mean, std = frames.mean(axis=0), frames.std(axis=0)
        if energy_weight:
            std[-1] /= energy_weight
        for i in idx:
            out[i] = np.ascontiguousarray((raw[i] - mean) / std)
    return out


def _warped_band_powers(alpha):
    plain = mfcc.band_powers

    def band_powers(wave, sample_rate, n_mels=mfcc.N_MELS):
        power, _ = plain(wave, sample_rate, n_mels)
        bins = np.arange(power.shape[0])
        source = np.clip(bins * alpha, 0, power.shape[0] - 1)
        warped = np.stack([np.interp(source, bins, frame) for frame in power.T], axis=1)
        return warped, mfcc.mel_filters(int(n_mels)) @ warped
    return band_powers


def _phone_decoder():
    from pocketsphinx import Config, Decoder, get_model_path

    model = get_model_path()
    return Decoder(Config(lm=None, dict=None, hmm=os.path.join(model, "en-us", "en-us"),
                          allphone=os.path.join(model, "en-us", "en-us-phone.lm.bin"), loglevel="ERROR", lw=2.0,
                          bestpath=True))


def _phones(decoder, sound):
    wave = mfcc.resample(sound.wave, sound.sample_rate, 16000)
    decoder.start_utt()
    decoder.process_raw((np.clip(wave, -1, 1) * 32767).astype(np.int16).tobytes(), full_utt=True)
    decoder.end_utt()
    return [s.word for s in decoder.seg() if s.word not in ("SIL", "+SPN+", "+NSN+")]


def _edit_distances(strings):
    def edit(a, b):
        row = np.arange(len(b) + 1, dtype=float)
        for i, x in enumerate(a, 1):
            previous, row[0] = row[0], i
            for j, y in enumerate(b, 1):
                previous, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, previous + (x != y))
        return row[-1] / max(len(a) + len(b), 1)
    n = len(strings)
    d = np.zeros((n, n))
    for i, j in itertools.combinations(range(n), 2):
        d[i, j] = d[j, i] = edit(strings[i], strings[j])
    return d


def speakers_table(speech_dir: Path) -> None:
    source = WavDirectorySource(speech_dir, check=False)
    words, speakers, sounds = [], [], []
    for speaker in source.speakers():
        for word in source.words():
            for take in range(TAKES):
                path = speech_dir / f"{word}_{speaker}_{take}.wav"
                if path.exists():
                    words.append(word)
                    speakers.append(speaker)
                    sounds.append(_read(path))
    words, speakers = np.array(words), np.array(speakers)
    options = dict(WavDirectorySource.encoder_options)
    encoder = SpeechEncoder(**options)
    energy = options.get("energy_weight", 0.0)
    plain = prototypes.band_powers
    trajectories = {}
    for alpha in WARPS:
        prototypes.band_powers = _warped_band_powers(alpha) if alpha != 1.0 else plain
        try:
            trajectories[alpha] = [encoder._raw_trajectory(s) for s in sounds]
        finally:
            prototypes.band_powers = plain
    one = np.zeros(len(sounds))
    print("| front end | same word, nearest of another speaker (mean) | worst pair |\n|---|---|---|")

    def row(name, d):
        mean, worst = cross_speaker_nn(d, words, speakers)
        print(f"| {name} | {mean:.1%} | {worst:.1%} |", flush=True)

    row("default", pairwise_dtw(_standardised(trajectories[1.0], one, energy)))
    row("speaker CMVN (speakers known)", pairwise_dtw(_standardised(trajectories[1.0], speakers, energy)))
    frames = np.concatenate(trajectories[1.0])
    mean, std = frames.mean(axis=0), frames.std(axis=0)
    if energy:
        std[-1] /= energy
    normed = {a: [np.ascontiguousarray((t - mean) / std) for t in ts] for a, ts in trajectories.items()}
    by_warp = {a: np.array([dtw_to_many(x, normed[1.0]) for x in normed[a]]) for a in WARPS}
    for reach in (0.04, 0.08, 0.16):
        d = np.min([by_warp[a] for a in WARPS if abs(a - 1.0) <= reach + 1e-9], axis=0)
        row(f"warped +-{reach:.2f}", np.minimum(d, d.T))
    try:
        decoder = _phone_decoder()
    except ImportError:
        print("| phones (pocketsphinx) | not installed | |")
        return
    row("phones (pocketsphinx allphone, 16 kHz)", _edit_distances([_phones(decoder, s) for s in sounds]))


def _read(path):
    import librosa

    return Sound(*librosa.load(str(path), sr=None))


def band_table() -> None:
    decoder = _phone_decoder()
    digits = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine"]
    source, rng = SynthesizerSource(digits), np.random.default_rng(0)
    said = [(w, source.utterance(w, rng)) for w in digits for _ in range(8)]
    words = np.array([w for w, _ in said])
    print("| band | same word, nearest phone string |\n|---|---|")
    for band in ("full", "8 kHz"):
        strings = []
        for _, s in said:
            if band != "full":
                s = Sound(mfcc.resample(s.wave, s.sample_rate, 8000), 8000)
            strings.append(_phones(decoder, s))
        d = _edit_distances(strings)
        np.fill_diagonal(d, np.inf)
        print(f"| {band} | {np.mean(words[np.argmin(d, axis=1)] == words):.1%} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speech-dir", type=Path, default=None)
    parser.add_argument("--band", action="store_true", help="the phone decoder at full band and through 8 kHz")
    args = parser.parse_args()
    if args.band:
        band_table()
    elif args.speech_dir:
        speakers_table(args.speech_dir)
    else:
        parser.error("give --speech-dir or --band")


if __name__ == "__main__":
    main()
