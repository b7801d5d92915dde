"""Tremor data: the Pinheiro et al. dataset's loader, a plain format for a lab's own
recordings, physiological synthetic subjects, and the thesis's section-2.2 preprocessing
as a dataset for the predictors (numpy arrays or a torch ``Dataset``).

Loader API (what the tremor source and the predictors build on)::

    from tremor_data import PreprocessSettings, load_record, load_truth, preprocess

    record = load_record("data/synthetic/S1.csv")    # or a dataset .mat; RecordError if unusable
    record.t_emg, record.emg_flexor, record.emg_extensor   # raw sEMG (s, V) at 1925.93 Hz
    record.t_imu, record.gyro_fe, record.gyro_rud          # wrist rates (s, rad/s) at 148.148 Hz

    signals = preprocess(record, PreprocessSettings(rate_hz=200.0))   # 1000.0 by default
    signals.t                                  # common time base (s), 1 / rate_hz apart
    signals.channels["emg_flexor"]             # sEMG RMS envelopes (V), zero-phase
    signals.channels["emg_extensor"]
    signals.channels["angle_fe"]               # tremor angles (rad, band 1-20 Hz),
    signals.channels["angle_rud"]              #   + = extension / radial deviation

    truth = load_truth("data/synthetic/S1.csv")   # synthetic subjects only
    truth.arrays["t"], truth.arrays["tau_muscle_fe"], truth.arrays["tau_muscle_rud"]  # N*m, 1 kHz

For training (``tremor_data.dataset``): ``TremorDataset(signals, WindowSettings())`` splits
chronologically (80/20 train+validation/test, then 80/20 train/validation), fits the
min-max scaler on the training part only and keeps it with ``rate_hz``; ``.split(name)``
gives windows of 1.0 s input + 0.1 s output as arrays, ``.torch_dataset(name)`` the same as
a torch ``Dataset``.

Modules: ``record`` (the raw record, its checks, ``RecordError``), ``formats`` (the file
formats: see its docstring for the CSV + JSON sidecar and the MATLAB column layout),
``synthetic`` (the generator and its ground truth), ``preprocessing``, ``dataset``,
``analysis`` (dominant frequency, cross-correlation lag), ``report`` (info and
spectrogram), ``commands`` (``tremorsim data ...``). Heavy packages (scipy, matplotlib,
torch, exudyn) are imported only inside the functions that need them.
"""
from tremor_data.dataset import MinMaxScaler, TremorDataset, WindowSettings
from tremor_data.formats import load_record, write_record_csv, write_record_mat
from tremor_data.preprocessing import PreprocessSettings, ProcessedRecord, preprocess
from tremor_data.record import RecordError, TremorRecord
from tremor_data.synthetic import DEFAULT_SUBJECTS, SubjectSettings, load_truth, synthesize, write_subject

__all__ = ["DEFAULT_SUBJECTS", "MinMaxScaler", "PreprocessSettings", "ProcessedRecord", "RecordError",
           "SubjectSettings", "TremorDataset", "TremorRecord", "WindowSettings", "load_record",
           "load_truth", "preprocess", "synthesize", "write_record_csv", "write_record_mat",
           "write_subject"]
