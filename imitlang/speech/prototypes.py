"""Speech prototypes and the static speech vector (paper II-A).

The learner samples sounds of its environment, clusters them into k groups
with DTW as the distance ("a k-means algorithm where the similarity measure
between two speech sounds is Dynamic Time Warping"), and keeps one prototype
per cluster; a sound's static speech vector is its similarity to each
prototype.

* Clustering: spectral clustering of the DTW distances on their
  k-nearest-neighbour graph (:func:`spectral_clusters`). k-means needs a mean,
  which sequences of different lengths do not have; k-medoids
  (:func:`kmedoids`) is its exact form on a distance matrix, but its lowest
  total cost can be a partition by who speaks (one speaker's words lie close
  together) where the same word of two speakers is linked by chains of near
  neighbours, which the spectral partition follows.
* Prototype: the DTW barycentre of each cluster's sounds (DBA, Petitjean et
  al. 2011, :func:`~imitlang.speech.dtw.dtw_barycenter`), the "mean" of
  k-means under DTW, started from the cluster's medoid: one speaker's single
  recording is a poor template for another speaker, an average over the
  cluster is not.
* Similarity: ``s_j = softmax_j(-d_j / T)`` with ``d_j`` the DTW distance to
  prototype j and ``T`` a fraction of the median DTW distance between two
  environment sounds (:func:`softmax_similarity`). The paper gives no
  formula; this one is monotone in ``d_j``, bounded in (0, 1] (a very far
  sound such as silence cannot dominate a Gaussian relevance score), and
  unit-free; being relative to the other prototypes it removes what makes an
  utterance far from every prototype (speaker, loudness, rate).

``docs/speech.md`` gives the measured effect of each choice.

References
----------
.. [1] Ng, A., Jordan, M., Weiss, Y. (2002). On spectral clustering: analysis
   and an algorithm. NIPS 14.
.. [2] Zelnik-Manor, L., Perona, P. (2004). Self-tuning spectral clustering.
   NIPS 17.
.. [3] Petitjean, F., Ketterlin, A., Gancarski, P. (2011). A global averaging
   method for dynamic time warping, with applications to clustering. Pattern
   Recognition 44(3).
"""

from dataclasses import dataclass, fields

import numpy as np

from imitlang.numerics.clustering import kmedoids, spectral_clusters

from .dtw import dtw_barycenter, dtw_to_many, pairwise_dtw
from .mfcc import band_powers, mfcc_trajectory, plp_trajectory
from .sound import Sound

SOFTMAX_FLOOR = 1e-6
"""Smallest softmax similarity (keeps every component > 0, e.g. for silence)."""


def softmax_similarity(distances, temperature):
    """Similarity to each prototype relative to the others.

    ``s_j = exp(-d_j / T) / sum_l exp(-d_l / T)``, floored at
    :data:`SOFTMAX_FLOOR`.

    Parameters
    ----------
    distances : array, shape (..., k)
        DTW distances to the k prototypes (last axis).
    temperature : float, > 0

    Returns
    -------
    similarity : array, shape (..., k), values in (0, 1], summing to ~1
    """
    z = -np.asarray(distances, dtype=np.float64) / temperature
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return np.maximum(e / e.sum(axis=-1, keepdims=True), SOFTMAX_FLOOR)


@dataclass
class SpeechEncoder:
    """Learns k prototype sounds and encodes sounds as (k,) similarity vectors.

    The encoding features of a frame are the MFCCs (c0 left out), optionally
    followed by PLP cepstra and by the relative energy contour; the
    environment is clustered on these or on separate clustering features
    (``cluster_features``); each prototype is the DTW barycentre of its
    cluster and the vector is the softmax similarity to the prototypes (see
    the module docstring). A speech source states the settings that suit its
    sounds (``encoder_options`` of :mod:`imitlang.speech.sources`).

    Parameters
    ----------
    k : int, default 3
        Number of prototypes (paper: 3).
    n_mfcc : int, default 13
    n_mels : int, default 40
    normalise : {"utterance", "environment"}, default "utterance"
        "utterance": per-utterance CMVN. "environment": no per-utterance
        normalisation; each coefficient is standardised by its mean and
        deviation over all frames of the fitted environment sample, which
        keeps the vowel colour that per-utterance mean removal erases and that
        tells short words apart.
    n_restarts : int, default 10
        Restarts of the k-means of the spectral clustering.
    n_dba_iter : int, default 3
        DTW barycentre iterations.
    n_neighbors : int, default 10
        Neighbourhood of the spectral clustering.
    temperature : float, default 0.1
        Softmax temperature as a fraction of ``scale_``.
    cluster_features : {"same", "power"}, default "same"
        Features of the DTW distances the environment is clustered on.
        "same": the encoding features. "power": ``n_mfcc`` cepstra of the mel
        band powers compressed by ``power ** cluster_power`` instead of the log,
        with per-utterance CMVN. On recorded speech the encoding features'
        clusters split partly by speaker (the same word of two speakers lies
        farther apart than two words of one speaker); the compressed,
        normalised cepstra weigh the quiet bands and the noise floor less and
        link the same word across speakers. The prototypes and every encoding
        still use the encoding features, so this costs a second pairwise DTW
        matrix at ``fit`` only.
    cluster_power : float, default 0.2
        Exponent of the "power" clustering features, in (0, 1].
    energy_weight : float, default 0.0
        When > 0, one more encoding coefficient: each frame's log energy
        relative to the utterance's loudest frame
        (``mfcc_trajectory(relative_energy=True)``), normalised like the others
        and multiplied by this weight, its share of the DTW frame cost. The
        energy contour tells a weak fricative onset from a voiced nasal one,
        which c1.. alone confuse across speakers.
    plp_order : int, default 0
        When > 0, each encoding frame also gets ``n_mfcc`` PLP cepstra
        (:func:`~imitlang.speech.mfcc.plp_trajectory`: the utterance's noise
        floor subtracted, cube-root loudness, an all-pole model of this order),
        normalised like the MFCCs, between them and the energy contour, so that
        one DTW alignment covers both. The low-order all-pole model keeps the
        formant pattern and smooths away speaker detail (Hermansky 1990); the
        noise subtraction evens out recordings with a high noise floor.

    Attributes
    ----------
    prototypes_ : list of k arrays, each (n_frames_j, n_dims)
        Encoding trajectories of the prototypes (the barycentres).
    prototype_sounds_ : list of k Sound
        The medoid sound of each cluster.
    prototype_indices_ : array, shape (k,)
        Index of each medoid in the fitted sample.
    labels_ : array, shape (n_sounds,)
        Cluster of each fitted sound.
    scale_ : float
        Median pairwise DTW distance of the fitted sample.
    distances_ : array, shape (n_sounds, n_sounds)
        The pairwise DTW distances of the fitted sample (encoding features).
    cluster_distances_ : array, shape (n_sounds, n_sounds)
        The pairwise DTW distances the sample was clustered on
        (``distances_`` itself when ``cluster_features="same"``).
    """

    k: int = 3
    n_mfcc: int = 13
    n_mels: int = 40
    normalise: str = "utterance"
    n_restarts: int = 10
    n_dba_iter: int = 3
    n_neighbors: int = 10
    temperature: float = 0.1
    cluster_features: str = "same"
    cluster_power: float = 0.2
    energy_weight: float = 0.0
    plp_order: int = 0

    def __post_init__(self):
        if not float(self.energy_weight) >= 0:
            raise ValueError(f"energy_weight must be >= 0, got {self.energy_weight}")
        if not 0 <= int(self.plp_order) < int(self.n_mels):
            raise ValueError(f"plp_order must be 0 (no PLP features) or between 1 and n_mels - 1, got {self.plp_order}")
        if self.cluster_features not in ("same", "power"):
            raise ValueError(f"cluster_features must be 'same' or 'power', got {self.cluster_features!r}")
        if not 0 < float(self.cluster_power) <= 1:
            raise ValueError(f"cluster_power must be in (0, 1], got {self.cluster_power}")
        if not float(self.temperature) > 0:
            raise ValueError(f"temperature must be > 0, got {self.temperature}")
        if self.normalise not in ("environment", "utterance"):
            raise ValueError(f"normalise must be 'environment' or 'utterance', got {self.normalise!r}")
        if int(self.k) < 1:
            raise ValueError(f"k must be >= 1, got {self.k}")

    def _raw_trajectory(self, sound):
        """Encoding frames: c1..c_n_mfcc, then the PLP cepstra (``plp_order > 0``), then the
        energy contour (``energy_weight > 0``); shape (n_frames, n_dims)."""
        per_utterance = self.normalise == "utterance"
        bands = band_powers(sound.wave, sound.sample_rate, self.n_mels)
        x = mfcc_trajectory(sound.wave, sound.sample_rate, self.n_mfcc, n_mels=self.n_mels,
                            mean_normalise=per_utterance, variance_normalise=per_utterance,
                            relative_energy=float(self.energy_weight) > 0, bands=bands)
        if int(self.plp_order) > 0:
            plp = plp_trajectory(sound.wave, sound.sample_rate, self.n_mfcc, order=int(self.plp_order),
                                 n_mels=self.n_mels, mean_normalise=per_utterance,
                                 variance_normalise=per_utterance, bands=bands)
            x = np.hstack([x[:, :self.n_mfcc], plp, x[:, self.n_mfcc:]])  # the energy column stays last
        if per_utterance and float(self.energy_weight) > 0:
            x[:, -1] *= float(self.energy_weight)
        return x

    def _cluster_trajectory(self, sound):
        """Clustering features of ``cluster_features="power"`` (power-law cepstra, CMVN)."""
        return mfcc_trajectory(sound.wave, sound.sample_rate, self.n_mfcc, n_mels=self.n_mels,
                               compression=float(self.cluster_power))

    def trajectory(self, sound):
        """Encoding trajectory of a :class:`~imitlang.speech.sound.Sound`, shape (n_frames, n_dims):
        ``n_mfcc`` MFCCs, ``n_mfcc`` PLP cepstra when ``plp_order > 0``, the energy contour when
        ``energy_weight > 0``.

        With ``normalise="environment"`` each coefficient is standardised by
        the mean and standard deviation over all frames of the fitted
        environment sample (so the encoder must be fitted first).
        """
        x = self._raw_trajectory(sound)
        if self.normalise == "environment":
            if not hasattr(self, "frame_mean_"):
                raise RuntimeError("SpeechEncoder is not fitted: call fit(sounds, rng) first")
            x = (x - self.frame_mean_) / self.frame_std_
        return np.ascontiguousarray(x)

    def fit(self, sounds, rng=None):
        """Find k prototypes among the sampled environment sounds.

        Parameters
        ----------
        sounds : sequence of Sound, length n >= k
        rng : numpy.random.Generator, optional
            For the clustering's initialisations; ``None`` means
            ``numpy.random.default_rng(0)`` (deterministic).

        Returns
        -------
        self : SpeechEncoder
        """
        sounds = list(sounds)
        if len(sounds) < self.k:
            raise ValueError(f"need at least k={self.k} sounds to fit, got {len(sounds)}")
        if rng is None:
            rng = np.random.default_rng(0)
        trajectories = [self._raw_trajectory(s) for s in sounds]
        if self.normalise == "environment":
            frames = np.concatenate(trajectories)
            self.frame_mean_ = frames.mean(axis=0)
            std = frames.std(axis=0)
            self.frame_std_ = np.where(std > 1e-8, std, 1.0)
            if float(self.energy_weight) > 0:
                # the energy column's weight in the frame cost
                self.frame_std_[-1] /= float(self.energy_weight)
            trajectories = [np.ascontiguousarray((t - self.frame_mean_) / self.frame_std_)
                            for t in trajectories]
        d = pairwise_dtw(trajectories)
        if self.cluster_features == "power":
            dc = pairwise_dtw([self._cluster_trajectory(s) for s in sounds])
        else:
            dc = d
        medoids, labels = spectral_clusters(dc, self.k, rng=rng, n_neighbors=self.n_neighbors,
                                            n_restarts=self.n_restarts)
        off = d[np.triu_indices(len(sounds), 1)]
        scale = float(np.median(off)) if off.size else 0.0
        self.scale_ = scale if scale > 0 else 1.0
        self.distances_ = d
        self.cluster_distances_ = dc
        self.prototype_indices_ = medoids
        self.labels_ = labels
        self.prototypes_ = [
            dtw_barycenter([trajectories[i] for i in np.flatnonzero(labels == c)], trajectories[m], self.n_dba_iter)
            for c, m in enumerate(medoids)]
        self.prototype_sounds_ = [sounds[i] for i in medoids]
        return self

    def _check_fitted(self):
        if not hasattr(self, "prototypes_"):
            raise RuntimeError("SpeechEncoder is not fitted: call fit(sounds, rng) first")

    def distances(self, sound):
        """DTW distances of a sound to the k prototypes, shape (k,)."""
        self._check_fitted()
        return dtw_to_many(self.trajectory(sound), self.prototypes_)

    def encode(self, sound):
        """Static speech vector of a sound.

        Parameters
        ----------
        sound : Sound

        Returns
        -------
        vector : array, shape (k,)
            Softmax similarity to each prototype, in (0, 1]: of
            ``-d_j / (temperature * scale_)``.
        """
        return softmax_similarity(self.distances(sound), self.temperature * self.scale_)

    def encode_many(self, sounds):
        """Static speech vectors, shape (n_sounds, k)."""
        self._check_fitted()
        sounds = list(sounds)
        if not sounds:
            return np.zeros((0, self.k))
        return np.stack([self.encode(s) for s in sounds])

    def nearest_prototype(self, sound):
        """Index (0..k-1) of the most similar prototype."""
        return int(np.argmin(self.distances(sound)))

    def dissimilarities(self, sounds, references):
        """DTW distances of sounds to reference sounds, in units of the softmax temperature.

        What :mod:`imitlang.learning.task_sounds` compares a sound with a
        task's own demonstration sounds by: ``dtw / (temperature * scale_)``,
        the units in which :meth:`encode` compares a sound with a prototype.

        Parameters
        ----------
        sounds : sequence of Sound, length n
        references : sequence of arrays (n_frames_j, n_dims), length m
            The references' encoding trajectories (:meth:`trajectory`), computed once.

        Returns
        -------
        dissimilarities : array, shape (n, m)
        """
        self._check_fitted()
        references = list(references)
        unit = self.temperature * self.scale_
        rows = [dtw_to_many(self.trajectory(s), references) / unit for s in sounds]
        return np.array(rows, dtype=float).reshape(len(rows), len(references))

    def description(self):
        """JSON-able account of how the encoder hears (part of the results' ``speech`` field)."""
        return {
            "prototype": "barycenter",
            "similarity": "softmax(-dtw / (temperature * scale))",
            "temperature": self.temperature,
            "clustering": "spectral",
            "cluster_features": (self.cluster_features if self.cluster_features == "same"
                                 else f"power-law cepstra (exponent {self.cluster_power}), CMVN"),
            "features": {"n_mfcc": self.n_mfcc, "n_mels": self.n_mels, "normalise": self.normalise,
                         "energy_weight": self.energy_weight, "plp_order": self.plp_order},
            "scale": getattr(self, "scale_", None),
        }


@dataclass
class PrintedSpeechEncoder:
    """Section II-A as printed: MFCC trajectories, k-means with DTW, DTW similarities to the prototypes.

    The ``paper`` variant's hearing. The text gives the pieces and not every
    detail; the readings:

    * "MFCC trajectories": ``n_mfcc`` coefficients a frame, c0 (loudness)
      left out, each normalised over the utterance, the silence around the
      word trimmed (:func:`~imitlang.speech.mfcc.mfcc_trajectory`'s defaults);
    * "a k-means algorithm where the similarity measure ... is Dynamic Time
      Warping": k-medoids over the DTW distances (:func:`kmedoids`), its exact
      form, since sequences of different lengths have no mean; the prototypes
      are the medoids;
    * "the similarity between this trajectory and the trajectory of the k
      prototypes is computed using DTW": no formula is given; the similarity
      is ``exp(-d_j / scale)``, ``scale`` the median DTW distance between two
      environment sounds, which is 1 for a sound equal to the prototype and
      falls with the distance.

    Parameters
    ----------
    k : int, default 3
    n_mfcc : int, default 13
    n_restarts : int, default 10
        k-medoids restarts.

    Attributes
    ----------
    prototypes_ : list of k arrays, each (n_frames_j, n_mfcc)
    prototype_sounds_ : list of k Sound
    prototype_indices_ : array, shape (k,)
    labels_ : array, shape (n_sounds,)
    scale_ : float
    distances_ : array, shape (n_sounds, n_sounds)
    """

    k: int = 3
    n_mfcc: int = 13
    n_restarts: int = 10

    def trajectory(self, sound):
        """MFCC trajectory of a sound, shape (n_frames, n_mfcc)."""
        return mfcc_trajectory(sound.wave, sound.sample_rate, self.n_mfcc)

    def fit(self, sounds, rng=None):
        """k-medoids of the environment sounds under DTW; the medoids are the prototypes."""
        sounds = list(sounds)
        if len(sounds) < self.k:
            raise ValueError(f"need at least k={self.k} sounds to fit, got {len(sounds)}")
        rng = np.random.default_rng(0) if rng is None else rng
        trajectories = [self.trajectory(s) for s in sounds]
        d = pairwise_dtw(trajectories)
        medoids, labels, _ = kmedoids(d, self.k, rng=rng, n_restarts=self.n_restarts)
        off = d[np.triu_indices(len(sounds), 1)]
        scale = float(np.median(off)) if off.size else 0.0
        self.scale_ = scale if scale > 0 else 1.0
        self.distances_ = d
        self.prototype_indices_ = medoids
        self.labels_ = labels
        self.prototypes_ = [trajectories[i] for i in medoids]
        self.prototype_sounds_ = [sounds[i] for i in medoids]
        return self

    def distances(self, sound):
        """DTW distances of a sound to the k prototypes, shape (k,)."""
        if not hasattr(self, "prototypes_"):
            raise RuntimeError("PrintedSpeechEncoder is not fitted: call fit(sounds, rng) first")
        return dtw_to_many(self.trajectory(sound), self.prototypes_)

    def encode(self, sound):
        """``exp(-d_j / scale_)`` for the k prototypes, shape (k,)."""
        return np.exp(-self.distances(sound) / self.scale_)

    def encode_many(self, sounds):
        sounds = list(sounds)
        return np.stack([self.encode(s) for s in sounds]) if sounds else np.zeros((0, self.k))

    def nearest_prototype(self, sound):
        return int(np.argmin(self.distances(sound)))

    def description(self):
        return {"prototype": "medoid", "similarity": "exp(-dtw / scale)", "clustering": "kmedoids",
                "features": {"n_mfcc": self.n_mfcc, "normalise": "utterance"},
                "scale": getattr(self, "scale_", None), "printed": True}


_ENCODERS = {"SpeechEncoder": SpeechEncoder, "PrintedSpeechEncoder": PrintedSpeechEncoder}


def encoder_settings(encoder) -> dict:
    """What makes the same encoder, unfitted: its class's name and its parameters (JSON-able)."""
    return {"encoder": type(encoder).__name__, **{f.name: getattr(encoder, f.name) for f in fields(encoder)}}


def encoder_from_settings(settings: dict):
    """The encoder of :func:`encoder_settings` (a bare dict of parameters is a :class:`SpeechEncoder`'s).

    Raises
    ------
    ValueError
        For an unknown encoder or parameter.
    """
    settings = dict(settings)
    name = settings.pop("encoder", "SpeechEncoder")
    if name not in _ENCODERS:
        raise ValueError(f"unknown speech encoder {name!r}; known: {sorted(_ENCODERS)}")
    try:
        return _ENCODERS[name](**settings)
    except TypeError as exc:
        raise ValueError(f"speech encoder settings: {exc}") from None


def warm_up() -> None:
    """Load what hearing needs (SciPy's FFT and distances, soxr, the compiled DTW from numba's cache) by learning
    prototypes of three short noises: a process that will hear calls it on a thread while it waits, so that its
    first real sounds wait only for their own work."""
    rng = np.random.default_rng(0)
    SpeechEncoder(k=2).fit([Sound(rng.normal(0.0, 0.1, 4000).astype(np.float32), 16000) for _ in range(3)], rng)
