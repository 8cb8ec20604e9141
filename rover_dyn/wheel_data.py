"""Reading single-wheel test-bed measurements (CSV) with validation.

Canonical columns (SI; angles in degrees as the column name says):

| column          | required | meaning |
|-----------------|----------|---------|
| slip            | yes      | slip ratio s in [-1, 1] |
| slip_angle_deg  | no (0)   | slip angle beta [deg] |
| load_N          | yes      | vertical load W [N] |
| Fx_N            | channel  | drawbar pull / traction along the heading [N] |
| Fy_N            | channel  | side force, positive opposing the lateral slip [N] |
| Fz_N            | channel  | vertical force [N] |
| sinkage_m       | channel  | sinkage [m] |
| T_Nm            | channel  | wheel torque [N m] |
| <ch>_std_<unit> | no       | per-row standard deviation of a channel, e.g. Fx_std_N |

Aliases accepted (roverdevkit's file): drawbar_pull_N -> Fx_N, torque_Nm -> T_Nm.
At least one force/torque channel is required. Errors name the column and the row
(1-based data row, as a spreadsheet shows it after the header).
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import DataError, ParameterError

CHANNELS = ("Fx_N", "Fy_N", "Fz_N", "sinkage_m", "T_Nm")
ALIASES = {"drawbar_pull_N": "Fx_N", "torque_Nm": "T_Nm"}
STD_COLUMNS = {
    "Fx_N": "Fx_std_N",
    "Fy_N": "Fy_std_N",
    "Fz_N": "Fz_std_N",
    "sinkage_m": "sinkage_std_m",
    "T_Nm": "T_std_Nm",
}


@dataclass
class WheelData:
    """Measured single-wheel data: inputs (slip, slip_angle [rad], load [N]), channels with
    optional per-row std, and the raw text columns (e.g. wheel, source) for grouping."""

    slip: np.ndarray
    slip_angle: np.ndarray
    load: np.ndarray
    channels: dict[str, np.ndarray]
    std: dict[str, np.ndarray] = field(default_factory=dict)
    text: dict[str, list[str]] = field(default_factory=dict)
    numeric: dict[str, np.ndarray] = field(default_factory=dict)
    path: str = ""
    file_row: np.ndarray | None = None  # each row's number among the file's data rows (None: 1, 2, ...)

    def __len__(self) -> int:
        return int(self.slip.shape[0])

    def row_number(self, i: int) -> int:
        """Row ``i``'s number among the file's data rows (1-based; a ``--where`` selection and
        :meth:`subset` keep the file's numbering, so an error names the row the user sees)."""
        return int(self.file_row[i]) if self.file_row is not None else i + 1

    def advance_speed(self) -> np.ndarray | None:
        """|v_x| = V |cos(slip_angle)| [m/s] per row, the wheel centre's speed along its heading,
        where the file gives the travel speed V (column ``carriage_speed_m_s``); None where it
        does not (:func:`rover_dyn.terramechanics.slip.advance_faded` takes it)."""
        V = self.numeric.get("carriage_speed_m_s")
        return None if V is None else np.abs(V * np.cos(self.slip_angle))

    def subset(self, mask) -> WheelData:
        mask = np.asarray(mask)
        idx = np.flatnonzero(mask) if mask.dtype == bool else mask
        return WheelData(
            self.slip[idx],
            self.slip_angle[idx],
            self.load[idx],
            {k: v[idx] for k, v in self.channels.items()},
            {k: v[idx] for k, v in self.std.items()},
            {k: [v[i] for i in idx] for k, v in self.text.items()},
            {k: v[idx] for k, v in self.numeric.items()},
            self.path,
            None if self.file_row is None else self.file_row[idx],
        )


def _parse_float(text: str, column: str, row: int, path=None) -> float:
    where = f"{path}: " if path is not None else ""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise DataError(f"{where}column {column!r}, row {row}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise DataError(f"{where}column {column!r}, row {row}: value {text!r} is not finite (NaN/inf)")
    return value


def read_csv_table(path) -> tuple[list[str], list[dict[str, str]]]:
    """The header and the data rows (dicts, cells stripped; blank lines skipped) of a CSV
    file, strictly: a :class:`DataError` naming the file for a path that is not a file, a
    file that is not UTF-8 text (the byte offset and line), a header naming a column twice,
    a row with fewer or more cells than the header (its data row and line), or malformed
    CSV. A UTF-8 byte-order mark is ignored."""
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such file")
    if not path.is_file():
        raise DataError(f"{path}: not a file (a {'directory' if path.is_dir() else 'special file'}); give a CSV file")
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise DataError(
            f"{path}: not UTF-8 text: byte 0x{data[exc.start]:02x} at byte offset {exc.start} (line {line}); "
            "save the file as UTF-8 CSV"
        ) from None
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader, None)
        if header is None:
            raise DataError(f"{path}: empty file (no header)")
        header = [h.strip() for h in header]
        seen: dict[str, int] = {}
        for k, h in enumerate(header, start=1):
            if h in seen:
                raise DataError(
                    f"{path}: column {h!r} appears twice in the header (columns {seen[h]} and {k}); "
                    "each column name must be unique"
                )
            seen[h] = k
        rows: list[dict[str, str]] = []
        for cells in reader:
            if not cells or all(not c.strip() for c in cells) and len(cells) <= 1:
                continue  # a blank line
            if len(cells) != len(header):
                raise DataError(
                    f"{path}: row {len(rows) + 1} (line {reader.line_num}): {len(cells)} cells, the header has "
                    f"{len(header)} ({'missing' if len(cells) < len(header) else 'extra'} cells)"
                )
            rows.append({h: c.strip() for h, c in zip(header, cells)})
    except csv.Error as exc:
        raise DataError(f"{path}: line {reader.line_num}: malformed CSV ({exc})") from None
    return header, rows


def load_wheel_data(path, require_channels=(), rows=None) -> WheelData:
    """Read and validate a single-wheel CSV (:func:`read_csv_table`, then every column).
    ``rows``: optional predicate on the raw row dict (e.g. select one wheel type) applied
    before validation."""
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError("path", path, "a CSV file path (str or os.PathLike)", "load_wheel_data")
    path = Path(path)
    raw_header, table = read_csv_table(path)
    header = [ALIASES.get(h, h) for h in raw_header]
    for k, h in enumerate(header):
        if h != raw_header[k] and h in raw_header:
            raise DataError(
                f"{path}: columns {raw_header[k]!r} and {h!r} are the same quantity ({raw_header[k]!r} is an alias "
                f"of {h!r}); keep one"
            )
    raw_rows = [{ALIASES.get(k, k): v for k, v in r.items()} for r in table]
    file_row = list(range(1, len(raw_rows) + 1))  # each kept row's number among the file's data rows
    if rows is not None:
        kept = [k for k, r in enumerate(raw_rows) if rows(r)]
        raw_rows = [raw_rows[k] for k in kept]
        file_row = [k + 1 for k in kept]
        if table and not raw_rows:
            raise DataError(
                f"{path}: no row matches the row selection (--where / where=; {len(table)} rows without it)"
            )
    for col in ("slip", "load_N"):
        if col not in header:
            raise DataError(f"{path}: missing required column {col!r} (columns: {', '.join(header)})")
    present = [c for c in CHANNELS if c in header]
    if not present:
        raise DataError(f"{path}: no measurement channel; need at least one of {', '.join(CHANNELS)}")
    for c in require_channels:
        if c not in header:
            raise DataError(f"{path}: missing required column {c!r} (columns: {', '.join(header)})")
    if not raw_rows:
        raise DataError(f"{path}: no data rows")

    def column(name, optional_empty=False):
        vals = []
        for r, i in zip(raw_rows, file_row):
            txt = r.get(name, "")
            if optional_empty and (txt is None or txt == ""):
                vals.append(np.nan)
                continue
            if txt is None or txt == "":
                raise DataError(f"{path}: column {name!r}, row {i}: empty value")
            vals.append(_parse_float(txt, name, i, path))
        return np.array(vals, dtype=float)

    slip = column("slip")
    bad = np.flatnonzero((slip < -1.0) | (slip > 1.0))
    if bad.size:
        i = int(bad[0])
        raise DataError(f"{path}: column 'slip', row {file_row[i]}: {slip[i]} is outside [-1, 1]")
    beta = np.radians(column("slip_angle_deg")) if "slip_angle_deg" in header else np.zeros_like(slip)
    bad = np.flatnonzero(np.abs(beta) > math.pi / 2 + 1e-12)
    if bad.size:
        i = int(bad[0])
        raise DataError(
            f"{path}: column 'slip_angle_deg', row {file_row[i]}: {np.degrees(beta[i])} is outside [-90, 90]"
        )
    load = column("load_N")
    bad = np.flatnonzero(load <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise DataError(f"{path}: column 'load_N', row {file_row[i]}: {load[i]} must be > 0")
    channels, std = {}, {}
    for c in present:
        # a channel may be partly empty (e.g. torque not reported): kept as NaN, masked later
        v = column(c, optional_empty=True)
        if np.isnan(v).all():
            continue
        channels[c] = v
        sc = STD_COLUMNS[c]
        if sc in header:
            sv = column(sc, optional_empty=True)
            bad = np.flatnonzero(sv < 0)
            if bad.size:
                raise DataError(f"{path}: column {sc!r}, row {file_row[int(bad[0])]}: negative standard deviation")
            std[c] = sv
    if not channels:
        raise DataError(f"{path}: every measurement channel is empty")
    text, numeric = {}, {}
    for h in header:
        if h in channels or h in ("slip", "slip_angle_deg", "load_N") or h in STD_COLUMNS.values():
            continue
        vals = [r.get(h, "") for r in raw_rows]
        try:
            numeric[h] = np.array([float(v) for v in vals])
        except (TypeError, ValueError):
            text[h] = vals
    return WheelData(slip, beta, load, channels, std, text, numeric, str(path), np.asarray(file_row, dtype=int))
