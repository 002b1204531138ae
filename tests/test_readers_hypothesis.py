"""Property tests of the file readers: any input gives a result or a clean ValueError, never
another exception (pair files, calibration files, URDFs)."""

import json
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, find, given, settings
from hypothesis import strategies as st

from app.calibration import read_calibration, read_pairs
from app.calibration.pairs_io import CSV_COLUMNS
from app.kinematics import chain_from_urdf
from app.paths import EXAMPLES

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FOLDER = Path(tempfile.mkdtemp(prefix="readers_hypothesis_"))

numbers = st.one_of(st.integers(-10**400, 10**400), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0, 1, -1, 0.5, 1e308, -1e-320]))
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=8))
json_values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=8), inner, max_size=5)), max_leaves=30)
vectors = st.one_of(st.lists(numbers, min_size=0, max_size=4), json_values)
pair_keys = st.sampled_from(["robot", "camera", "pixel", "label", "other"])
finite = st.floats(-5, 5)
good_pairs = st.fixed_dictionaries({"robot": st.lists(finite, min_size=3, max_size=3),
                                    "camera": st.lists(finite, min_size=3, max_size=3)})
pairs = st.one_of(st.lists(good_pairs, max_size=8),  # mostly readable
                  st.lists(st.one_of(good_pairs, st.dictionaries(pair_keys, vectors, max_size=4)), max_size=8))
pair_documents = st.one_of(json_values, st.builds(lambda p: {"pairs": p}, pairs),
                           st.builds(lambda p, extra: {"pairs": p, **extra}, pairs,
                                     st.dictionaries(st.text(max_size=5), json_values, max_size=2)))


def write(name: str, content) -> Path:
    path = FOLDER / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8", errors="surrogatepass")
    return path


def dumps(value) -> str:
    return json.dumps(value, allow_nan=True)


def result_or_value_error(read, path):
    try:
        return read(path)
    except ValueError as exc:
        assert str(exc) and "\n" not in str(exc)
        return None


@SETTINGS
@given(pair_documents)
def test_pair_json_reader_is_total(document):
    result = result_or_value_error(read_pairs, write("pairs.json", dumps(document)))
    if result is not None:  # whatever it accepts is finite and consistently shaped
        assert result.points_base.shape == (len(result), 3) and np.all(np.isfinite(result.points_base))
        for other, width in ((result.points_cam, 3), (result.pixels, 2)):
            assert other is None or (other.shape == (len(result), width) and np.all(np.isfinite(other)))


@SETTINGS
@given(st.binary(max_size=200), st.sampled_from(["pairs.json", "pairs.csv"]))
def test_pair_reader_takes_any_bytes(content, name):
    result_or_value_error(read_pairs, write(name, content))


cells = st.one_of(st.text(max_size=6), numbers.map(repr), st.sampled_from(["", " ", "nan", "1e999", '"1"']))
columns = [c for cols in CSV_COLUMNS.values() for c in cols] + ["label", "x"]


@SETTINGS
@given(st.lists(st.sampled_from(columns), min_size=0, max_size=9),
       st.lists(st.lists(cells, max_size=10), max_size=6), st.booleans(), st.sampled_from([",", ";", ",\"", "\t"]))
def test_pair_csv_reader_is_total(header, rows, bom, separator):
    text = "\n".join(separator.join(r) for r in [header, *rows])
    result = result_or_value_error(read_pairs, write("pairs.csv", ("\ufeff" if bom else "") + text))
    if result is not None:
        assert np.all(np.isfinite(result.points_base))


CALIBRATION = None


def calibration_document() -> dict:
    global CALIBRATION
    if CALIBRATION is None:
        from graspdemo.cli import main

        out = FOLDER / "good_calibration.json"
        assert main(["calibrate", "--points", str(EXAMPLES / "calib_points.json"), "--out", str(out)]) == 0
        CALIBRATION = json.loads(out.read_text())
    return json.loads(json.dumps(CALIBRATION))


KEYS = ["format", "version", "method", "created_utc", "T_cam_base", "T_base_cam", "residuals_mm", "inliers",
        "points", "options", "rms_mm", "source"]


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(KEYS), st.one_of(json_values, st.just("__delete__"))), max_size=3),
       st.one_of(st.none(), st.tuples(st.integers(0, 3), st.integers(0, 3), numbers)))
def test_calibration_reader_is_total(changes, matrix_entry):
    document = calibration_document()
    for key, value in changes:
        if value == "__delete__":
            document.pop(key, None)
        else:
            document[key] = value
    if matrix_entry is not None and isinstance(document.get("T_cam_base"), list):
        r, c, v = matrix_entry
        try:
            document["T_cam_base"][r][c] = v
        except (IndexError, TypeError):
            pass
    record = result_or_value_error(read_calibration, write("calibration.json", dumps(document)))
    if record is not None:
        assert np.all(np.isfinite(record.T_cam_base)) and np.all(np.isfinite(record.residuals_mm))
        assert record.points_base.shape == (len(record.points), 3)


@SETTINGS
@given(st.binary(max_size=300))
def test_calibration_reader_takes_any_bytes(content):
    result_or_value_error(read_calibration, write("calibration.json", content))


# URDFs: random trees, loops and garbage over a handful of link names.
LINK_NAMES = ["base", "a", "b", "tip"]
good_number = st.floats(-4, 4).map(repr)
bad_number = st.sampled_from(["nan", "inf", "-inf", "x", "", "1e400"])


def rare(draw) -> bool:
    """True about one time in ten (away from the bounds Hypothesis favours)."""
    return draw(st.integers(0, 20)) == 10


@st.composite
def attribute(draw, count: int):
    """Mostly ``count`` good numbers; sometimes a bad one or the wrong count."""
    values = [draw(good_number) for _ in range(count)]
    if rare(draw):
        values[draw(st.integers(0, count - 1))] = draw(bad_number)
    if rare(draw):
        values = values[: draw(st.integers(0, count))] + draw(st.lists(good_number, max_size=1))
    return " ".join(values)


@st.composite
def joint(draw, parent: str, child: str, name: str):
    if rare(draw):  # rewire it: loops, two parents, unknown links
        parent, child = (draw(st.sampled_from([*LINK_NAMES, "ghost"])) for _ in range(2))
    jtype = draw(st.sampled_from(["revolute", "continuous", "prismatic", "fixed"] * 3 + ["floating"]))
    parts = [f'<joint name="{name}" type="{jtype}">']
    for role, link in (("parent", parent), ("child", child)):
        if not rare(draw):
            parts.append(f'<{role} link="{link}"/>')
    if draw(st.booleans()):
        parts.append(f'<origin xyz="{draw(attribute(3))}" rpy="{draw(attribute(3))}"/>')
    if draw(st.booleans()):
        parts.append(f'<axis xyz="{draw(attribute(3))}"/>')
    if draw(st.booleans()):
        lower, upper, velocity = (draw(attribute(1)) for _ in range(3))
        parts.append(f'<limit lower="{lower}" upper="{upper}" velocity="{velocity}"/>')
    return "".join(parts) + "</joint>"


@st.composite
def urdfs(draw):
    names = [n for n in LINK_NAMES if not rare(draw)]  # now and then a link is missing
    links = "".join(f'<link name="{n}"/>' for n in names)
    joints = [draw(joint(p, c, f"j{k}")) for k, (p, c) in enumerate(zip(LINK_NAMES, LINK_NAMES[1:]))
              if not rare(draw)]
    tag = "model" if rare(draw) else "robot"
    text = f"<{tag} name='r'>{links}{''.join(joints)}</{tag}>"
    if rare(draw):  # cut it short: unparsable XML
        text = text[: draw(st.integers(0, len(text) - 1))]
    return text


chain_ends = st.sampled_from([("base", "tip")] * 4 + [("base", "b"), ("a", "tip"), ("tip", "base"), ("b", "b")])


@SETTINGS
@given(urdfs(), chain_ends)
def test_urdf_reader_is_total(text, ends):
    base, tip = ends
    chain = result_or_value_error(lambda p: chain_from_urdf(p, base, tip), write("robot.urdf", text))
    if chain is not None:  # a chain it accepts has a movable joint and finite kinematics everywhere
        assert chain.dof >= 1 and np.all(np.isfinite(chain.mid_limits))
        assert np.all(np.isfinite(chain.forward(chain.mid_limits)))
        assert all(lo <= hi for lo, hi in zip(chain.lower, chain.upper))


@SETTINGS
@given(st.binary(max_size=300))
def test_urdf_reader_takes_any_bytes(content):
    result_or_value_error(lambda p: chain_from_urdf(p, "base", "tip"), write("robot.urdf", content))


def accepted(read, name, content) -> bool:
    return result_or_value_error(read, write(name, content)) is not None


def test_the_strategies_reach_accepted_inputs_too():
    """Not vacuous: the generators also produce inputs the readers accept (and continuous joints)."""
    search = settings(max_examples=2000, database=None)
    find(st.tuples(urdfs(), chain_ends), lambda c: accepted(lambda p: chain_from_urdf(p, *c[1]), "robot.urdf", c[0])
         and "continuous" in c[0] and np.any(chain_from_urdf(FOLDER / "robot.urdf", *c[1]).unbounded),
         settings=search)
    find(pair_documents, lambda d: accepted(read_pairs, "pairs.json", dumps(d)), settings=search)
    find(st.lists(st.tuples(st.sampled_from(KEYS), json_values), max_size=1),
         lambda changes: changes and accepted(read_calibration, "calibration.json",
                                              dumps({**calibration_document(), **dict(changes)})),
         settings=search)
