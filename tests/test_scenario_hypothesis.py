"""The scenario reader is total: any table, and any bytes in a file, give a Scenario or one
ValueError naming what is wrong, never another exception."""

import dataclasses

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from pipelines.scenario import Scenario, from_dict, load_scenario

SECTIONS = {f.name: f.type for f in dataclasses.fields(Scenario)}
SECTION_KEYS = {name: [f.name for f in dataclasses.fields(getattr(Scenario(), name))]
                for name in SECTIONS if dataclasses.is_dataclass(getattr(Scenario(), name))}
TOP_KEYS = [name for name in SECTIONS if name not in SECTION_KEYS]

scalars = st.one_of(st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
                    st.text(max_size=12), st.sampled_from(["box", "cylinder", "oracle", "maskrcnn", "tracking",
                                                           "stop-and-go", "sim", "file", "irb4600"]))
values = st.one_of(scalars, st.lists(scalars, max_size=7), st.lists(st.floats(-5, 5), min_size=2, max_size=3),
                   st.dictionaries(st.text(max_size=5), scalars, max_size=2))


@st.composite
def tables(draw):
    data = {}
    for key in draw(st.lists(st.sampled_from(TOP_KEYS + ["bogus"]), max_size=4, unique=True)):
        data[key] = draw(values)
    for section in draw(st.lists(st.sampled_from(sorted(SECTION_KEYS)), max_size=4, unique=True)):
        keys = SECTION_KEYS[section] + ["bogus"]
        if draw(st.booleans()):
            data[section] = {k: draw(values) for k in draw(st.lists(st.sampled_from(keys), max_size=3, unique=True))}
        else:
            data[section] = draw(values)
    return data


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tables())
@example({"belt": {"speed_mps": 0.3}, "objects": {"count": 3}})  # accepted
@example({"bins": {"per_class": 2, "angles_deg": [70.0]}})  # too few angles
def test_scenario_tables_give_a_scenario_or_a_value_error(data):
    try:
        scenario = from_dict(data)
    except ValueError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert isinstance(scenario, Scenario) and scenario.cell is not None


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_scenario_files_of_any_bytes_give_a_scenario_or_a_value_error(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("s") / "x.toml"
    path.write_bytes(content)
    try:
        load_scenario(path)
    except ValueError as exc:
        assert str(exc)
