"""Course files: shipped courses, the figure-8 generator, validation errors, rasterisation."""

import math

import numpy as np
import pytest

from tacplan.errors import InputError
from tacplan.maps.grid import GridGeometry
from tacplan.sim.course import figure8_course, list_courses, load_course, loads_course
from tacplan.sim.terrain import TerrainKind

BODY_HALF_WIDTH_M = 0.28 / 2


def _dense_centre_line(course, per_seg=20):
    pts = course.route.centre_line
    if course.route.closed:
        pts = np.vstack([pts, pts[:1]])
    return np.concatenate([np.linspace(pts[i], pts[i + 1], per_seg, endpoint=False)
                           for i in range(len(pts) - 1)])


def test_shipped_courses_load():
    names = list_courses()
    assert {"figure8", "figure8-ramps", "dogleg", "cluttered-room"} <= set(names)
    for n in names:
        c = load_course(n)
        assert c.name == n
        assert c.route.length_m > 5.0
        assert c.time_limit_s > 0


def test_shipped_figure8_is_the_generator_output():
    assert load_course("figure8").to_toml() == figure8_course().to_toml()
    assert load_course("figure8-ramps").to_toml() == \
        figure8_course(ramps=True, three_brick=True).to_toml()


@pytest.mark.parametrize("name", ["figure8", "dogleg", "cluttered-room"])
def test_centre_line_keeps_clearance(name):
    c = load_course(name)
    d = c.scene.distances(_dense_centre_line(c))
    assert d.min() >= BODY_HALF_WIDTH_M + 0.05


def test_figure8_ramps_clearance_and_terrain():
    c = load_course("figure8-ramps")
    assert c.scene.distances(_dense_centre_line(c)).min() >= BODY_HALF_WIDTH_M + 0.05
    kinds = {t.kind for t in c.terrain}
    assert kinds == {TerrainKind.RAMP, TerrainKind.CROSSING_RAMPS}
    assert all(abs(abs(np.ptp(t.points[:, 0])) - 1.2) < 1e-9 for t in c.terrain)
    assert sum(ob.name.startswith("three-brick") for ob in c.obstacles) == 3
    assert c.terrain_map.at(2.0, 1.0).kind is TerrainKind.CROSSING_RAMPS
    assert c.terrain_map.at(0.5, 0.5).kind is TerrainKind.RAMP


def test_figure8_dimensions_and_parameters():
    c = figure8_course()
    assert c.bounds == (0.0, 0.0, 4.8, 2.4)
    pylons = [ob for ob in c.obstacles if ob.name.startswith("pylon")]
    assert np.allclose([p.centre for p in pylons], [(1.2, 1.2), (3.6, 1.2)])
    assert [lp.turn for lp in c.route.loops] == [1, -1]
    wide = figure8_course(lane_m=2.4, pylon_spacing_m=4.8, pylon_size_m=0.6)
    assert np.allclose(wide.bounds, (0.0, 0.0, 9.6, 4.8))
    thin = figure8_course(pylon_size_m=0.6, pylon_thickness_m=0.05)
    assert thin.obstacles[0].size_m == (0.6, 0.05)
    with pytest.raises(InputError):
        figure8_course(pylon_size_m=2.0)


def test_figure8_centre_line_is_smooth():
    c = figure8_course()
    d = np.diff(np.vstack([c.route.centre_line, c.route.centre_line[:1]]), axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs((np.diff(np.concatenate([h, h[:1]])) + math.pi) % (2 * math.pi) - math.pi)
    assert turn.max() < math.radians(12)


def test_user_file_loads_by_path(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(figure8_course(lane_m=1.0, pylon_spacing_m=2.0).to_toml())
    c = load_course(p)
    assert c.source == str(p)
    assert c.lane_m == 1.0
    assert load_course(str(p)).name == c.name


def test_unknown_name_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such shipped course"):
        load_course("nope")
    with pytest.raises(InputError, match="no such course file"):
        load_course(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_course(bad)


BASE = figure8_course().to_toml()


def _edit(old: str, new: str, count: int = 1) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, count)


@pytest.mark.parametrize("text, message", [
    (_edit('name = "figure8"\n', ""), "f.toml: name: missing key"),
    (_edit("lane_m = 1.2", 'lane_m = "wide"'), "f.toml: lane_m: must be a number, got 'wide'"),
    (_edit("lane_m = 1.2", "lane_m = nan"), "f.toml: lane_m: must be finite, got nan"),
    (_edit("lane_m = 1.2", "lane_m = -1"), "f.toml: lane_m: must be > 0"),
    (_edit("time_limit_s = 180.0", "time_limit_s = 180.0\ncolour = 1"),
     "f.toml: colour: unknown key"),
    (_edit("x_m = ", "z_m = "), "f.toml: [start].x_m: missing key"),
    (_edit("end = [4.8, 2.4]\n\n[[walls]]\nname = \"north\"\nstart = [4.8, 2.4]",
           "end = [4.8, 2.4]\n\n[[walls]]\nname = \"north\"\nstart = [4.8]"),
     "f.toml: [walls][2].start: must be 2 numbers, got [4.8]"),
    (_edit("start = [0.0, 0.0]", "start = [0.0, 0.0]\nheight_m = 2"),
     "f.toml: [walls][0].height_m: unknown key"),
    (_edit('kind = "box"', 'kind = "blob"'), "f.toml: [obstacles][0].kind: must be one of"),
    (_edit("size_m = [0.3, 0.3]", "size_m = [0.3, 0.0]"),
     "f.toml: [obstacles][0].size_m: both sizes must be > 0"),
    (_edit('kind = "box"\nname = "pylon-west"\ncentre = [1.2, 1.2]\nsize_m = [0.3, 0.3]\n'
           'yaw_deg = 0.0',
           'kind = "polygon"\nname = "pylon-west"\npoints = [[1.0, 1.0], [1.1, 1.0]]'),
     "f.toml: [obstacles][0].points: needs at least 3 points, got 2"),
    (_edit('kind = "box"\nname = "pylon-west"\ncentre = [1.2, 1.2]\nsize_m = [0.3, 0.3]\n'
           'yaw_deg = 0.0',
           'kind = "circle"\nname = "pylon-west"\ncentre = [1.2, 1.2]\nradius_m = 0'),
     "f.toml: [obstacles][0].radius_m: must be > 0"),
    (_edit("x_m = 0.864159\ny_m = 0.57892", "x_m = 1.2\ny_m = 1.2"),
     "f.toml: [start]: the start position (1.2, 1.2) is inside [obstacles][0]"),
    (_edit("x_m = 0.864159", "x_m = 9.0"), "outside the course boundary"),
    (_edit("closed = true", "closed = 1"), "f.toml: [route].closed: must be true or false"),
    (_edit("closed = true", "closed = false"), "f.toml: [route].finish_line: missing key"),
    (_edit("start_line = [[1.2, 0.0], [1.2, 1.05]]", "start_line = [[1.2, 0.0], [1.2, 0.0]]"),
     "f.toml: [route].start_line: the two points coincide"),
    (_edit('turn = "ccw"', 'turn = "left"'), "f.toml: [route.loops][0].turn: must be one of"),
    (_edit("[route]", "[[terrain]]\nkind = \"stepfield\"\npoints = [[0, 0], [1, 0], [1, 1]]\n"
                      "slip = 1.5\n\n[route]"),
     "f.toml: [terrain][0].slip: must be in [0, 1)"),
    (_edit("[route]", "[[terrain]]\nkind = \"stepfield\"\n"
                      "points = [[0, 0], [1, 1], [1, 0], [0, 1]]\n\n[route]"),
     "f.toml: [terrain][0].points: polygon edges cross"),
    (_edit("[route]", "[egress]\npoints = [[0, 0], [1, \"a\"], [1, 1]]\n\n[route]"),
     "f.toml: [egress].points[1]: must be 2 numbers"),
])
def test_malformed_files_name_key_and_value(text, message):
    with pytest.raises(InputError) as exc:
        loads_course(text, "f.toml")
    assert message in str(exc.value)


def test_rasterise_marks_walls_and_solids():
    c = figure8_course()
    geom = c.grid_geometry(0.05, margin_m=0.1)
    occ = c.rasterise(geom)
    assert occ.shape == geom.shape and occ.dtype == bool

    def at(x, y):
        ix, iy = geom.world_to_cell(x, y)
        return bool(occ[int(iy), int(ix)])

    assert at(1.2, 1.2) and at(1.3, 1.1)  # inside the west pylon
    assert at(2.0, 0.0) and at(4.8, 1.0)  # on walls
    assert not at(0.6, 0.6) and not at(2.4, 1.2)  # in the lanes
    # The centre line runs through free cells only.
    pts = _dense_centre_line(c, 5)
    ix, iy = geom.world_to_cell(pts[:, 0], pts[:, 1])
    assert not occ[iy, ix].any()
    # Area check: interior pylon cells ≈ (0.3 / 0.05)² each, plus their edges.
    g2 = GridGeometry.from_bounds(1.0, 1.0, 1.4, 1.4, 0.05)
    assert 36 <= int(c.rasterise(g2).sum()) <= 64


def test_rasterise_circles_and_polygons():
    c = load_course("cluttered-room")
    geom = c.grid_geometry(0.025)
    occ = c.rasterise(geom)
    ix, iy = geom.world_to_cell(np.array([0.35, 0.05, 2.4]), np.array([0.35, 3.55, 1.8]))
    assert occ[iy, ix].all()
