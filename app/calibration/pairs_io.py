"""Reading point-pair files (JSON or CSV) for calibration, with errors that name the bad entry.

JSON: ``{"pairs": [{"robot": [x, y, z], "camera": [x, y, z], "pixel": [u, v]}, ...]}``, metres
and pixels; each pair needs "robot" and at least one of "camera" / "pixel", and every pair must
carry the same kinds. CSV: header ``robot_x,robot_y,robot_z`` plus ``camera_x,camera_y,camera_z``
and/or ``u,v`` (an optional ``label`` column is ignored). Both are UTF-8, with or without the
byte-order mark Excel writes. Any problem is a ValueError naming the file and the entry.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PAIR_KEYS = {"robot": 3, "camera": 3, "pixel": 2}
OPTIONAL_KEYS = ("label",)
CSV_COLUMNS = {
    "robot": ("robot_x", "robot_y", "robot_z"),
    "camera": ("camera_x", "camera_y", "camera_z"),
    "pixel": ("u", "v"),
}


@dataclass(frozen=True)
class PairSet:
    """Paired measurements: points_base (N, 3) [m]; points_cam (N, 3) [m] or None; pixels (N, 2) [px]
    or None; source names the file they came from."""

    points_base: np.ndarray
    points_cam: np.ndarray | None
    pixels: np.ndarray | None
    source: str

    def __len__(self) -> int:
        return int(self.points_base.shape[0])

    def to_json(self) -> list[dict]:
        """The pairs in the JSON pair-file layout (lists of floats)."""
        out = []
        for i in range(len(self)):
            pair = {"robot": self.points_base[i].tolist()}
            if self.points_cam is not None:
                pair["camera"] = self.points_cam[i].tolist()
            if self.pixels is not None:
                pair["pixel"] = self.pixels[i].tolist()
            out.append(pair)
        return out


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{where}: expected a number, got {_short(value)}")
    try:
        out = float(value)
    except OverflowError:  # an integer beyond the float range
        raise ValueError(f"{where}: number out of range") from None
    if not math.isfinite(out):
        raise ValueError(f"{where}: non-finite value {value!r}")
    return out


def _short(value, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def read_text(path: Path) -> str:
    """The file's text as UTF-8 (a leading byte-order mark dropped); ValueError naming the file."""
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror or exc})") from None


def load_json(path: Path):
    """Parse the file as JSON; ValueError naming the file, line and column on any problem."""
    text = read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    except RecursionError:
        raise ValueError(f"{path}: not valid JSON (nested too deeply)") from None
    except ValueError as exc:  # e.g. an integer literal with too many digits
        raise ValueError(f"{path}: not valid JSON ({exc})") from None


def _vector(value, width: int, where: str) -> list[float]:
    if not isinstance(value, list) or len(value) != width:
        raise ValueError(f"{where}: expected a list of {width} numbers, got {_short(value)}")
    return [_number(v, f"{where}[{k}]") for k, v in enumerate(value)]


def _assemble(columns: dict[str, list], source: str) -> PairSet:
    n = len(columns["robot"])
    if n == 0:
        raise ValueError(f"{source}: no point pairs found")
    for kind in ("camera", "pixel"):
        have = [row is not None for row in columns[kind]]
        if any(have) and not all(have):
            missing = have.index(False)
            raise ValueError(
                f"{source}: pair {missing} has no '{kind}' but others do; give it for every pair or none"
            )
    if all(row is None for row in columns["camera"]) and all(row is None for row in columns["pixel"]):
        raise ValueError(f"{source}: pairs need 'camera' [x, y, z] and/or 'pixel' [u, v] beside 'robot'")

    def stack(kind):
        rows = columns[kind]
        return None if rows[0] is None else np.array(rows, dtype=float)

    return PairSet(stack("robot"), stack("camera"), stack("pixel"), source)


def _read_json(path: Path) -> PairSet:
    data = load_json(path)
    if not isinstance(data, dict) or "pairs" not in data:
        raise ValueError(f"{path}: expected an object with a 'pairs' list")
    pairs = data["pairs"]
    if not isinstance(pairs, list):
        raise ValueError(f"{path}: 'pairs' must be a list, got {type(pairs).__name__}")
    columns: dict[str, list] = {kind: [] for kind in PAIR_KEYS}
    for i, pair in enumerate(pairs):
        where = f"{path}: pairs[{i}]"
        if not isinstance(pair, dict):
            raise ValueError(f"{where}: expected an object, got {_short(pair)}")
        unknown = sorted(set(pair) - set(PAIR_KEYS) - set(OPTIONAL_KEYS))
        if unknown:
            valid = ", ".join([*PAIR_KEYS, *OPTIONAL_KEYS])
            raise ValueError(f"{where}: unknown key(s) {', '.join(map(_short, unknown))}; valid keys: {valid}")
        if "robot" not in pair:
            raise ValueError(f"{where}: missing 'robot' [x, y, z]")
        for kind, width in PAIR_KEYS.items():
            columns[kind].append(_vector(pair[kind], width, f"{where}.{kind}") if kind in pair else None)
    return _assemble(columns, str(path))


def _read_csv(path: Path) -> PairSet:
    text = read_text(path)
    try:
        return _parse_csv(io.StringIO(text, newline=""), path)
    except csv.Error as exc:  # a NUL byte, an unterminated quote at the end, a huge field
        raise ValueError(f"{path}: not a readable CSV file ({exc})") from None


def _parse_csv(fh, path: Path) -> PairSet:
    reader = csv.reader(fh)
    header = next(reader, None)
    if header is None:
        raise ValueError(f"{path}: empty file; expected a header row")
    header = [h.strip() for h in header]
    known = {c for cols in CSV_COLUMNS.values() for c in cols} | set(OPTIONAL_KEYS)
    unknown = [h for h in header if h not in known]
    if unknown:
        raise ValueError(
            f"{path}: unknown column(s) {', '.join(map(_short, unknown))}; "
            f"valid columns: {', '.join(sorted(known))}"
        )
    repeated = sorted({h for h in header if header.count(h) > 1})
    if repeated:
        raise ValueError(f"{path}: column(s) {', '.join(repeated)} appear more than once in the header")
    present = {}
    for kind, cols in CSV_COLUMNS.items():
        found = [c in header for c in cols]
        if any(found) and not all(found):
            missing = [c for c, f in zip(cols, found) if not f]
            raise ValueError(f"{path}: header has part of {kind} but lacks {', '.join(missing)}")
        present[kind] = all(found)
    if not present["robot"]:
        raise ValueError(f"{path}: header must contain robot_x,robot_y,robot_z")
    columns: dict[str, list] = {kind: [] for kind in CSV_COLUMNS}
    for row in reader:
        line = reader.line_num
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise ValueError(f"{path}: line {line} has {len(row)} fields, the header has {len(header)}")
        cells = dict(zip(header, (cell.strip() for cell in row)))
        for kind, cols in CSV_COLUMNS.items():
            if not present[kind]:
                columns[kind].append(None)
                continue
            values = []
            for c in cols:
                try:
                    value = float(cells[c])
                except (ValueError, OverflowError):
                    raise ValueError(
                        f"{path}: line {line}, column {c}: {cells[c]!r} is not a number"
                    ) from None
                if not math.isfinite(value):
                    raise ValueError(f"{path}: line {line}, column {c}: non-finite value {cells[c]!r}")
                values.append(value)
            columns[kind].append(values)
    return _assemble(columns, str(path))


def read_pairs(path) -> PairSet:
    """Read a .json or .csv pair file; raises ValueError naming the file, entry and problem."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file" if not path.exists() else f"{path}: not a file")
    suffix = path.suffix.lower()
    if suffix == ".json":
        return _read_json(path)
    if suffix == ".csv":
        return _read_csv(path)
    raise ValueError(f"{path}: unknown pair-file type {suffix or '(none)'!r}; expected .json or .csv")
