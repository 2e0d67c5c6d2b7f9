"""Per-pair result rows: JSON-lines or CSV files written as they come, and resumed after a stop.

A row is `{stamp_ns, seq, **result}` where `result` is the `pipevision detect --json` object
(DESIGN.md section 2), plus the writer's constant `fields` (process-bag: `calib_sha256`).
JSON-lines keeps it as it is; CSV flattens vectors (`axis_point_x`, ...) and 4x4 matrices
(`T_cam_pipe_00` .. `T_cam_pipe_33`), with `diagnostics` (and any other nested value) as a JSON
string. Each row is flushed when written, so an interrupted run keeps every row it finished;
`ResultsWriter(path, resume=True)` reads them back, drops a torn last line and skips the stamps
already done.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from pipevision.errors import PipevisionError, ProvenanceError
from pipevision.json_types import plain_json

FORMATS = ("jsonl", "csv")
_VEC = ("axis_point", "axis_dir", "end_point")  # (3,) vectors of the detect --json object
_MAT = ("T_cam_pipe",)  # (4, 4) matrices
CSV_COLUMNS: tuple[str, ...] = (
    "stamp_ns",
    "seq",
    "detected",
    *(f"{v}_{a}" for v in _VEC for a in "xyz"),
    *(f"{m}_{i}{j}" for m in _MAT for i in range(4) for j in range(4)),
    "radius",
    "calib_sha256",
    "diagnostics",
    "extra",
)


def json_row(result: Mapping[str, Any], stamp_ns: int, seq: int) -> dict[str, Any]:
    """The JSON-lines row of one pair: `{stamp_ns, seq, **result}` in plain JSON types."""
    return {"stamp_ns": int(stamp_ns), "seq": int(seq), **plain_json(dict(result))}


def json_line(row: Mapping[str, Any]) -> str:
    """`json.dumps(plain_json(row))`, compact, without walking a row that needs no conversion.

    json encodes lists, tuples, str keys and floats itself (numpy's float64 is a float);
    arrays and numpy scalars are converted as they come (`_as_json`). A row holding a
    non-finite number (plain_json makes it null), a key that is not a str at the top or one
    json refuses further down goes through plain_json. The one difference left: a nested key
    True, False or None is written "true", "false", "null" (plain_json: "True", ...); no row
    has one (the detection's keys are names).
    """
    if all(type(k) is str for k in row):
        try:
            return json.dumps(row, separators=(",", ":"), allow_nan=False, default=_as_json)
        except (ValueError, TypeError):  # nan / inf, or a nested non-str key
            pass
    return json.dumps(plain_json(dict(row)), separators=(",", ":"))


def _as_json(value: object) -> object:
    """What json.dumps cannot encode itself, as plain_json converts it."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, Mapping):
        return dict(value)
    raise TypeError(f"{type(value).__name__} is not JSON")


def pose_row(result: Mapping[str, Any]) -> dict[str, Any]:
    """The CSV row of a result (or of a JSON row): vectors and T_cam_pipe flattened.

    Missing or null vectors give empty cells; `diagnostics` becomes a JSON string; keys outside
    `CSV_COLUMNS` go, as JSON, into the `extra` column.
    """
    r = plain_json(dict(result))
    row: dict[str, Any] = dict.fromkeys(CSV_COLUMNS, "")
    for key in ("stamp_ns", "seq", "detected", "radius", "calib_sha256"):
        if r.get(key) is not None:
            row[key] = r[key]
    for v in _VEC:
        if r.get(v) is not None:
            for a, x in zip("xyz", np.asarray(r[v], float).reshape(3), strict=True):
                row[f"{v}_{a}"] = repr(float(x))
    for m in _MAT:
        if r.get(m) is not None:
            T = np.asarray(r[m], float).reshape(4, 4)
            for i in range(4):
                for j in range(4):
                    row[f"{m}_{i}{j}"] = repr(float(T[i, j]))
    if r.get("diagnostics") is not None:
        row["diagnostics"] = json.dumps(r["diagnostics"], separators=(",", ":"))
    known = {"stamp_ns", "seq", "detected", "radius", "calib_sha256", "diagnostics", *_VEC, *_MAT}
    extra = {k: v for k, v in r.items() if k not in known}
    if extra:
        row["extra"] = json.dumps(extra, separators=(",", ":"))
    return row


def unflatten_row(row: Mapping[str, str]) -> dict[str, Any]:
    """The JSON row of a CSV row written by `pose_row` (inverse up to float repr)."""
    out: dict[str, Any] = {"stamp_ns": int(row["stamp_ns"]), "seq": int(row["seq"])}
    out["detected"] = row["detected"] == "True"
    for v in _VEC:
        cells = [row[f"{v}_{a}"] for a in "xyz"]
        out[v] = None if "" in cells else [float(c) for c in cells]
    for m in _MAT:
        cells = [row[f"{m}_{i}{j}"] for i in range(4) for j in range(4)]
        out[m] = None if "" in cells else np.array(cells, float).reshape(4, 4).tolist()
    out["radius"] = float(row["radius"]) if row["radius"] else None
    if row.get("calib_sha256"):
        out["calib_sha256"] = row["calib_sha256"]
    out["diagnostics"] = json.loads(row["diagnostics"]) if row["diagnostics"] else None
    if row.get("extra"):
        out.update(json.loads(row["extra"]))
    return out


def results_format(path: str | Path) -> str:
    """The format, "csv" or "jsonl", of a file name (.csv, .jsonl / .ndjson / .json)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return "csv"
    if suffix in (".jsonl", ".ndjson", ".json"):
        return "jsonl"
    raise PipevisionError(f"{path}: unknown results format {suffix!r}; use .csv or .jsonl")


def _complete_lines(path: Path) -> tuple[list[str], int]:
    """The file's complete lines (ending in a newline) and the byte length they take."""
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1  # a torn last line (no newline: the run was cut) is dropped
    return data[:end].decode("utf-8").splitlines(), end


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Every complete row of a results file (CSV rows unflattened to JSON rows)."""
    path = Path(path)
    if not path.is_file():
        raise PipevisionError(f"{path}: results file not found")
    lines, _ = _complete_lines(path)
    try:
        if results_format(path) == "csv":
            return [unflatten_row(r) for r in csv.DictReader(lines)]
        return [json.loads(line) for line in lines if line.strip()]
    except (ValueError, KeyError) as err:
        raise PipevisionError(
            f"{path}: not a pipevision results file ({err}); delete it or pass another --out"
        ) from err


class ResultsWriter:
    """Appends one row per stereo pair to a .jsonl or .csv file, flushed row by row.

    Args:
        path: the file; its suffix picks the format (`results_format`).
        resume: keep the rows already in the file (`done` holds their stamps) and append;
            False starts the file afresh.
        fields: added to every row (e.g. `calib_sha256`); on resume every kept row must hold
            the same values, else a ProvenanceError (the file would mix two runs).
    """

    def __init__(
        self, path: str | Path, resume: bool = True, fields: Mapping[str, Any] | None = None
    ) -> None:
        self.path = Path(path)
        self.format = results_format(self.path)
        self.fields = dict(fields or {})
        self.done: set[int] = set()
        self.n_written = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume and self.path.is_file() and self.path.stat().st_size > 0:
            rows = read_rows(self.path)
            _check_same_fields(self.path, rows, self.fields)
            self.done = {int(r["stamp_ns"]) for r in rows}
            _, end = _complete_lines(self.path)
            with self.path.open("r+b") as f:
                f.truncate(end)
        else:
            self.path.write_text("")
        self._file: TextIO = self.path.open("a", newline="", encoding="utf-8")
        self._csv: Any = None
        if self.format == "csv":
            self._csv = csv.DictWriter(self._file, fieldnames=CSV_COLUMNS, lineterminator="\n")
            if self.path.stat().st_size == 0:
                self._csv.writeheader()
                self._file.flush()

    def write(self, result: Mapping[str, Any], stamp_ns: int, seq: int) -> None:
        """Append the row of one pair (`json_row`'s row of it) and flush it."""
        if self._csv is not None:
            self._csv.writerow(pose_row(json_row({**result, **self.fields}, stamp_ns, seq)))
        else:
            row = {"stamp_ns": int(stamp_ns), "seq": int(seq), **result, **self.fields}
            self._file.write(json_line(row) + "\n")
        self._file.flush()
        self.done.add(int(stamp_ns))
        self.n_written += 1

    def close(self) -> None:
        """Flush and close the file."""
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_same_fields(path: Path, rows: list[dict[str, Any]], fields: Mapping[str, Any]) -> None:
    for row in rows:
        for key, value in fields.items():
            if row.get(key) != value:
                raise ProvenanceError(
                    f"{path}: the row at {row.get('stamp_ns')} ns has {key} "
                    f"{row.get(key)!r}, this run {value!r}: the file holds results of another "
                    "run; start afresh with --no-resume or pass another --out"
                )


def rows_to_csv_text(rows: Iterable[Mapping[str, Any]]) -> str:
    """CSV text (header and rows) of JSON rows; for small exports and tests."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(pose_row(r))
    return buf.getvalue()
