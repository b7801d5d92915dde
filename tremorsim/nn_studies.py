"""The chapter-2 studies (thesis section 2.4, Tables 2.1-2.5) and two the thesis lacks (the
EMG ablation and the BMFLC baseline), as grids of cells fanned out on Dask.

A *cell* is one training (or one BMFLC scoring) of one subject with one set of settings: a
plain dict (``study_cells``), so that it travels to a Dask worker as is and is written
verbatim into its result. ``run_cell`` computes one cell anywhere (torch is imported
there); ``run_study`` submits the cells not done yet, saves each finished one as its own
JSON (``<out>/<study>/cells/<cell id>.json``), and writes the table (``table.md``,
``table.csv``) and a summary (``study.json``: wall times, counts).

Resumable: a cell whose JSON exists with identical settings, under this study's folder or
under any sibling study's (``<out>/*/cells``: the EMG ablation's with-EMG cells are Table
2.1's), is not recomputed. The cell id is readable and ends in a hash of the settings, so
a changed setting (an epoch cap, a stride) is a different cell.

Tables are laid out as the thesis's: Table 2.1 one row per subject and architecture, then
the mean over the subjects; Tables 2.2-2.5 the mean over the subjects (the thesis: S1, S4,
S5) per setting; the EMG ablation per subject, architecture and inputs; the BMFLC baseline
per subject. Scores (eq. 2.5-2.7) are RMSE, R^2 and Pearson r of the min-max scaled FE
angle over every test window and horizon step, as ``tremor_networks.metrics``.

BMFLC baseline: ``predictor_fmu.bmflc`` with the thesis's tuned settings (section 3.2.4:
M = 150, Delta = 5 samples at 200 Hz, 16 components in 2-7 Hz, S = 50 I) held fixed in
time (M = 0.75 s, Delta = 25 ms at any rate), fitted to the FE angle of each test window
(the same windows the networks are scored on) and extrapolated over the horizon. The FE
angle is band-passed (zero mean), so BMFLC runs on it in radians: on the scaled values
``x`` it forecasts ``c + F (x - c)`` with ``c`` the scaled 0 rad (the affine scaling commutes).
The thesis's ridge S = 50 I was tuned for suppression in the loop and shrinks the forecast
amplitude; a second row picks S from ``BMFLC_REG_GRID`` by the RMSE on the validation part
(as the networks' early stopping uses it), then scores the test part.

On the corpus (``StudySettings.corpus``, ``tremorsim nn study ... --corpus``): every cell
trains once on the generated corpus of ``tremor_networks.corpus`` (FE tremor torque at the
loop's 200 Hz, many drawn subjects of both tremor types, harmonic and multi-component series,
replayed records; split by subject, early stopping on the validation subjects) with
``tremor_networks.corpus_training`` (window scaling; by default a correction to a linear
predictor), and is scored by ``tremorsim.nn_corpus.evaluate_corpus`` on every series of the
held-out subjects (S4, S5, drawn test subjects, the loop's harmonic tremor) and of the
held-out tremor families (amplitudes outside the training range, off-grid and drifting
components), beside its linear predictor, hold and BMFLC (the thesis's, and tuned on the
validation series for each step) on the very same forecast origins, every ``stride``
samples. Scores: R^2 per series one step and ``horizon`` steps ahead, against the clean
torque; a row of a table is the mean over its series (``table.md``), ``series.md`` lists
every series. The corpus is built once per study into ``<out>/corpus/`` and reused. The
corpus carries no EMG, so the EMG ablation has no corpus form, and the BMFLC baseline is a
column of every corpus cell.
"""
from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from cosim_common.settings import ProblemList, SettingsError, setting
from tremor_networks.settings import ACTIVATIONS, ARCHITECTURES, DISPLAY_NAMES, OUTPUT_ACTIVATIONS

EMG_AND_FE = ("emg_flexor", "emg_extensor", "angle_fe")
FE_ONLY = ("angle_fe",)
SUBJECTS = ("S1", "S2", "S3", "S4", "S5")
HYPERPARAMETER_SUBJECTS = ("S1", "S4", "S5")   # the thesis's average for Tables 2.2-2.5
# Table 2.2's (input, prediction) windows in samples at 1 kHz
TABLE_2_2_WINDOWS = ((1000, 40), (1000, 80), (1000, 100), (1000, 150), (1500, 150), (1000, 200), (1000, 400),
                     (2000, 400))
TABLE_2_4_RATES = (0.01, 0.001, 0.0001)
TABLE_2_5_GAMMAS = ((0.0, 0.0), (0.01, 0.0), (0.1, 0.0), (1.0, 0.0), (0.1, 0.01), (0.1, 0.1))
ABLATION_ARCHITECTURES = ("seq_cnn_lstm1", "mlp")
# BMFLC's thesis settings (200 Hz samples) as times, so they hold at any rate
BMFLC_WINDOW_S, BMFLC_STRIDE_S = 0.75, 0.025
BMFLC_THESIS_REG = (50.0,)
BMFLC_REG_GRID = (10.0, 1.0, 0.1, 0.01, 0.001)
# training windows per second on one core (Seq CNN-LSTM 1 at 1 kHz, batch 64, measured here):
# the longest cells are submitted first, so that no long one is left running alone at the end
WINDOWS_PER_SECOND = {"mlp": 2300, "cnn1": 1150, "lstm1": 640, "seq_cnn_lstm1": 740, "y_cnn_lstm1": 380,
                      "cnn2": 670, "seq_cnn_lstm2": 540, "y_cnn_lstm2": 210}
CORPUS_RATE_HZ = 200.0     # corpus studies run at the loop's rate (the BMFLC baselines' samples are its own)
CORPUS_STEPS_LABEL = ("1", "H")
# (evaluate_corpus's name, the column's); "BMFLC tuned" is the BMFLC tuned for the step scored
CORPUS_PREDICTORS = (("network", "network"), ("linear predictor", "linear"), ("hold", "hold"),
                     ("thesis BMFLC", "BMFLC"), ("BMFLC tuned", "BMFLC tuned"))
CORPUS_TABLE_NOTE = ("on the corpus at 200 Hz: R2 per series one step (5 ms) and H steps (the horizon; 100 ms unless "
                     "the row says) ahead, mean over the row's series; BMFLC: the thesis's settings, and tuned on the "
                     "validation series for each step")
CORPUS_GROUPS = {"S4-physiological": "S4", "S5-physiological": "S5", "S4-replay": "S4 replayed",
                 "S5-replay": "S5 replayed", "harmonic-loop": "harmonic (loop)",
                 "three-component-drift": "three components", "drifting-frequencies": "drifting frequencies"}
METRICS = ("rmse", "r2", "pearson")
METRIC_HEADERS = ("RMSE", "R-Squared", "PC")


@dataclass
class StudySettings:
    """What every cell of a study shares (the thesis's setup by default)."""

    data_dir: str = setting("data/synthetic", "", "folder of the subjects' records, <subject>.csv (+ .json)")
    subjects: tuple = setting((), "", "subjects to run; () = the study's own (all five; S1, S4, S5 for 2.2-2.5)")
    architectures: tuple = setting((), "", "table2.1 and emg-ablation: architectures to run; () = the study's own")
    rate_hz: float = setting(1000.0, "Hz", "processing rate, [50, 5000]")
    stride: int = setting(1, "", "samples between window starts, [1, 1000]")
    max_epochs: int = setting(100, "", "epoch cap of every training, [1, 100000] (early stopping may stop sooner)")
    patience: int = setting(7, "", "early-stopping patience, [1, 1000] epochs")
    batch_size: int = setting(64, "", "windows per batch, [1, 65536]")
    learning_rate: float = setting(1e-3, "1", "Adam learning rate of every cell but Table 2.4's own, (0, 1]")
    rate_fan_in: int = setting(1000, "", "Dense layers with more inputs learn at the rate x rate_fan_in / inputs "
                               "(tremor_networks.training); 0: one rate, the thesis's, [0, 10**7]")
    seed: int = setting(0, "", "training seed, [0, 2**32)")
    output_activation: str = setting("linear", "", "final Dense layer of every network: linear or same (the "
                                     "listings' tanh: the convolutional networks collapse under it at rate_fan_in 0)")
    batchnorm_momentum: float = setting(0.9, "1", "BatchNorm momentum (Keras's convention), [0, 1): 0.9 settles "
                                        "the moving statistics in short runs; the listings' 0.99 needs long ones")
    corpus: object = setting(None, "", "None: each cell trains and tests on one subject's record (the thesis); a "
                             "tremor_networks.corpus.CorpusSettings: each cell trains on that generated corpus, split "
                             "by subject, and is scored per held-out subject and family (module docstring)")
    residual: str = setting("linear", "", "corpus cells: the network corrects a linear predictor (linear) or "
                            "forecasts alone (none)")
    windows_per_epoch: int = setting(16384, "", "corpus cells: training windows drawn per epoch, [64, 10**8]")

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_choice("output_activation", self.output_activation, OUTPUT_ACTIVATIONS)
        p.check_range("batchnorm_momentum", self.batchnorm_momentum, 0.0, 1.0, "(-)", high_open=True)
        if not isinstance(self.data_dir, str) or not self.data_dir:
            p.append(f"data_dir must name a folder, got {self.data_dir!r}")
        if not isinstance(self.subjects, tuple) or not all(isinstance(s, str) and s for s in self.subjects):
            p.append(f"subjects must be a tuple of subject names, got {self.subjects!r}")
        elif len(set(self.subjects)) != len(self.subjects):
            p.append(f"subjects must not repeat, got {self.subjects!r}")
        if not isinstance(self.architectures, tuple) or len(set(self.architectures)) != len(self.architectures):
            p.append(f"architectures must be a tuple of distinct names, got {self.architectures!r}")
        else:
            for name in self.architectures:
                p.check_choice("architectures", name, ARCHITECTURES)
        p.check_range("rate_hz", self.rate_hz, 50.0, 5000.0, "Hz")
        p.check_range("learning_rate", self.learning_rate, 0.0, 1.0, "(-)", low_open=True)
        p.check_integers(self, (("rate_fan_in", 0, 10**7), ("stride", 1, 1000), ("max_epochs", 1, 100_000),
                                ("patience", 1, 1000), ("batch_size", 1, 65_536), ("seed", 0, 2**32 - 1)))
        if self.corpus is not None:
            from tremor_networks.corpus import CorpusSettings
            from tremor_networks.settings import RESIDUALS

            if not isinstance(self.corpus, CorpusSettings):
                p.append(f"corpus must be None or a CorpusSettings, got {type(self.corpus).__name__}")
            else:
                p.extend(f"corpus.{problem}" for problem in self.corpus.validate())
                if self.corpus.rate_hz != self.rate_hz:
                    p.append(f"corpus.rate_hz ({self.corpus.rate_hz:g} Hz) must be the study's rate_hz "
                             f"({self.rate_hz:g} Hz)")
            if self.rate_hz != CORPUS_RATE_HZ:
                p.append(f"corpus studies run at the loop's {CORPUS_RATE_HZ:g} Hz (the corpus's baselines are tuned "
                         f"in its samples), got rate_hz {self.rate_hz:g}")
            p.check_choice("residual", self.residual, RESIDUALS)
            p.check_integer("windows_per_epoch", self.windows_per_epoch, 64, 10**8)
        return p


def _network_cell(s: StudySettings, subject: str, architecture: str = "seq_cnn_lstm1",
                  inputs: tuple = EMG_AND_FE, input_samples: int | None = None, horizon_samples: int | None = None,
                  learning_rate: float | None = None, activation: str = "tanh", gamma1: float = 0.0,
                  gamma2: float = 0.0) -> dict:
    input_samples = input_samples or int(round(s.rate_hz))                # 1 s
    horizon_samples = horizon_samples or int(round(0.1 * s.rate_hz))      # 100 ms
    if s.corpus is not None:
        if inputs != EMG_AND_FE:
            raise SettingsError(["the corpus holds the FE tremor torque only, no EMG: the EMG ablation has no "
                                 "corpus form (run it on the records, without --corpus)"], "study")
        return {"kind": "corpus", "subject": subject, "corpus": asdict(s.corpus), "rate_hz": s.rate_hz,
                "input_samples": input_samples, "horizon_samples": horizon_samples, "stride": s.stride,
                "architecture": architecture, "activation": activation, "residual": s.residual,
                "learning_rate": learning_rate or s.learning_rate, "rate_fan_in": s.rate_fan_in, "gamma1": gamma1,
                "gamma2": gamma2, "max_epochs": s.max_epochs, "patience": s.patience, "batch_size": s.batch_size,
                "windows_per_epoch": s.windows_per_epoch, "seed": s.seed,
                "batchnorm_momentum": s.batchnorm_momentum}
    return {"kind": "network", "record": str(Path(s.data_dir) / f"{subject}.csv"), "subject": subject,
            "rate_hz": s.rate_hz, "input_samples": input_samples, "horizon_samples": horizon_samples,
            "stride": s.stride, "inputs": list(inputs), "architecture": architecture, "activation": activation,
            "learning_rate": learning_rate or s.learning_rate, "rate_fan_in": s.rate_fan_in, "gamma1": gamma1,
            "gamma2": gamma2,
            "max_epochs": s.max_epochs, "patience": s.patience, "batch_size": s.batch_size, "seed": s.seed,
            "output_activation": s.output_activation, "batchnorm_momentum": s.batchnorm_momentum}


def _bmflc_cell(s: StudySettings, subject: str, regs: tuple) -> dict:
    return {"kind": "bmflc", "record": str(Path(s.data_dir) / f"{subject}.csv"), "subject": subject,
            "rate_hz": s.rate_hz, "input_samples": int(round(s.rate_hz)),
            "horizon_samples": int(round(0.1 * s.rate_hz)), "stride": s.stride, "inputs": list(FE_ONLY),
            "bmflc_window_s": BMFLC_WINDOW_S, "bmflc_stride_s": BMFLC_STRIDE_S, "bmflc_regs": list(regs)}


def _bmflc_label(cell: dict) -> str:
    regs = cell["bmflc_regs"]
    return f"BMFLC (S = {regs[0]:g} I)" if len(regs) == 1 else "BMFLC (S tuned on validation)"


def _inputs_label(cell: dict) -> str:
    return "EMG + FE angle" if "emg_flexor" in cell["inputs"] else "FE angle only"


@dataclass(frozen=True)
class StudySpec:
    """One study: its cells, the columns naming a row, and whether rows are per subject
    (with the mean over the subjects after them) or only the mean."""

    title: str
    cells: object            # (StudySettings, subjects) -> list of cells
    row_headers: tuple
    row_of: object           # cell -> tuple of row labels (as row_headers)
    per_subject: bool
    default_subjects: tuple = SUBJECTS
    corpus_title: str = ""   # the title on the corpus, where it differs


def _table_2_2_cells(s, subjects):
    scale = s.rate_hz / 1000.0
    return [_network_cell(s, subj, input_samples=int(round(i * scale)), horizon_samples=int(round(o * scale)))
            for i, o in TABLE_2_2_WINDOWS for subj in subjects]


STUDIES = {
    "table2.1": StudySpec(
        "Table 2.1: architectures across subjects (EMG + FE angle, 1 s in, 100 ms ahead)",
        lambda s, subjects: [_network_cell(s, subj, arch) for subj in subjects
                             for arch in s.architectures or ARCHITECTURES],
        ("Model",), lambda c: (DISPLAY_NAMES[c["architecture"]],), per_subject=True,
        corpus_title="Table 2.1: architectures on the corpus (FE tremor torque, 1 s in, 100 ms ahead)"),
    "table2.2": StudySpec(
        "Table 2.2: input and prediction horizon (Seq CNN-LSTM 1, samples)", _table_2_2_cells,
        ("Input", "Prediction"), lambda c: (str(c["input_samples"]), str(c["horizon_samples"])),
        per_subject=False, default_subjects=HYPERPARAMETER_SUBJECTS),
    "table2.3": StudySpec(
        "Table 2.3: activation functions (Seq CNN-LSTM 1)",
        lambda s, subjects: [_network_cell(s, subj, activation=a) for a in ACTIVATIONS for subj in subjects],
        ("Activation Function",), lambda c: (c["activation"],), per_subject=False,
        default_subjects=HYPERPARAMETER_SUBJECTS),
    "table2.4": StudySpec(
        "Table 2.4: learning rates (Seq CNN-LSTM 1)",
        lambda s, subjects: [_network_cell(s, subj, learning_rate=lr) for lr in TABLE_2_4_RATES for subj in subjects],
        ("Learning Rate",), lambda c: (f"{c['learning_rate']:g}",), per_subject=False,
        default_subjects=HYPERPARAMETER_SUBJECTS),
    "table2.5": StudySpec(
        "Table 2.5: constraint-loss weights (Seq CNN-LSTM 1, eq. 2.11)",
        lambda s, subjects: [_network_cell(s, subj, gamma1=g1, gamma2=g2) for g1, g2 in TABLE_2_5_GAMMAS
                             for subj in subjects],
        ("gamma_1", "gamma_2"), lambda c: (f"{c['gamma1']:g}", f"{c['gamma2']:g}"), per_subject=False,
        default_subjects=HYPERPARAMETER_SUBJECTS),
    "emg-ablation": StudySpec(
        "EMG ablation: with and without the EMG envelopes as inputs (1 s in, 100 ms ahead)",
        lambda s, subjects: [_network_cell(s, subj, arch, inputs) for subj in subjects
                             for arch in s.architectures or ABLATION_ARCHITECTURES
                             for inputs in (EMG_AND_FE, FE_ONLY)],
        ("Model", "Inputs"), lambda c: (DISPLAY_NAMES[c["architecture"]], _inputs_label(c)), per_subject=True),
    "bmflc-baseline": StudySpec(
        "BMFLC baseline on the FE angle (100 ms ahead, the networks' test windows)",
        lambda s, subjects: [_bmflc_cell(s, subj, regs) for subj in subjects
                             for regs in (BMFLC_THESIS_REG, BMFLC_REG_GRID)],
        ("Model",), lambda c: (_bmflc_label(c),), per_subject=True),
}


def study_cells(name: str, settings: StudySettings) -> list[dict]:
    """The cells of study ``name`` (``STUDIES``) with ``settings`` (validated)."""
    if name not in STUDIES:
        raise SettingsError([f"study must be one of {', '.join(STUDIES)}, got {name!r}"], "study")
    ProblemList(settings.validate()).raise_if_any("study settings")
    spec = STUDIES[name]
    if settings.corpus is not None:
        if name == "bmflc-baseline":
            raise SettingsError(["on the corpus, hold and BMFLC (the thesis's and the tuned) are columns of every "
                                 "cell's table: bmflc-baseline has no corpus form"], "study")
        if settings.subjects:
            raise SettingsError([f"a corpus study trains on the corpus's subjects: subjects must be empty, got "
                                 f"{settings.subjects!r}"], "study")
        return spec.cells(settings, ("corpus",))
    return spec.cells(settings, settings.subjects or spec.default_subjects)


def check_records(cells: list) -> list:
    """``cells``, after checking that every record they read exists (all missing named)."""
    missing = sorted({c["record"] for c in cells if "record" in c and not Path(c["record"]).is_file()})
    if missing:
        raise FileNotFoundError(f"no such record(s): {', '.join(missing)} (write the synthetic subjects with: "
                                "tremorsim data synth)")
    return cells


def cell_id(cell: dict) -> str:
    """A readable file name for the cell, ending in a hash of all its settings."""
    digest = hashlib.sha256(json.dumps(cell, sort_keys=True).encode()).hexdigest()[:10]
    what = cell.get("architecture", cell["kind"])
    return f"{cell['subject']}_{what}_{digest}"


def _cell_dataset(cell: dict, inputs: tuple):
    """The windowed dataset of ``cell``'s record: ``inputs`` channels in, the FE angle out."""
    from tremor_data.dataset import TremorDataset, WindowSettings
    from tremor_data.preprocessing import PreprocessSettings
    from tremor_networks.evaluation import processed_signals

    rate = cell["rate_hz"]
    window = WindowSettings(input_s=cell["input_samples"] / rate, output_s=cell["horizon_samples"] / rate,
                            stride=cell["stride"], inputs=tuple(inputs), targets=FE_ONLY)
    processed = processed_signals(Path(cell["record"]), PreprocessSettings(rate_hz=rate),
                                  (*window.inputs, *window.targets))
    return TremorDataset(processed, window)


def _network_scores(cell: dict) -> dict:
    from tremor_networks.settings import NetworkSettings, TrainSettings
    from tremor_networks.training import train_network

    dataset = _cell_dataset(cell, cell["inputs"])
    result = train_network(
        dataset, NetworkSettings(architecture=cell["architecture"], activation=cell["activation"],
                                 output_activation=cell["output_activation"],
                                 batchnorm_momentum=cell["batchnorm_momentum"]),
        TrainSettings(learning_rate=cell["learning_rate"], rate_fan_in=cell["rate_fan_in"],
                      max_epochs=cell["max_epochs"],
                      batch_size=cell["batch_size"], patience=cell["patience"], gamma1=cell["gamma1"],
                      gamma2=cell["gamma2"], seed=cell["seed"], device="cpu"), progress=False)
    test = result.checkpoint.metrics["test"]
    return {**{k: test[k] for k in (*METRICS, "windows")}, "epochs_run": len(result.history),
            "best_epoch": result.best_epoch, "stopped_early": result.stopped_early,
            "parameters": result.checkpoint.training["parameters"]["total"],
            "training_windows": len(dataset.split("train")), "windows_per_second": result.windows_per_second}


def bmflc_window_forecasts(inputs: np.ndarray, rate_hz: float, horizon: int, zero_level: float,
                           reg: float) -> np.ndarray:
    """BMFLC forecasts ``(n, horizon)`` for windows ``inputs (n, samples)`` of a zero-mean
    signal scaled so that 0 reads ``zero_level``, with ridge ``S = reg I`` (module docstring)."""
    from predictor_fmu.bmflc import BmflcPredictor, BmflcSettings

    window = int(round(BMFLC_WINDOW_S * rate_hz))
    bmflc = BmflcPredictor(replace(BmflcSettings(), window=window, stride=int(round(BMFLC_STRIDE_S * rate_hz)),
                                   reg=reg), 1.0 / rate_hz, horizon)
    if inputs.shape[1] < window:
        raise ValueError(f"BMFLC fits {window} samples; the windows hold {inputs.shape[1]}")
    fitted = inputs[:, -window:][:, bmflc.window_slice] - zero_level
    return fitted @ bmflc.forecast_map.T + zero_level


def _bmflc_scores(cell: dict) -> dict:
    from tremor_networks.metrics import forecast_metrics

    rate = cell["rate_hz"]
    dataset = _cell_dataset(cell, FE_ONLY)
    zero = float(dataset.scaler.transform("angle_fe", np.zeros(1))[0])

    def scores(split: str, reg: float) -> dict:
        windows = dataset.split(split)
        guess = bmflc_window_forecasts(windows.inputs[..., 0], rate, dataset.output_samples, zero, reg)
        return forecast_metrics(windows.targets[..., 0], guess)

    regs = cell["bmflc_regs"]
    reg = min(regs, key=lambda r: scores("validation", r)["rmse"]) if len(regs) > 1 else regs[0]
    test = scores("test", reg)
    return {**{k: test[k] for k in (*METRICS, "windows")}, "bmflc_reg": reg}


def corpus_path(out: Path, corpus: dict) -> Path:
    """Where a study folder ``out`` keeps the corpus of settings ``corpus`` (a dict)."""
    digest = hashlib.sha256(json.dumps(corpus, sort_keys=True).encode()).hexdigest()[:10]
    return Path(out) / "corpus" / f"corpus_{digest}.npz"


def ensure_corpus(out: Path, corpus: dict, log=print) -> Path:
    """The corpus file of settings ``corpus`` under ``out``, built first if it is missing."""
    from tremor_networks.corpus import CorpusSettings, build_corpus

    path = corpus_path(out, corpus)
    if not path.is_file():
        started = time.perf_counter()
        partial = path.with_name(path.stem + ".partial.npz")
        build_corpus(CorpusSettings(**corpus)).save(partial)
        partial.replace(path)
        log(f"corpus built in {time.perf_counter() - started:.0f} s: {path}")
    return path


def _corpus_scores(cell: dict, corpus_file: Path, checkpoint_file: Path) -> dict:
    from tremor_networks.checkpoint import save_checkpoint
    from tremor_networks.corpus import TremorCorpus
    from tremor_networks.corpus_training import CorpusTrainSettings, train_on_corpus
    from tremor_networks.settings import NetworkSettings
    from tremorsim.nn_corpus import HISTORY, evaluate_corpus, origin_windows, tune_bmflc

    corpus = TremorCorpus.load(corpus_file)
    if asdict(corpus.settings) != cell["corpus"]:
        raise ValueError(f"{corpus_file} holds another corpus than the cell's ({asdict(corpus.settings)})")
    network = NetworkSettings(architecture=cell["architecture"], activation=cell["activation"],
                              output_activation="linear", batchnorm_momentum=cell["batchnorm_momentum"],
                              scaling="window", residual=cell["residual"])
    n_in, horizon, stride = cell["input_samples"], cell["horizon_samples"], cell["stride"]
    training = CorpusTrainSettings(
        input_samples=n_in, horizon=horizon, learning_rate=cell["learning_rate"], batch_size=cell["batch_size"],
        windows_per_epoch=cell["windows_per_epoch"], max_epochs=cell["max_epochs"], patience=cell["patience"],
        max_minutes=10_000.0, validation_stride=stride, rate_fan_in=cell["rate_fan_in"], gamma1=cell["gamma1"],
        gamma2=cell["gamma2"], seed=cell["seed"])
    result = train_on_corpus(corpus, network, training, progress=False, log=lambda *a, **k: None)
    steps = tuple(sorted({1, horizon}))
    history = max(HISTORY, n_in)
    validation = [origin_windows(s, horizon, stride, history) for s in corpus.of("validation")]
    tuned = {k: tune_bmflc(validation, 1.0 / corpus.settings.rate_hz, k) for k in steps}
    scores = evaluate_corpus(result.model, n_in, corpus, stride=stride, steps=steps, history=history,
                             tuned_bmflc={k: b for k, (b, _) in tuned.items()})
    checkpoint = result.checkpoint
    checkpoint.metrics = {"corpus": scores}
    save_checkpoint(checkpoint_file, checkpoint)
    training_record = checkpoint.training
    return {"series": scores["rows"], "predictors": scores["predictors"], "steps": list(steps),
            "epochs_run": training_record["epochs_run"], "best_epoch": result.best_epoch, "stopped": result.stopped,
            "parameters": training_record["parameters"]["total"], "linear_fit_mse": result.linear_fit_mse,
            "train_seconds": sum(h["seconds"] for h in result.history),
            "tuned_bmflc": {str(k): {"settings": asdict(b), "validation_r2": r2} for k, (b, r2) in tuned.items()},
            "checkpoint": str(checkpoint_file)}


def run_cell(cell: dict, corpus_file=None, checkpoint_file=None) -> dict:
    """Compute one cell (on whichever process runs it: one torch thread); its scores,
    wall time (s) and where it ran. A corpus cell reads ``corpus_file`` and saves its
    trained network to ``checkpoint_file``."""
    import os
    import socket

    started = time.perf_counter()
    if cell["kind"] in ("network", "corpus"):
        import torch

        torch.set_num_threads(1)   # one core per cell: Dask's workers are the parallelism
        scores = (_network_scores(cell) if cell["kind"] == "network"
                  else _corpus_scores(cell, Path(corpus_file), Path(checkpoint_file)))
    else:
        scores = _bmflc_scores(cell)
    return {"cell": cell, "scores": scores, "wall_s": time.perf_counter() - started,
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "worker": f"{socket.gethostname()}:{os.getpid()}"}


def expected_cost(cell: dict) -> float:
    """Relative cost of a cell (only its order among the others matters)."""
    if cell["kind"] == "bmflc":
        return 0.0
    return cell["input_samples"] / WINDOWS_PER_SECOND[cell["architecture"]]


def _finished(path: Path, cell: dict) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if data.get("cell") == cell else None


def _find_finished(out: Path, study_dir: Path, cell: dict) -> dict | None:
    """A finished result of ``cell`` in this study's folder or a sibling study's."""
    name = f"{cell_id(cell)}.json"
    for path in [study_dir / "cells" / name, *sorted(out.glob(f"*/cells/{name}"))]:
        data = _finished(path, cell)
        if data is not None:
            return data
    return None


@dataclass
class StudyResult:
    """``results`` (one dict per cell, as ``run_cell`` returns), ``computed`` and
    ``reused`` cell counts, ``wall_s`` (this run), ``markdown`` and the written paths."""

    name: str
    results: list
    computed: int
    reused: int
    wall_s: float
    markdown: str
    table_md: Path
    table_csv: Path


def table_rows(name: str, results: list) -> tuple[list[str], list[list]]:
    """Header and rows of study ``name``'s table (module docstring): labels, then RMSE,
    R-Squared, PC, the cells' mean wall time (s) and the cell count."""
    spec = STUDIES[name]
    if results and results[0]["cell"].get("kind") == "corpus":
        return corpus_table_rows(name, results)
    groups: dict[tuple, list] = {}
    for r in results:
        groups.setdefault(spec.row_of(r["cell"]), []).append(r)

    def row(labels, members):
        means = [float(np.mean([m["scores"][k] for m in members])) for k in METRICS]
        return [*labels, *means, float(np.mean([m["wall_s"] for m in members])), len(members)]

    header = [*spec.row_headers, *METRIC_HEADERS, "cell wall s", "cells"]
    if not spec.per_subject:
        return header, [row(labels, members) for labels, members in groups.items()]
    rows = [row((r["cell"]["subject"], *spec.row_of(r["cell"])), [r]) for r in results]
    subjects = len({r["cell"]["subject"] for r in results})
    rows += [row((f"mean of {subjects}", *labels), members) for labels, members in groups.items()]
    return ["Subject", *header], rows


def series_group(row: dict) -> str:
    """The row of a corpus table that a series (a row of ``evaluate_corpus``) belongs to."""
    name = row["series"]
    if name in CORPUS_GROUPS:
        return CORPUS_GROUPS[name]
    if row["split"] == "test":
        return "drawn test subjects"
    for scale in ("x0.25", "x4"):
        if name.endswith(f"amplitude-{scale}"):
            return f"amplitude {scale}"
    return row["family"]


def _score_key(predictor: str, step: int) -> str:
    """The key of ``predictor``'s R^2 ``step`` samples ahead in a row of ``evaluate_corpus``."""
    return f"BMFLC tuned@{step} R2@{step}" if predictor == "BMFLC tuned" else f"{predictor} R2@{step}"


def _mean_score(members: list, key: str):
    values = [m[key] for m in members if key in m]
    return float(np.mean(values)) if values else None


def corpus_table_rows(name: str, results: list) -> tuple[list[str], list[list]]:
    """Header and rows of a corpus study's table: per cell (the study's labels), the mean
    R^2 over each group of series (``series_group``; only the two summaries "held-out
    subjects" and "held-out families" unless the study is per subject) of each predictor
    one step and the horizon's last step H ahead; then the cell's wall time (s)."""
    spec = STUDIES[name]
    header = [*spec.row_headers, "Series", "n", *(f"{label} R2@{k}" for k in CORPUS_STEPS_LABEL
                                                   for _, label in CORPUS_PREDICTORS), "cell wall s"]
    rows = []
    for r in results:
        series, horizon = r["scores"]["series"], r["cell"]["horizon_samples"]
        groups: dict[str, list] = {}
        if spec.per_subject:
            for row in series:
                groups.setdefault(series_group(row), []).append(row)
        groups["held-out subjects"] = [row for row in series if row["split"] == "test"]
        groups["held-out families"] = [row for row in series if row["split"] == "heldout"]
        for group, members in groups.items():
            rows.append([*spec.row_of(r["cell"]), group, len(members),
                         *(_mean_score(members, _score_key(p, k)) for k in (1, horizon) for p, _ in CORPUS_PREDICTORS),
                         r["wall_s"]])
    return header, rows


def corpus_series_markdown(name: str, results: list) -> str:
    """Every series of every cell of a corpus study: R^2 of every predictor at both steps."""
    spec = STUDIES[name]
    header = [*spec.row_headers, "Series", "split", "RMS N.m",
              *(f"{label} R2@{k}" for k in CORPUS_STEPS_LABEL for _, label in CORPUS_PREDICTORS)]
    rows = []
    for r in results:
        horizon = r["cell"]["horizon_samples"]
        for row in r["scores"]["series"]:
            rows.append([*spec.row_of(r["cell"]), row["series"], row["split"], f"{row['tremor_rms_Nm']:.3g}",
                         *(row.get(_score_key(p, k)) for k in (1, horizon) for p, _ in CORPUS_PREDICTORS)])
    return format_markdown(name, header, rows, "every series; R2 one step (5 ms) and H steps ahead")


def format_markdown(name: str, header: list, rows: list, note: str = "") -> str:
    def text(v):
        return "-" if v is None else f"{v:.3f}" if isinstance(v, float) else str(v)

    spec = STUDIES[name]
    title = f"**{spec.corpus_title if note and spec.corpus_title else spec.title}**" + (f" ({note})" if note else "")
    lines = [title, "", "| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(text(v) for v in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _cell_summary(result: dict) -> str:
    scores = result["scores"]
    if "rmse" in scores:
        return f"RMSE {scores['rmse']:.3f}"
    horizon = result["cell"]["horizon_samples"]
    test = [row for row in scores["series"] if row["split"] == "test"]
    return (f"network R2 on the held-out subjects {_mean_score(test, 'network R2@1'):.3f} (1 step), "
            f"{_mean_score(test, f'network R2@{horizon}'):.3f} ({horizon} steps)")


def _write_tables(name: str, study_dir: Path, results: list) -> tuple[str, Path, Path]:
    import csv

    header, rows = table_rows(name, results)
    corpus = results[0]["cell"].get("kind") == "corpus"
    markdown = format_markdown(name, header, rows, CORPUS_TABLE_NOTE if corpus else "")
    table_md, table_csv = study_dir / "table.md", study_dir / "table.csv"
    table_md.write_text(markdown)
    if corpus:
        (study_dir / "series.md").write_text(corpus_series_markdown(name, results))
    with table_csv.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
    return markdown, table_md, table_csv


def run_study(name: str, settings: StudySettings, out: Path, client=None, progress: bool = True,
              log=print) -> StudyResult:
    """Run study ``name``: finished cells are read back, the others run on ``client`` (a
    ``dask.distributed.Client``; the caller owns it), each saved as it finishes; then the
    table is written. A failed cell does not stop the others; the failures are raised
    together at the end (the finished cells stay saved)."""
    from tqdm import tqdm

    started = time.perf_counter()
    out = Path(out)
    study_dir = out / name
    (study_dir / "cells").mkdir(parents=True, exist_ok=True)
    cells = check_records(study_cells(name, settings))
    done, todo = {}, []
    for cell in cells:
        found = _find_finished(out, study_dir, cell)
        if found is None:
            todo.append(cell)
        else:
            done[cell_id(cell)] = found
            path = study_dir / "cells" / f"{cell_id(cell)}.json"
            if not path.is_file():
                path.write_text(json.dumps(found, indent=2) + "\n")
    log(f"{name}: {len(cells)} cells, {len(done)} already finished, {len(todo)} to run")
    failures = []
    if todo:
        from dask.distributed import as_completed

        def arguments(cell):
            if cell["kind"] != "corpus":
                return ()
            return (str(ensure_corpus(out, cell["corpus"], log).resolve()),
                    str((study_dir / "cells" / f"{cell_id(cell)}.pt").resolve()))

        futures = {client.submit(run_cell, cell, *arguments(cell), key=f"{name}-{cell_id(cell)}", pure=False): cell
                   for cell in sorted(todo, key=expected_cost, reverse=True)}
        bar = tqdm(as_completed(futures), total=len(futures), desc=name, unit="cell", disable=not progress,
                   dynamic_ncols=True)
        for future in bar:
            cell = futures[future]
            try:
                result = future.result()
            except Exception as exc:   # reported with the others below; the rest goes on
                failures.append(f"{cell_id(cell)}: {type(exc).__name__}: {exc}")
                continue
            (study_dir / "cells" / f"{cell_id(cell)}.json").write_text(json.dumps(result, indent=2) + "\n")
            done[cell_id(cell)] = result
            bar.set_postfix_str(f"{cell_id(cell)} {result['wall_s']:.0f} s")
            if not progress:
                log(f"  {cell_id(cell)}: {_cell_summary(result)}, {result['wall_s']:.1f} s")
    results = [done[cell_id(c)] for c in cells if cell_id(c) in done]
    wall = time.perf_counter() - started
    markdown, table_md, table_csv = _write_tables(name, study_dir, results) if results else ("", None, None)
    summary = {"study": name, "settings": {**asdict(settings), "subjects": list(settings.subjects),
                                           "architectures": list(settings.architectures)},
               "cells": len(cells), "computed": len(todo) - len(failures), "reused": len(cells) - len(todo),
               "failed": failures, "wall_s": wall, "cell_wall_s_sum": sum(r["wall_s"] for r in results),
               "cell_wall_s": {cell_id(r["cell"]): r["wall_s"] for r in results}}
    (study_dir / "study.json").write_text(json.dumps(summary, indent=2) + "\n")
    if failures:
        raise RuntimeError(f"{len(failures)} cell(s) of {name} failed:\n  " + "\n  ".join(failures))
    return StudyResult(name, results, len(todo), len(cells) - len(todo), wall, markdown, table_md, table_csv)
