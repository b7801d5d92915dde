"""Reading and writing tremor records: the dataset's MATLAB layout and the plain CSV format.

Both formats share the dataset's layout: one row per sEMG sample with a common time column,
and the IMU channels filled only on the rows where the IMU sampled (NaN in between, so at
148.148 Hz against 1925.93 Hz one row in 13 carries IMU values). The IMU's timestamps are
the time column at those rows.

**Plain format** (for a lab's own recordings): ``NAME.csv`` with a header row, comma
separated, NaN written as ``nan``/``NaN`` (or left empty), plus the sidecar ``NAME.json``::

    {
      "format": "tremor-record/1",
      "subject": "S1",
      "condition": "parkinson",              # parkinson | essential | unknown
      "emg_rate_hz": 1925.93,
      "imu_rate_hz": 148.148,
      "samples": 115556,                      # optional: data rows, detects truncation
      "columns": {"time": "t", "emg_flexor": "FCU", "emg_extensor": "ECRL",
                  "gyro_x": "gx", "gyro_y": "gy", "gyro_z": "gz",
                  "acc_x": "ax", "acc_y": "ay", "acc_z": "az"},
      "units": {"time": "s", "emg": "V", "gyro": "rad/s", "acc": "m/s2"},
      "imu_axes": {"fe": "+y", "rud": "+z"},  # sensor axis (and sign) of wrist FE / RUD
      "notes": "free text"
    }

``columns`` maps each channel to its CSV header name (default: the channel name itself);
the accelerometer is optional. ``units`` default to SI (s, V, rad/s, m/s2); also accepted:
ms; mV, uV; deg/s; g. Unknown keys are an error, not ignored.

**MATLAB** ``NAME.mat`` (v5/v7, read with scipy): one numeric matrix in the dataset's
column layout (1-based): 1 time, 2 flexor sEMG, 10 extensor sEMG, 20/22/24 accelerometer
x/y/z, 26/28/30 gyroscope x/y/z. Without a sidecar the units are taken as a Delsys
EMGworks export writes them (s, V, g, deg/s) and FE = +y, RUD = +z; an optional
``NAME.json`` with the same keys (``columns`` then holds 1-based column numbers, and
``variable`` names the matrix when the file holds several) overrides that. MATLAB
``table`` objects and v7.3 (HDF5) files cannot be read here; export the matrix first (the
error says how).
"""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from cosim_common.settings import ProblemList
from tremor_data.record import (AXES, CONDITIONS, PINHEIRO_EMG_RATE_HZ, PINHEIRO_IMU_RATE_HZ,
                                RecordError, TremorRecord, check_record,
                                parse_axis)

FORMAT_TAG = "tremor-record/1"
EMG_CHANNELS = ("emg_flexor", "emg_extensor")
GYRO_CHANNELS = tuple(f"gyro_{a}" for a in AXES)
ACC_CHANNELS = tuple(f"acc_{a}" for a in AXES)
CHANNELS = ("time", *EMG_CHANNELS, *ACC_CHANNELS, *GYRO_CHANNELS)
#: the dataset's 1-based MATLAB columns (reference document section 5)
PINHEIRO_COLUMNS = {"time": 1, "emg_flexor": 2, "emg_extensor": 10, "acc_x": 20, "acc_y": 22,
                    "acc_z": 24, "gyro_x": 26, "gyro_y": 28, "gyro_z": 30}
#: unit name -> factor to SI, per quantity
UNIT_FACTORS = {
    "time": {"s": 1.0, "ms": 1e-3},
    "emg": {"V": 1.0, "mV": 1e-3, "uV": 1e-6},
    "gyro": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "acc": {"m/s2": 1.0, "g": 9.80665},
}
SI_UNITS = {"time": "s", "emg": "V", "gyro": "rad/s", "acc": "m/s2"}
DELSYS_UNITS = {"time": "s", "emg": "V", "gyro": "deg/s", "acc": "g"}
DEFAULT_IMU_AXES = {"fe": "+y", "rud": "+z"}
SIDECAR_KEYS = ("format", "subject", "condition", "emg_rate_hz", "imu_rate_hz", "samples",
                "columns", "units", "imu_axes", "notes", "variable")


def sidecar_path(path: Path) -> Path:
    return Path(path).with_suffix(".json")


# --- sidecar -----------------------------------------------------------------------------

def read_sidecar(path: Path, required: bool) -> dict:
    """The sidecar of ``path`` as a checked dict (``{}`` if absent and not required)."""
    side = sidecar_path(path)
    if not side.exists():
        if required:
            raise RecordError(path, None, f"the sidecar {side.name} (rates, channel names, units) "
                              "is missing; see tremor_data.formats for its keys")
        return {}
    try:
        meta = json.loads(side.read_text())
    except json.JSONDecodeError as exc:
        raise RecordError(side, None, f"is not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise RecordError(side, None, "must hold one JSON object")
    problems = _sidecar_problems(meta, column_type=int if Path(path).suffix == ".mat" else str)
    if problems:
        raise RecordError(side, None, "invalid sidecar:\n" + "\n".join(f"  - {p}" for p in problems))
    return meta


def _sidecar_problems(meta: dict, column_type: type) -> ProblemList:
    p = ProblemList()
    unknown = sorted(set(meta) - set(SIDECAR_KEYS))
    if unknown:
        p.append(f"unknown key(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(SIDECAR_KEYS)}")
    if "format" in meta:
        p.check_choice("format", meta["format"], [FORMAT_TAG])
    if "condition" in meta:
        p.check_choice("condition", meta["condition"], CONDITIONS)
    for key in ("emg_rate_hz", "imu_rate_hz"):
        if key in meta:
            p.check_range(key, meta[key], 0.0, 1e6, "Hz", low_open=True)
    if "samples" in meta:
        p.check_integer("samples", meta["samples"], 1)
    for key in ("subject", "notes", "variable"):
        if key in meta and not isinstance(meta[key], str):
            p.append(f"{key} must be a string, got {meta[key]!r}")
    columns = meta.get("columns", {})
    if not isinstance(columns, dict):
        p.append(f"columns must be an object mapping channel -> column, got {columns!r}")
    else:
        for channel, column in columns.items():
            if channel not in CHANNELS:
                p.append(f"columns: unknown channel {channel!r}; channels: {', '.join(CHANNELS)}")
            elif column_type is int and not (isinstance(column, int) and column >= 1):
                p.append(f"columns.{channel} must be a 1-based column number for a .mat file, "
                         f"got {column!r}")
            elif column_type is str and not isinstance(column, str):
                p.append(f"columns.{channel} must be a CSV header name, got {column!r}")
    units = meta.get("units", {})
    if not isinstance(units, dict):
        p.append(f"units must be an object, got {units!r}")
    else:
        for quantity, unit in units.items():
            if quantity not in UNIT_FACTORS:
                p.append(f"units: unknown quantity {quantity!r}; quantities: {', '.join(UNIT_FACTORS)}")
            else:
                p.check_choice(f"units.{quantity}", unit, UNIT_FACTORS[quantity])
    axes = meta.get("imu_axes", {})
    if not isinstance(axes, dict) or set(axes) - {"fe", "rud"}:
        p.append(f"imu_axes must map 'fe' and 'rud' to +x/-x/+y/-y/+z/-z, got {axes!r}")
    else:
        for joint, spec in axes.items():
            try:
                parse_axis(spec)
            except RecordError as exc:
                p.append(f"imu_axes.{joint}: {exc.problem}")
    return p


def _metadata(path: Path, meta: dict, default_units: dict, default_rates: tuple[float, float] | None):
    units = {**default_units, **meta.get("units", {})}
    if default_rates is None:
        missing = [k for k in ("emg_rate_hz", "imu_rate_hz") if k not in meta]
        if missing:
            raise RecordError(sidecar_path(path), ", ".join(missing), "rate missing from the sidecar")
        rates = (meta["emg_rate_hz"], meta["imu_rate_hz"])
    else:
        rates = (meta.get("emg_rate_hz", default_rates[0]), meta.get("imu_rate_hz", default_rates[1]))
    return dict(subject=meta.get("subject", Path(path).stem), condition=meta.get("condition", "unknown"),
                emg_rate_hz=float(rates[0]), imu_rate_hz=float(rates[1]),
                imu_axes={**DEFAULT_IMU_AXES, **meta.get("imu_axes", {})},
                notes=meta.get("notes", "")), units


# --- the common layout: a full-rate matrix with NaN between IMU samples ------------------

def _record_from_columns(path: Path, columns: dict[str, np.ndarray], units: dict, **meta) -> TremorRecord:
    """Build and check a record from full-length columns (IMU columns NaN between samples)."""
    factor = {ch: UNIT_FACTORS[_quantity(ch)][units[_quantity(ch)]] for ch in columns}
    t = columns["time"] * factor["time"]
    # the IMU sampled where its FE gyro axis carries a value; every IMU channel must agree
    fe_channel = f"gyro_{meta['imu_axes']['fe'][1]}"
    imu_rows = np.isfinite(columns[fe_channel])
    imu_channels = [c for c in (*GYRO_CHANNELS, *ACC_CHANNELS) if c in columns]
    for channel in imu_channels:
        differs = np.isfinite(columns[channel]) != imu_rows
        if differs.any():
            row = int(np.flatnonzero(differs)[0])
            raise RecordError(path, channel, f"its samples are not on the rows of {fe_channel} "
                              f"(first difference at data row {row + 1}): all IMU channels must "
                              "be sampled together")

    def imu(prefix):
        names = [f"{prefix}_{a}" for a in AXES]
        present = [n in columns for n in names]
        if not any(present):
            return None
        if not all(present):
            missing = names[present.index(False)]
            raise RecordError(path, missing, f"missing: the {prefix} needs all three axes "
                              f"({', '.join(names)})")
        return np.column_stack([columns[n][imu_rows] * factor[n] for n in names])

    record = TremorRecord(source=Path(path), t_emg=t,
                          emg_flexor=columns["emg_flexor"] * factor["emg_flexor"],
                          emg_extensor=columns["emg_extensor"] * factor["emg_extensor"],
                          t_imu=t[imu_rows], gyro=imu("gyro"), acc=imu("acc"), **meta)
    return check_record(record)


def _quantity(channel: str) -> str:
    return channel.split("_")[0]


def _layout_matrix(record: TremorRecord, units: dict) -> tuple[list[str], np.ndarray]:
    """The record as the dataset's full-rate matrix (columns in ``CHANNELS`` order, the
    accelerometer left out if absent), in ``units``."""
    rows = np.searchsorted(record.t_emg, record.t_imu)
    rows = np.clip(rows, 1, record.t_emg.size - 1)
    nearer_left = record.t_imu - record.t_emg[rows - 1] < record.t_emg[rows] - record.t_imu
    rows = np.where(nearer_left, rows - 1, rows)
    if np.any(np.diff(rows) <= 0):
        raise RecordError(record.source, "imu time", "two IMU samples fall on the same sEMG row: "
                          "the IMU rate must be below the sEMG rate")
    names = [c for c in CHANNELS if not (c.startswith("acc") and record.acc is None)]
    matrix = np.full((record.t_emg.size, len(names)), np.nan)
    to_unit = {q: 1.0 / UNIT_FACTORS[q][units[q]] for q in UNIT_FACTORS}
    matrix[:, 0] = record.t_emg * to_unit["time"]
    matrix[:, 1] = record.emg_flexor * to_unit["emg"]
    matrix[:, 2] = record.emg_extensor * to_unit["emg"]
    for name, values in (("gyro", record.gyro), ("acc", record.acc)):
        if values is None:
            continue
        for i, axis in enumerate(AXES):
            matrix[rows, names.index(f"{name}_{axis}")] = values[:, i] * to_unit[name]
    return names, matrix


def _sidecar_for(record: TremorRecord, columns: dict, units: dict, samples: int) -> dict:
    return {"format": FORMAT_TAG, "subject": record.subject, "condition": record.condition,
            "emg_rate_hz": record.emg_rate_hz, "imu_rate_hz": record.imu_rate_hz,
            "samples": samples, "columns": columns, "units": units,
            "imu_axes": dict(record.imu_axes), "notes": record.notes}


# --- CSV ---------------------------------------------------------------------------------

def write_record_csv(record: TremorRecord, path: Path) -> Path:
    """Write ``record`` as ``path`` (.csv, SI units) plus its sidecar; returns the CSV path."""
    path = Path(path).with_suffix(".csv")
    path.parent.mkdir(parents=True, exist_ok=True)
    names, matrix = _layout_matrix(record, SI_UNITS)
    np.savetxt(path, matrix, fmt="%.9g", delimiter=",", header=",".join(names), comments="")
    meta = _sidecar_for(record, {n: n for n in names}, dict(SI_UNITS), matrix.shape[0])
    sidecar_path(path).write_text(json.dumps(meta, indent=2) + "\n")
    return path


def load_csv_record(path: Path) -> TremorRecord:
    path = Path(path)
    meta = read_sidecar(path, required=True)
    info, units = _metadata(path, meta, SI_UNITS, default_rates=None)
    with open(path, "r", newline="") as f:
        header_line = f.readline()
        text = f.read()
    if not header_line.strip():
        raise RecordError(path, None, "is empty (no header row)")
    header = [h.strip() for h in header_line.strip().split(",")]
    mapping = {ch: ch for ch in CHANNELS if ch in header}
    mapping.update(meta.get("columns", {}))
    required = ("time", *EMG_CHANNELS, *GYRO_CHANNELS)
    for channel in dict.fromkeys((*required, *mapping)):
        name = mapping.get(channel, channel)
        if name not in header:
            raise RecordError(path, channel, f"missing: no column named {name!r} in the header "
                              f"({', '.join(header)})")
    data = _parse_csv_body(path, text, len(header))
    if "samples" in meta and data.shape[0] != meta["samples"]:
        raise RecordError(path, None, f"truncated: {data.shape[0]} data rows, the sidecar declares "
                          f"{meta['samples']}")
    columns = {ch: data[:, header.index(name)] for ch, name in mapping.items()}
    return _record_from_columns(path, columns, units, **info)


def _parse_csv_body(path: Path, text: str, n_columns: int) -> np.ndarray:
    """Parse the data rows (fast path: numpy's C parser; empty fields need a slower one)."""
    if not text.strip():
        raise RecordError(path, None, "has a header but no data rows")
    try:
        data = np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2)
    except ValueError:
        data = None
    if data is None:
        _raise_on_ragged_line(path, text, n_columns)
        try:
            data = np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2,
                              converters=lambda s: float(s) if s.strip() else math.nan)
        except ValueError as exc:
            raise RecordError(path, None, f"a value is not a number: {exc}") from None
    if data.shape[1] != n_columns:
        raise RecordError(path, None, f"rows have {data.shape[1]} fields, the header {n_columns}")
    return data


def _raise_on_ragged_line(path: Path, text: str, n_columns: int) -> None:
    for number, line in enumerate(text.splitlines(), start=2):
        fields = line.count(",") + 1
        if line.strip() and fields != n_columns:
            last = number == text.rstrip("\n").count("\n") + 2
            what = "truncated: the last line" if last else f"line {number}"
            raise RecordError(path, None, f"{what} has {fields} field(s), the header has {n_columns}"
                              + (" (the file ends in the middle of a row)" if last else ""))


# --- MATLAB ------------------------------------------------------------------------------

EXPORT_HINT = ("in MATLAB, export the acquisition as a numeric matrix in the dataset's column "
               "layout: M = table2array(T); save('S1.mat', 'M', '-v7')  (or writematrix(M, 'S1.csv') "
               "with a JSON sidecar)")


def load_mat_record(path: Path, variable: str | None = None) -> TremorRecord:
    from scipy.io import loadmat
    from scipy.io.matlab import MatlabOpaque

    path = Path(path)
    meta = read_sidecar(path, required=False)
    info, units = _metadata(path, meta, DELSYS_UNITS, (PINHEIRO_EMG_RATE_HZ, PINHEIRO_IMU_RATE_HZ))
    with open(path, "rb") as f:
        head = f.read(128)
    if b"MATLAB 7.3" in head:
        raise RecordError(path, None, "is a MATLAB v7.3 (HDF5) file, which needs h5py (not "
                          f"installed); {EXPORT_HINT}")
    try:
        contents = loadmat(path)
    except Exception as exc:  # scipy raises several types for damaged files
        raise RecordError(path, None, f"cannot be read as a MATLAB v5/v7 file (truncated or "
                          f"damaged?): {exc}") from None
    variables = {k: v for k, v in contents.items() if not k.startswith("__")}
    variable = variable or meta.get("variable")
    columns_needed = {**PINHEIRO_COLUMNS, **meta.get("columns", {})}
    if variable is not None:
        if variable not in variables:
            raise RecordError(path, variable, f"no such variable; the file holds {', '.join(variables)}")
        candidates = [variable]
    else:
        candidates = [k for k, v in variables.items() if isinstance(v, np.ndarray)
                      and v.dtype.kind in "fiu" and v.ndim == 2 and min(v.shape) > 1]
    if not candidates:
        opaque = [k for k, v in variables.items() if isinstance(v, MatlabOpaque)
                  or (isinstance(v, np.ndarray) and v.dtype == object)]
        what = (f"holds MATLAB objects ({', '.join(opaque)}), e.g. a table, which scipy cannot read"
                if opaque else "holds no numeric matrix")
        raise RecordError(path, None, f"{what}; {EXPORT_HINT}")
    if len(candidates) > 1:
        raise RecordError(path, None, f"holds several numeric matrices ({', '.join(candidates)}); "
                          "name one with variable=... or \"variable\" in the sidecar")
    matrix = variables[candidates[0]]
    if not (isinstance(matrix, np.ndarray) and matrix.dtype.kind in "fiu" and matrix.ndim == 2):
        raise RecordError(path, candidates[0], f"is not a numeric matrix; {EXPORT_HINT}")
    matrix = matrix.astype(float)
    if matrix.shape[0] < matrix.shape[1]:
        raise RecordError(path, candidates[0], f"has {matrix.shape[0]} rows and {matrix.shape[1]} "
                          "columns: one row per sample is expected (transpose it: M = M.')")
    columns = {}
    for channel, column in columns_needed.items():
        if column > matrix.shape[1]:
            raise RecordError(path, channel, f"missing: column {column} needed, the matrix "
                              f"'{candidates[0]}' has {matrix.shape[1]} columns")
        columns[channel] = matrix[:, column - 1]
    if "samples" in meta and matrix.shape[0] != meta["samples"]:
        raise RecordError(path, None, f"truncated: {matrix.shape[0]} rows, the sidecar declares "
                          f"{meta['samples']}")
    return _record_from_columns(path, columns, units, **info)


def write_record_mat(record: TremorRecord, path: Path, units: dict | None = None) -> Path:
    """Write ``record`` as the dataset's numeric matrix ``data`` (30 columns, v5 file) in
    ``units`` (default: as Delsys exports them), plus a sidecar with subject and units."""
    from scipy.io import savemat

    units = dict(units or DELSYS_UNITS)
    path = Path(path).with_suffix(".mat")
    path.parent.mkdir(parents=True, exist_ok=True)
    names, layout = _layout_matrix(record, units)
    matrix = np.full((layout.shape[0], max(PINHEIRO_COLUMNS.values())), np.nan)
    for i, name in enumerate(names):
        matrix[:, PINHEIRO_COLUMNS[name] - 1] = layout[:, i]
    savemat(path, {"data": matrix}, do_compression=True)
    meta = _sidecar_for(record, {n: PINHEIRO_COLUMNS[n] for n in names}, units, matrix.shape[0])
    meta["variable"] = "data"
    sidecar_path(path).write_text(json.dumps(meta, indent=2) + "\n")
    return path


# --- entry point -------------------------------------------------------------------------

def load_record(path, variable: str | None = None) -> TremorRecord:
    """Load a record from ``NAME.csv`` (+ ``NAME.json``) or ``NAME.mat`` (+ optional
    ``NAME.json``); raises ``RecordError`` naming file, channel and problem, or
    ``FileNotFoundError``."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such record: {path}")
    if path.suffix.lower() == ".csv":
        return load_csv_record(path)
    if path.suffix.lower() == ".mat":
        return load_mat_record(path, variable)
    raise RecordError(path, None, f"unknown record format {path.suffix!r}: expected .csv (with a "
                      ".json sidecar) or .mat")


__all__ = ["load_record", "write_record_csv", "write_record_mat", "read_sidecar"]
