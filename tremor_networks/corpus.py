"""A corpus of observed tremor torque for the in-loop networks: many subjects, both tremor
types, physiological ranges, split by subject.

Each *series* is one subject's FE tremor torque (N*m) at ``rate_hz``, as the predictor
observes it (``observed``: the tremor plus voluntary motion underneath plus white sensor
noise) and as it should be forecast (``clean``: the same without the sensor noise). Families:

* ``physiological``: the muscle chain of ``tremor_data.synthetic`` (oscillator with
  frequency drift and amplitude modulation, alternating bursts, twitch dynamics,
  electromechanical delay: ``synthetic.muscle_drive``) for subjects drawn across the
  physiological ranges of both tremor types (Parkinsonian 3-6 Hz, essential 4-12 Hz), and
  the five default subjects S1..S5 (other recordings of the same physiology: seed + 1000).
  The bursts make the torque non-sinusoidal (harmonics at 2 f0, 3 f0).
* ``harmonic``: the authors' generator (``tremor_sources.synthetic_tremor``): the
  ``parkinsonian`` and ``essential`` presets with other seeds than the loop's (0), and
  random bands (3-12 Hz, 3-17 components, slow envelopes).
* ``multi``: sums of 2-4 components at random frequencies in 3-12 Hz (at most 4 Hz apart)
  whose frequencies wander slowly (up to +-0.6 Hz) and whose amplitude drifts (up to 30 %):
  the beating of several tremor oscillators.
* ``replay``: the tremor torque the TremorSource replays from a subject's record (the
  Exudyn hand simulated under the muscle torque, its IMU and the inverse dynamics of
  ``tremor_sources.recorded_tremor``), for S1..S3 (seed + 1000) and drawn subjects.

Voluntary motion (a few sinusoids at 0.1-1 Hz, up to ``voluntary_ratio`` of the tremor
RMS) lies under the physiological and harmonic series; the replayed ones carry the
subject's postural sway. Sensor noise is white, up to ``noise_ratio`` of the tremor RMS.
Amplitudes: tremor RMS log-uniform in ``rms_range`` N*m.

Splits by subject (never by time inside one): ``train`` and ``validation`` (early
stopping) hold drawn subjects disjoint from each other and from the test ones; ``test``
holds S4 and S5 (the records the loop replays: their own seeds, never seen in training,
physiological and replayed) and drawn test subjects, and the loop's harmonic tremor (seed
0); ``heldout`` holds tremor families left out of training: amplitudes at 0.25x the lowest
and 4x the highest training RMS, three off-grid in-band components (3.7, 4.6, 5.3 Hz) with a
slow 20 % amplitude drift, and two components (5.1, 3.8 Hz) whose frequencies drift by
+-0.5 Hz (series of the ``multi`` kind, with frequencies and drifts of their own).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from cosim_common.settings import ProblemList, setting

FAMILIES = ("physiological", "harmonic", "multi", "replay", "heldout")
SPLITS = ("train", "validation", "test", "heldout")
GENERATION_RATE_HZ = 1000.0   # the muscle chain's grid (its filters), decimated to rate_hz
REPLAY_SEED_OFFSET = 1000     # training recordings of the default subjects: other seeds
TRAIN_DEFAULT_SUBJECTS = ("S1", "S2", "S3")
TEST_DEFAULT_SUBJECTS = ("S4", "S5")
LOOP_HARMONIC_SEED = 0        # the TremorSource's default seed: the loop's harmonic tremor


@dataclass
class CorpusSettings:
    """How many series of which kind, how long, and the ranges they are drawn from."""

    rate_hz: float = setting(200.0, "Hz", "sampling rate of the series (the loop's), [50, 2000]")
    duration_s: float = setting(30.0, "s", "length of each drawn series, [5, 600]")
    train_subjects: int = setting(48, "", "drawn physiological subjects for training, [1, 10000]")
    validation_subjects: int = setting(8, "", "drawn physiological subjects for early stopping, [1, 10000]")
    test_subjects: int = setting(8, "", "drawn physiological subjects for testing, [1, 10000]")
    harmonic_series: int = setting(32, "", "harmonic series for training (a quarter as many for validation), "
                                   "[0, 10000]")
    multi_series: int = setting(32, "", "multi-component series for training (a quarter as many for validation), "
                                "[0, 10000]")
    replay_subjects: int = setting(3, "", "drawn subjects replayed through the hand for training (besides S1-S3), "
                                   "[0, 1000]; each costs a hand simulation")
    replay: bool = setting(True, "", "include the replayed family (hand simulations, about 5 s per 20 s record)")
    replay_duration_s: float = setting(20.0, "s", "length of each replayed training record, [5, 600]")
    rms_low: float = setting(0.02, "N.m", "lowest tremor RMS of training, (0, rms_high)")
    rms_high: float = setting(0.3, "N.m", "highest tremor RMS of training, (rms_low, 10]")
    voluntary_ratio: float = setting(0.5, "1", "largest voluntary-motion amplitude per tremor RMS, [0, 5]")
    noise_ratio: float = setting(0.05, "1", "largest sensor-noise std per tremor RMS, [0, 1]")
    seed: int = setting(0, "", "seed of every draw, [0, 2**32)")

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_range("rate_hz", self.rate_hz, 50.0, 2000.0, "Hz")
        p.check_range("duration_s", self.duration_s, 5.0, 600.0, "s")
        p.check_range("replay_duration_s", self.replay_duration_s, 5.0, 600.0, "s")
        p.check_integers(self, (("train_subjects", 1, 10_000), ("validation_subjects", 1, 10_000),
                                ("test_subjects", 1, 10_000), ("harmonic_series", 0, 10_000),
                                ("multi_series", 0, 10_000), ("replay_subjects", 0, 1000), ("seed", 0, 2**32 - 1)))
        p.check_bool("replay", self.replay)
        p.check_range("rms_high", self.rms_high, 0.0, 10.0, "N.m", low_open=True)
        if p.check_finite("rms_high", self.rms_high, "N.m"):
            p.check_range("rms_low", self.rms_low, 0.0, self.rms_high, "N.m (below rms_high)", low_open=True,
                          high_open=True)
        p.check_range("voluntary_ratio", self.voluntary_ratio, 0.0, 5.0, "(-)")
        p.check_range("noise_ratio", self.noise_ratio, 0.0, 1.0, "(-)")
        return p


@dataclass
class CorpusSeries:
    """One subject's series: ``observed`` and ``clean`` FE torque (N*m) at the corpus rate;
    ``info`` says how it was made (family, condition, frequency, RMS, noise, seed)."""

    name: str
    subject: str
    family: str
    split: str
    observed: np.ndarray
    clean: np.ndarray
    info: dict = field(default_factory=dict)


@dataclass
class TremorCorpus:
    settings: CorpusSettings
    series: list

    def of(self, split: str, family: str | None = None) -> list:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
        return [s for s in self.series if s.split == split and (family is None or s.family == family)]

    def subjects(self, split: str) -> list:
        return sorted({s.subject for s in self.of(split)})

    def card(self) -> dict:
        """What the corpus holds, per split: series, subjects, samples, families."""
        out = {"settings": asdict(self.settings), "splits": {}}
        for split in SPLITS:
            members = self.of(split)
            out["splits"][split] = {
                "series": len(members), "subjects": self.subjects(split),
                "seconds": sum(s.clean.size for s in members) / self.settings.rate_hz,
                "families": {f: sum(1 for s in members if s.family == f) for f in FAMILIES
                             if any(s.family == f for s in members)}}
        return out

    def save(self, path) -> Path:
        """One ``.npz``: the arrays and a JSON of the settings and every series' metadata."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {"settings": asdict(self.settings),
                "series": [{k: getattr(s, k) for k in ("name", "subject", "family", "split", "info")}
                           for s in self.series]}
        arrays = {}
        for i, s in enumerate(self.series):
            arrays[f"observed_{i}"], arrays[f"clean_{i}"] = s.observed, s.clean
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path) -> "TremorCorpus":
        with np.load(Path(path)) as data:
            meta = json.loads(str(data["meta"]))
            series = [CorpusSeries(**m, observed=data[f"observed_{i}"], clean=data[f"clean_{i}"])
                      for i, m in enumerate(meta["series"])]
        return cls(CorpusSettings(**meta["settings"]), series)


# --- draws -------------------------------------------------------------------------------

def draw_subject(rng, name: str):
    """A subject across the physiological ranges (``synthetic.SubjectSettings``)."""
    from tremor_data.synthetic import FREQUENCY_RANGES, SubjectSettings

    condition = "parkinson" if rng.random() < 0.6 else "essential"
    low, high = FREQUENCY_RANGES[condition]
    burst = float(rng.uniform(0.1, 0.4))
    return SubjectSettings(
        subject=name, condition=condition, seed=int(rng.integers(10_000, 2**31 - 1)),
        tremor_frequency_hz=float(rng.uniform(low, high)), frequency_drift_hz=float(rng.uniform(0.0, 0.4)),
        amplitude_variation=float(rng.uniform(0.0, 0.3) if condition == "parkinson" else rng.uniform(0.1, 0.6)),
        electromechanical_delay_s=float(rng.uniform(0.02, 0.1)), twitch_time_s=float(rng.uniform(0.01, 0.06)),
        tonic_activation=float(rng.uniform(0.02, min(0.15, 1.0 - 2 * burst))), burst_activation=burst,
        burst_exponent=float(rng.uniform(1.0, 6.0)), fe_amplitude_deg=float(rng.uniform(1.0, 5.0)),
        sway_deg=float(rng.uniform(0.3, 2.0)))


def _log_uniform(rng, low: float, high: float) -> float:
    return float(math.exp(rng.uniform(math.log(low), math.log(high))))


def _decimate(x: np.ndarray, factor: int) -> np.ndarray:
    """Every ``factor``-th sample after a zero-phase low-pass at 0.4 x the new rate."""
    if factor == 1:
        return x
    from scipy.signal import butter, sosfiltfilt

    return sosfiltfilt(butter(6, 0.8 / factor, output="sos"), x)[::factor]


def voluntary_motion(rng, n: int, rate_hz: float, amplitude: float) -> np.ndarray:
    """Slow voluntary torque: 4 sinusoids at 0.1-1 Hz, random phases, peak about ``amplitude``."""
    t = np.arange(n) / rate_hz
    f = rng.uniform(0.1, 1.0, 4)
    a = rng.uniform(0.2, 1.0, 4)
    x = np.sin(2 * np.pi * np.outer(t, f) + rng.uniform(0, 2 * np.pi, 4)) @ a
    return amplitude * x / max(np.abs(x).max(), 1e-12)


def _series(name, subject, family, split, tremor: np.ndarray, rng, s: CorpusSettings, rms: float,
            voluntary: bool = True, info: dict | None = None) -> CorpusSeries:
    """Scale ``tremor`` to RMS ``rms`` and add voluntary motion and sensor noise."""
    tremor = tremor - tremor.mean()
    tremor = tremor * (rms / max(float(np.std(tremor)), 1e-12))
    volunteer_ratio = float(rng.uniform(0.0, s.voluntary_ratio)) if voluntary else 0.0
    clean = tremor + voluntary_motion(rng, tremor.size, s.rate_hz, volunteer_ratio * rms)
    noise_ratio = float(rng.uniform(0.0, s.noise_ratio))
    observed = clean + rng.normal(0.0, noise_ratio * rms, clean.size)
    return CorpusSeries(name, subject, family, split, observed.astype(np.float32), clean.astype(np.float32),
                        {**(info or {}), "tremor_rms_Nm": rms, "voluntary_ratio": volunteer_ratio,
                         "noise_ratio": noise_ratio})


def physiological_torque(subject, duration_s: float, rate_hz: float) -> np.ndarray:
    """The unit FE muscle torque of ``subject`` over ``duration_s`` at ``rate_hz`` (the
    synthetic chain's steps 1-3, without the hand)."""
    from tremor_data.synthetic import muscle_drive

    n = int(round(duration_s * GENERATION_RATE_HZ)) + 1
    unit = muscle_drive(subject, np.random.default_rng(subject.seed), GENERATION_RATE_HZ, n)[3]
    return _decimate(unit, int(round(GENERATION_RATE_HZ / rate_hz)))


def harmonic_torque(rng, duration_s: float, rate_hz: float, preset: str | None = None, seed: int = 0):
    """The authors' generator: a preset with ``seed``, or (``preset`` None) a random band."""
    from tremor_sources.synthetic_tremor import TREMOR_PRESETS, SyntheticTremor, TremorPreset

    if preset is not None:
        band = TREMOR_PRESETS[preset]
    else:
        f_low = float(rng.uniform(3.0, 9.0))
        depth = float(rng.uniform(0.0, 0.5)) if rng.random() < 0.5 else 0.0
        f_mod = float(rng.uniform(0.1, 0.5)) if depth else 0.0
        band = TremorPreset(f_low, min(12.0, f_low + float(rng.uniform(1.0, 4.0))) + 2 * f_mod,
                            int(rng.integers(3, 18)), 0.1, depth, f_mod)
        seed = int(rng.integers(100, 2**31 - 1))
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    return SyntheticTremor(band, seed).torque(t)[:, 1], {"band_Hz": [band.f_low, band.f_high],
                                                         "components": band.components, "seed": seed}


def replayed_torque(subject, duration_s: float, rate_hz: float, folder: Path) -> np.ndarray:
    """The FE tremor torque the TremorSource replays from ``subject``'s record (written into
    ``folder`` unless there): the hand simulated, its IMU, the inverse dynamics."""
    from tremor_data.synthetic import write_subject
    from tremor_sources.recorded_tremor import RecordedTremor

    path = Path(folder) / f"{subject.subject}.csv"
    if not path.exists():
        write_subject(replace(subject, duration_s=duration_s), Path(folder))
    tremor = RecordedTremor(path)
    t = np.arange(int(math.floor((tremor.duration - 1.0) * rate_hz))) / rate_hz + 1.0  # as the replay starts
    return tremor.torque(t)[:, 1]


def drifting_components(rng, duration_s: float, rate_hz: float, frequencies, drift_hz: float,
                        drift_period_s: float, amplitude_drift: float) -> np.ndarray:
    """Components at ``frequencies`` (Hz) whose frequencies wander by +-``drift_hz``
    (period ``drift_period_s``) and whose common amplitude drifts by +-``amplitude_drift``."""
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    x = np.zeros_like(t)
    for f in frequencies:
        wobble = drift_hz * drift_period_s / (2 * np.pi) * np.sin(2 * np.pi * t / drift_period_s + rng.uniform(0, 6.3))
        x += rng.uniform(0.5, 1.0) * np.sin(2 * np.pi * (f * t + wobble) + rng.uniform(0, 2 * np.pi))
    envelope = 1.0 + amplitude_drift * np.sin(2 * np.pi * t / float(rng.uniform(15.0, 30.0)) + rng.uniform(0, 6.3))
    return x * envelope


# --- the corpus --------------------------------------------------------------------------

def build_corpus(settings: CorpusSettings | None = None, work_dir=None, progress: bool = False) -> TremorCorpus:
    """Generate the corpus (module docstring); replayed records are written into
    ``work_dir`` (a temporary folder when None)."""
    import tempfile

    from tremor_data.synthetic import default_subject

    s = settings or CorpusSettings()
    ProblemList(s.validate()).raise_if_any("corpus settings")
    rng = np.random.default_rng(s.seed)
    series: list[CorpusSeries] = []
    say = print if progress else (lambda *a, **k: None)

    def rms():
        return _log_uniform(rng, s.rms_low, s.rms_high)

    def add_physiological(subject, split, duration, scale=None):
        info = {"condition": subject.condition, "frequency_hz": subject.tremor_frequency_hz,
                "seed": subject.seed}
        series.append(_series(f"{subject.subject}-physiological", subject.subject, "physiological", split,
                              physiological_torque(subject, duration, s.rate_hz), rng, s,
                              scale if scale is not None else rms(), info=info))

    counts = (("train", s.train_subjects), ("validation", s.validation_subjects), ("test", s.test_subjects))
    for split, count in counts:
        for i in range(count):
            add_physiological(draw_subject(rng, f"{split[:2].upper()}{i:03d}"), split, s.duration_s)
    for name in TRAIN_DEFAULT_SUBJECTS:
        subject = default_subject(name)
        add_physiological(replace(subject, seed=subject.seed + REPLAY_SEED_OFFSET), "train", s.duration_s)
    for name in TEST_DEFAULT_SUBJECTS:
        add_physiological(default_subject(name), "test", 60.0)
    say(f"corpus: {len(series)} physiological series")

    for split, count in (("train", s.harmonic_series), ("validation", max(1, s.harmonic_series // 4))):
        for i in range(count):
            if i < 2:   # the presets, with seeds the loop never uses
                preset, seed = ("parkinsonian", "essential")[i], int(rng.integers(100, 2**31 - 1))
            else:
                preset, seed = None, 0
            torque, info = harmonic_torque(rng, s.duration_s, s.rate_hz, preset, seed)
            series.append(_series(f"H{split[:2]}{i:03d}-harmonic", f"H{split[:2]}{i:03d}", "harmonic", split,
                                  torque, rng, s, rms(), info={**info, "preset": preset or "random"}))
    for split, count in (("train", s.multi_series), ("validation", (s.multi_series + 3) // 4)):
        for i in range(count):
            n_components = int(rng.integers(2, 5))
            low = float(rng.uniform(3.0, 8.0))
            frequencies = np.sort(rng.uniform(low, min(12.0, low + 4.0), n_components))
            drift_hz, amplitude_drift = float(rng.uniform(0.0, 0.6)), float(rng.uniform(0.0, 0.3))
            torque = drifting_components(rng, s.duration_s, s.rate_hz, frequencies, drift_hz,
                                         float(rng.uniform(10.0, 40.0)), amplitude_drift)
            name = f"M{split[:2]}{i:03d}"
            series.append(_series(f"{name}-multi", name, "multi", split, torque, rng, s, rms(),
                                  info={"frequencies_hz": frequencies.tolist(), "drift_hz": drift_hz,
                                        "amplitude_drift": amplitude_drift}))
    torque, info = harmonic_torque(rng, 60.0, s.rate_hz, "parkinsonian", LOOP_HARMONIC_SEED)
    series.append(_series("harmonic-loop", "harmonic-loop", "harmonic", "test", torque, rng, s,
                          float(np.std(torque)), voluntary=False, info={**info, "preset": "parkinsonian"}))

    if s.replay:
        with tempfile.TemporaryDirectory() as scratch:
            folder = Path(work_dir) if work_dir is not None else Path(scratch)
            cases = [(replace(default_subject(n), seed=default_subject(n).seed + REPLAY_SEED_OFFSET,
                              subject=f"{n}r"), "train", s.replay_duration_s) for n in TRAIN_DEFAULT_SUBJECTS]
            cases += [(draw_subject(rng, f"RP{i:03d}"), "train", s.replay_duration_s)
                      for i in range(s.replay_subjects)]
            cases += [(default_subject(n), "test", 60.0) for n in TEST_DEFAULT_SUBJECTS]
            for subject, split, duration in cases:
                say(f"corpus: replaying {subject.subject} ({duration:g} s through the hand)")
                torque = replayed_torque(subject, duration, s.rate_hz, folder / split)
                base = subject.subject[:-1] if subject.subject.endswith("r") else subject.subject
                # the replay's own amplitude (the loop's records); a drawn one for training
                series.append(_series(f"{subject.subject}-replay", base, "replay", split, torque, rng, s,
                                      float(np.std(torque)) if split == "test" else rms(), voluntary=False,
                                      info={"condition": subject.condition, "seed": subject.seed,
                                            "frequency_hz": subject.tremor_frequency_hz}))

    # held-out families: never in training
    for i in range(4):
        subject = draw_subject(rng, f"AL{i:03d}")
        add_physiological(subject, "heldout", s.duration_s,
                          _log_uniform(rng, 0.25 * s.rms_low, s.rms_low))
        series[-1].family, series[-1].name = "heldout", f"{subject.subject}-amplitude-x0.25"
        subject = draw_subject(rng, f"AH{i:03d}")
        add_physiological(subject, "heldout", s.duration_s,
                          _log_uniform(rng, s.rms_high, 4.0 * s.rms_high))
        series[-1].family, series[-1].name = "heldout", f"{subject.subject}-amplitude-x4"
    three = drifting_components(rng, 60.0, s.rate_hz, (3.7, 4.6, 5.3), 0.0, 1.0, 0.2)
    series.append(_series("three-component-drift", "three-component", "heldout", "heldout", three, rng, s, 0.11,
                          voluntary=False, info={"frequencies_hz": [3.7, 4.6, 5.3], "amplitude_drift": 0.2}))
    drifting = drifting_components(rng, 60.0, s.rate_hz, (5.1, 3.8), 0.5, 20.0, 0.3)
    series.append(_series("drifting-frequencies", "drifting", "heldout", "heldout", drifting, rng, s, 0.1,
                          voluntary=False, info={"frequencies_hz": [5.1, 3.8], "drift_hz": 0.5}))
    return TremorCorpus(s, series)


def window_starts(series: list, span: int, stride: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(observed, clean, starts)``: the series concatenated and the start of every window
    of ``span`` samples that lies inside one series, every ``stride``-th."""
    observed = np.concatenate([s.observed for s in series]).astype(np.float32)
    clean = np.concatenate([s.clean for s in series]).astype(np.float32)
    starts, offset = [], 0
    for s in series:
        n = s.clean.size
        if n >= span:
            starts.append(offset + np.arange(0, n - span + 1, stride))
        offset += n
    return observed, clean, (np.concatenate(starts) if starts else np.empty(0, int))


def windows(series: list, input_samples: int, horizon: int, stride: int = 1, starts=None):
    """Windows of ``series``: observed inputs ``(n, input_samples)`` and clean targets
    ``(n, horizon)`` right after them (N*m, float32 copies)."""
    from numpy.lib.stride_tricks import sliding_window_view

    observed, clean, all_starts = window_starts(series, input_samples + horizon, stride)
    starts = all_starts if starts is None else starts
    x = sliding_window_view(observed, input_samples)[starts]
    y = sliding_window_view(clean[input_samples:], horizon)[starts]
    return np.ascontiguousarray(x), np.ascontiguousarray(y)
