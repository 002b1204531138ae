"""Objects from files: the mesh reader, [[objects.models]] refused with one line each (exit 2 from
`graspdemo run`), measured models in the cell, the V-HACD cache, seeded feeding of model classes,
and two worlds carrying different models in one process."""

import struct
from pathlib import Path

import numpy as np
import pytest
from refusals import assert_one_refusal_line

from app.sim import CameraConfig, CellConfig, SpawnSchedule, World
from app.sim.mesh_file import read_mesh
from app.sim.object_models import collision_file, measure_model, model_cache_dir
from app.sim.objects import plan_spawns
from pipelines.scenario import from_dict, load_scenario

SMALL_CAMERA = CameraConfig(width_px=160, height_px=120, renderer="tiny")


def box_obj(size=(0.05, 0.04, 0.03), mtl: str | None = None) -> str:
    """A closed box centred on the origin as OBJ text (quads, outward winding)."""
    hx, hy, hz = (s / 2 for s in size)
    corners = [(x, y, z) for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]
    quads = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    head = f"mtllib {mtl}\nusemtl paint\n" if mtl else ""
    return head + "".join(f"v {x} {y} {z}\n" for x, y, z in corners) + "".join(f"f {a} {b} {c} {d}\n"
                                                                              for a, b, c, d in quads)


def bracket_obj() -> str:
    """An L-shaped bracket (concave), 80 x 40 x 60 mm."""
    return Path(__file__).parents[1].joinpath("assets/meshes/bracket.obj").read_text().replace("mtllib", "# mtllib")


def write_stl(path: Path, obj_text: str, binary: bool = True) -> Path:
    mesh = read_mesh_text(obj_text, path.parent / "_tmp.obj")
    triangles = mesh.vertices[mesh.faces]
    if binary:
        data = b"\0" * 80 + struct.pack("<I", len(triangles))
        for t in triangles.astype("<f4"):
            data += b"\0" * 12 + t.tobytes() + b"\0\0"
        path.write_bytes(data)
    else:
        lines = ["solid part"]
        for t in triangles:
            lines += ["facet normal 0 0 0", "outer loop", *(f"vertex {x} {y} {z}" for x, y, z in t), "endloop",
                      "endfacet"]
        path.write_text("\n".join([*lines, "endsolid part"]) + "\n")
    return path


def read_mesh_text(text: str, path: Path):
    path.write_text(text)
    try:
        return read_mesh(path)
    finally:
        path.unlink()


# -- the mesh reader ---------------------------------------------------------------------------
def test_a_box_reads_with_its_volume_centroid_and_hull(tmp_path):
    mesh = read_mesh_text(box_obj((0.05, 0.04, 0.03)), tmp_path / "box.obj")
    assert mesh.faces.shape == (12, 3) and mesh.is_closed()
    assert mesh.signed_volume() == pytest.approx(0.05 * 0.04 * 0.03, rel=1e-9)
    assert mesh.hull_volume() == pytest.approx(mesh.signed_volume(), rel=1e-9)
    assert np.allclose(mesh.centroid(), 0.0, atol=1e-12) and np.allclose(mesh.extent, [0.05, 0.04, 0.03])


def test_binary_and_ascii_stl_read_as_the_obj(tmp_path):
    obj = read_mesh_text(box_obj(), tmp_path / "box.obj")
    for binary in (True, False):
        stl = read_mesh(write_stl(tmp_path / f"box_{binary}.stl", box_obj(), binary))
        assert len(stl.faces) == 12 and stl.is_closed()
        assert stl.signed_volume() == pytest.approx(obj.signed_volume(), rel=1e-6)


def test_the_bracket_is_concave_and_its_centre_of_mass_is_off_its_box_centre(tmp_path):
    mesh = read_mesh_text(bracket_obj(), tmp_path / "bracket.obj")
    assert mesh.is_closed() and mesh.signed_volume() == pytest.approx(7.5e-5, rel=1e-6)
    assert mesh.signed_volume() < 0.7 * mesh.hull_volume()
    assert mesh.centroid()[0] == pytest.approx(-0.0117, abs=1e-6)  # towards the upright leg


# -- refusals: `graspdemo run --scenario FILE`, exit 2, one line ------------------------------------
MESHES = {
    "cube.obj": box_obj(),
    "big.obj": box_obj((0.2, 0.15, 0.05)),
    "empty.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\n",
    "broken.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n",
    "flat.obj": "v 0 0 0\nv 0.05 0 0\nv 0.05 0.05 0\nv 0 0.05 0\nf 1 2 3 4\n",
    "part.ply": "ply\n",
    "empty.stl": b"\0" * 80 + struct.pack("<I", 0),
    "two_links.urdf": '<robot name="r"><link name="a"/><link name="b"/></robot>',
    "not_xml.urdf": "<robot name='r'><link",
}


def model_toml(model: str, classes='["box", "part"]', extra: str = "") -> str:
    return f"[objects]\nclasses = {classes}\n{extra}\n[[objects.models]]\n{model}\n"


SCENARIO_REFUSALS = [
    (model_toml('path = "missing.obj"\nclass = "part"'),
     "objects.models[0].path: got '{tmp}/missing.obj'; expected an existing OBJ, STL or URDF file"),
    (model_toml('path = "pybullet_data:no_such.urdf"\nclass = "part"'),
     "objects.models[0].path: got 'pybullet_data:no_such.urdf'; expected an existing OBJ, STL or URDF file "
     "(no file at"),
    (model_toml('path = "part.ply"\nclass = "part"'), "objects.models[0].path: got '{tmp}/part.ply'; expected an OBJ, "
     "STL or URDF file (a name ending in .obj, .stl, .urdf)"),
    (model_toml('path = "empty.obj"\nclass = "part"'), "objects.models[0].path: got '{tmp}/empty.obj'; expected a "
     "readable, non-empty OBJ mesh (an empty mesh (no triangles))"),
    (model_toml('path = "empty.stl"\nclass = "part"'), "expected a readable, non-empty STL mesh (an empty mesh"),
    (model_toml('path = "broken.obj"\nclass = "part"'), "expected a readable, non-empty OBJ mesh (malformed OBJ line "
     "4: 'f 1 2 x')"),
    (model_toml('path = "flat.obj"\nclass = "part"'), "objects.models[0].path: got '{tmp}/flat.obj'; expected a solid "
     "mesh (this one encloses no volume: 0.05 x 0.05 x 0 m at scale 1)"),
    (model_toml('path = "big.obj"\nclass = "part"'), "objects.models[0].scale: got 1.0; expected a scale at which "
     "big.obj fits the open jaws: its narrowest horizontal side is 0.15 m at scale 1, at most 0.11 m fits (the jaws "
     "open 0.12 m), so a scale up to 0.733"),
    (model_toml('path = "cube.obj"\nclass = "part"\nscale = [1.0, 3.0]'),
     "objects.models[0].scale: got [1.0, 3.0]; expected a scale at which cube.obj fits the open jaws: its narrowest "
     "horizontal side is 0.12 m at scale 3"),
    (model_toml('path = "cube.obj"\nclass = "part"\nscale = "big"'),
     "objects.models[0].scale: got 'big'; expected number or a list of 2 numbers"),
    (model_toml('path = "cube.obj"\nclass = "part"\nscale = -1.0'),
     "objects.models[0].scale: got -1.0; expected a number in [0.0001, 1000], or [low, high] within it"),
    (model_toml('path = "cube.obj"\nclass = "part"\nmass_kg = [0.5, 0.1]'),
     "objects.models[0].mass_kg: got [0.5, 0.1]; expected [low, high] with low <= high"),
    (model_toml('path = "cube.obj"\nclass = "part"\nmass_kg = 0.0'), "objects.models[0].mass_kg: got 0.0; expected "
     "a number in [0.001, 5]"),
    (model_toml('path = "cube.obj"\nclass = "part"\nfriction = 5'), "objects.models[0].friction: got 5.0; expected "
     "a number in [0.05, 2.0]"),
    (model_toml('path = "cube.obj"'), "objects.models[0].class: got ''; expected a class name"),
    (model_toml('class = "part"'), "objects.models[0].path: got ''; expected the object's file"),
    (model_toml('path = "cube.obj"\nclass = "part"\ncolour = "red"'), "objects.models[0].colour: unknown key; valid "
     "keys in [objects.models[0]]: path, class, scale, mass_kg, friction"),
    (model_toml('path = "two_links.urdf"\nclass = "part"'), "objects.models[0].path: got '{tmp}/two_links.urdf'; "
     "expected a URDF with one link, a rigid object (it has 2 <link> elements under <robot>)"),
    (model_toml('path = "not_xml.urdf"\nclass = "part"'), "objects.models[0].path: got '{tmp}/not_xml.urdf'; "
     "expected a URDF (XML) file"),
    (model_toml('path = "cube.obj"\nclass = "part"\n\n[[objects.models]]\npath = "big.obj"\nclass = "part"'),
     "objects.models[1].scale: got 1.0; expected a scale at which big.obj fits"),
    (model_toml('path = "cube.obj"\nclass = "part"', classes='["box", "bolt"]'),
     "objects.classes: got 'bolt'; expected one of box, cylinder, sphere, duck, mug, lego, part"),
    (model_toml('path = "cube.obj"\nclass = "part"') + '[bins]\nclasses = ["box", "part", "nut"]\n',
     "bins.classes: got 'nut'; expected one of box, cylinder, sphere, duck, mug, lego, part"),
    ('[objects]\nmodels = [1]\n', "objects.models[0]: got 1; expected a table with keys path, class, scale"),
]


@pytest.fixture
def files(tmp_path, monkeypatch):
    for name, content in MESHES.items():
        (tmp_path / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return {"tmp": str(tmp_path)}


@pytest.mark.parametrize("text, message", SCENARIO_REFUSALS)
def test_bad_models_are_refused_with_one_line(text, message, files, capsys):
    scenario = Path(files["tmp"], "models.toml")
    scenario.write_text(text)
    before = sorted(Path(files["tmp"]).rglob("*"))
    argv = ["--scenario", str(scenario), "--detector", "oracle", "--no-video", "--out", "{tmp}/out"]
    assert_one_refusal_line("run", argv, message, files, capsys)
    assert sorted(Path(files["tmp"]).rglob("*")) == before  # no output, no cache, nothing beside the meshes


# -- models in the scenario and the cell ----------------------------------------------------------
def test_paths_are_relative_to_the_scenario_file_and_stems_become_names(tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "part.obj").write_text(box_obj())
    (tmp_path / "b" / "part.obj").write_text(box_obj((0.03, 0.03, 0.03)))
    scenario = tmp_path / "scenarios" / "mine.toml"
    scenario.parent.mkdir()
    scenario.write_text('[objects]\nclasses = ["part", "other"]\n'
                        '[[objects.models]]\npath = "../a/part.obj"\nclass = "part"\n'
                        '[[objects.models]]\npath = "../b/part.obj"\nclass = "part"\nscale = [0.5, 2]\n'
                        '[[objects.models]]\npath = "pybullet_data:teddy_vhacd.urdf"\nclass = "other"\n'
                        'scale = [0.6, 0.8]\nmass_kg = [0.1, 0.2]\n')
    monkeypatch.chdir(tmp_path / "b")  # not the scenario's folder
    s = load_scenario(scenario)
    models = s.cell.models
    assert [m.name for m in models] == ["part", "part-2", "teddy_vhacd"]
    assert [m.class_name for m in models] == ["part", "part", "other"]
    assert models[0].path == str(tmp_path / "a" / "part.obj") and models[0].scale == (1.0, 1.0)
    assert models[1].scale == (0.5, 2.0) and models[1].mass_kg == (0.2, 0.2) and models[1].friction == 0.8
    assert models[2].kind == "urdf" and models[2].own_look
    assert s.cell.classes == ("part", "other")
    assert s.replace(objects={"count": 2}).cell.models == models  # a replaced copy measures the same files


def test_measure_tells_convex_from_concave_and_reads_the_mtl_colour(tmp_path):
    (tmp_path / "paint.mtl").write_text("newmtl paint\nKd 0.9 0.1 0.1\n")
    (tmp_path / "cube.obj").write_text(box_obj(mtl="paint.mtl"))
    (tmp_path / "bracket.obj").write_text(bracket_obj())
    cube = measure_model(str(tmp_path / "cube.obj"), "part", (1, 1), (0.1, 0.1), 0.8, "m")
    bracket = measure_model(str(tmp_path / "bracket.obj"), "part", (1, 1), (0.1, 0.1), 0.8, "m")
    assert not cube.concave and cube.own_look and cube.rgb == (0.9, 0.1, 0.1)
    assert bracket.concave and not bracket.own_look and bracket.rgb is None


def cell_with(models, classes=("box", "part")) -> CellConfig:
    return CellConfig(camera=SMALL_CAMERA, classes=classes, models=tuple(models), bins=None)


def model(tmp_path, name, text, **kwargs):
    path = tmp_path / f"{name}.obj"
    path.write_text(text)
    args = {"class_name": "part", "scale": (1.0, 1.0), "mass_kg": (0.1, 0.2), "friction": 0.8, "key": "m", **kwargs}
    return measure_model(str(path), **args)


def test_a_concave_mesh_is_decomposed_once_into_the_cache_never_beside_the_mesh(tmp_path, monkeypatch):
    meshes, cache = tmp_path / "meshes", tmp_path / "cache"
    meshes.mkdir()
    bracket = model(meshes, "bracket", bracket_obj())
    cube = model(meshes, "cube", box_obj())
    before = sorted(meshes.iterdir())
    cell = CellConfig(camera=SMALL_CAMERA, classes=("part",), models=(bracket, cube), bins=None,
                      model_cache_dir=str(cache))
    with World(cell, rng=np.random.default_rng(0)) as world:
        obj = world.spawn("part", world.conveyor.pick_point[:2], model="bracket")
        assert obj.model == "bracket" and obj.rgb is not None  # no .mtl: a drawn colour
        decomposition = collision_file(world.sim, bracket, cache)
        assert decomposition.parent == cache / "vhacd" and bracket.sha256 in decomposition.name
        assert collision_file(world.sim, cube, cache) == Path(cube.path)  # convex: its own hull
        world.spawn("part", world.conveyor.pick_point[:2] + [0.0, 0.2], model="cube")
        world.conveyor.speed_mps = 0.0
        world.step(240)
        lowest = world.sim.p.getAABB(obj.body, -1, physicsClientId=world.sim.id)[0][2]
        assert abs(lowest - world.conveyor.config.top_height_m) < 0.01  # resting on the belt
    assert sorted(meshes.iterdir()) == before
    assert [p.name for p in (cache / "vhacd").iterdir()] == [decomposition.name]

    def no_vhacd(*args, **kwargs):
        raise AssertionError("decomposed again")

    with World(cell, rng=np.random.default_rng(0)) as world:  # the cached decomposition is reused
        monkeypatch.setattr(world.sim.p, "vhacd", no_vhacd)
        world.spawn("part", world.conveyor.pick_point[:2], model="bracket")


def test_the_default_cache_is_the_user_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert model_cache_dir() == tmp_path / "graspdemo"


def test_model_classes_feed_seeded_events_that_carry_model_scale_and_mass(tmp_path):
    models = (model(tmp_path, "cube", box_obj(), scale=(0.8, 1.2)), model(tmp_path, "small", box_obj((0.02,) * 3)))
    schedule = SpawnSchedule(count=40, spacing_m=0.2, classes=("box", "part"))

    def events(seed):
        return plan_spawns(schedule, ("box", "part"), 0.2, 1 / 240, np.random.default_rng(seed), models=models)

    first = events(3)
    assert first == events(3)
    parts = [e for e in first if e.class_name == "part"]
    assert {e.model for e in parts} == {"cube", "small"}  # several models in one class: each drawn
    assert all(e.model is None for e in first if e.class_name == "box")
    for e in parts:
        m = next(m for m in models if m.name == e.model)
        assert len(e.size) == 1 and m.scale[0] <= e.size[0] <= m.scale[1] and m.mass_kg[0] <= e.mass_kg <= m.mass_kg[1]
    builtin = SpawnSchedule(count=10, spacing_m=0.2, classes=("box", "cylinder"))
    assert plan_spawns(builtin, (), 0.2, 1 / 240, np.random.default_rng(1), models=models) == \
        plan_spawns(builtin, (), 0.2, 1 / 240, np.random.default_rng(1))  # built-in streams unchanged


def test_two_worlds_carry_different_models_under_one_class_name(tmp_path):
    cube = model(tmp_path, "cube", box_obj())
    bracket = model(tmp_path, "bracket", bracket_obj())
    with World(cell_with([cube]), rng=np.random.default_rng(0)) as a, \
            World(cell_with([bracket]), rng=np.random.default_rng(0)) as b:
        b_obj = b.spawn("part", b.conveyor.pick_point[:2])
        a_obj = a.spawn("part", a.conveyor.pick_point[:2])
        assert (a_obj.model, b_obj.model) == ("cube", "bracket")
    with pytest.raises(ValueError, match=r"unknown name 'part'; valid names are \['box', .*'lego'\]"):
        World(CellConfig(camera=SMALL_CAMERA, classes=("box", "part"), bins=None))
    duck = model(tmp_path, "my_duck", box_obj(), class_name="duck")  # a built-in name: the model replaces it
    with World(cell_with([duck], classes=("duck",)), rng=np.random.default_rng(0)) as world:
        assert world.spawn("duck", world.conveyor.pick_point[:2]).model == "my_duck"


def test_a_scenario_with_models_builds_its_bins_and_spawns_them(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    (tmp_path / "cube.stl").write_bytes(write_stl(tmp_path / "cube.stl", box_obj()).read_bytes())
    s = from_dict({"objects": {"classes": ["box", "other"],
                               "models": [{"path": str(tmp_path / "cube.stl"), "class": "other", "scale": [0.9, 1.1]}]},
                   "bins": {"classes": ["box", "other"]}})
    with World(s.cell, rng=np.random.default_rng(0)) as world:
        assert set(world.bins) == {"box", "other"}
        obj = world.spawn("other", world.conveyor.pick_point[:2])
        assert obj.model == "cube" and 0.9 <= obj.size[0] <= 1.1 and obj.rgb is not None  # STL: a drawn colour
