"""The native contact-map format and the ROS map_server import/export."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from tacplan.errors import MapFormatError
from tacplan.maps.contact_map import ContactMap, load_any, load_map, save_any, save_map
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import FREE, OCCUPIED, UNKNOWN
from tacplan.maps.ros_map import load_ros_map, read_pgm, save_ros_map


def random_map(rng: np.random.Generator, nx=37, ny=23) -> ContactMap:
    geom = GridGeometry(0.05, -1.25, 0.5, nx, ny)
    lo = rng.choice([-4.0, -0.2, 0.0, 0.3, 2.2, 4.0], size=(ny, nx))
    mem = np.where(rng.random((ny, nx)) < 0.2, rng.random((ny, nx)) * 5, 0.0)
    contacts = np.column_stack([np.sort(rng.random(9) * 10), rng.random(9), rng.random(9),
                                rng.random(9) * 20])
    return ContactMap(geom, lo, mem, 9.5, contacts, half_life_s=7.0, alpha=1.5,
                      metadata={"robot": "eleven", "course": "figure8"})


def test_native_round_trip_identical(tmp_path):
    cmap = random_map(np.random.default_rng(1))
    p = tmp_path / "m.npz"
    save_map(cmap, p)
    back = load_map(p)
    assert back.geometry == cmap.geometry
    np.testing.assert_array_equal(back.logodds, cmap.logodds)
    np.testing.assert_array_equal(back.memory, cmap.memory)
    np.testing.assert_array_equal(back.contacts, cmap.contacts)
    assert back.time_s == cmap.time_s and back.half_life_s == 7.0 and back.alpha == 1.5
    assert back.metadata == cmap.metadata
    assert [f for f in os.listdir(tmp_path) if f != "m.npz"] == []  # no temp files left


def test_ros_round_trip_keeps_states(tmp_path):
    cmap = random_map(np.random.default_rng(2))
    p = tmp_path / "m.yaml"
    save_ros_map(cmap, p)
    back = load_ros_map(p)
    assert back.geometry.shape == cmap.geometry.shape
    assert back.geometry.resolution_m == cmap.geometry.resolution_m
    assert (back.geometry.origin_x_m, back.geometry.origin_y_m) == (-1.25, 0.5)
    np.testing.assert_array_equal(back.state(), cmap.state())
    # and back to native again
    save_any(back, tmp_path / "again.npz")
    np.testing.assert_array_equal(load_any(tmp_path / "again.npz").state(), cmap.state())


def test_ros_image_orientation(tmp_path):
    """Image row 0 is the top of the map (largest y)."""
    geom = GridGeometry(0.1, 0.0, 0.0, 3, 2)
    lo = np.full((2, 3), -4.0)
    lo[0, 0] = 4.0  # bottom-left cell occupied
    save_ros_map(ContactMap(geom, lo, np.zeros((2, 3)), 0.0, np.zeros((0, 4)), 10.0, 1.0),
                 tmp_path / "o.yaml")
    img = read_pgm(tmp_path / "o.pgm")
    assert img[1, 0] == 0 and img[0, 0] == 254
    st = load_ros_map(tmp_path / "o.yaml").state()
    assert st[0, 0] == OCCUPIED and st[1, 0] == FREE


def test_ros_hand_written_map(tmp_path):
    """A map as Nav2 writes it: grey 205 unknown, negate 0, free_thresh 0.196."""
    (tmp_path / "n.pgm").write_bytes(b"P5\n# CREATOR: map_saver\n2 2\n255\n" +
                                     bytes([0, 254, 205, 254]))
    (tmp_path / "n.yaml").write_text("image: n.pgm\nresolution: 0.05\norigin: [1.0, 2.0, 0.0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    cm = load_ros_map(tmp_path / "n.yaml")
    # image rows top→bottom: [occ, free] / [unknown, free]; map rows bottom→top
    np.testing.assert_array_equal(cm.state(), [[UNKNOWN, FREE], [OCCUPIED, FREE]])
    assert cm.geometry.origin_x_m == 1.0 and cm.geometry.origin_y_m == 2.0


def corrupt(tmp_path, **arrays):
    cmap = random_map(np.random.default_rng(3))
    good = tmp_path / "good.npz"
    save_map(cmap, good)
    with np.load(good) as z:
        data = {k: z[k] for k in z.files}
    original = json.loads(data["header"].tobytes().decode())
    data.update(arrays)
    p = tmp_path / "bad.npz"
    np.savez(p, **data)
    return p, original


def header_bytes(h: dict) -> np.ndarray:
    return np.frombuffer(json.dumps(h).encode(), dtype=np.uint8)


@pytest.mark.parametrize("mutate, needle", [
    (lambda h: h.update(version=99), "format version 99 is not supported"),
    (lambda h: h.update(format="other"), "'format' = 'other'"),
    (lambda h: h.pop("resolution_m"), "'resolution_m' is missing"),
    (lambda h: h.update(resolution_m=-1), "'resolution_m' = -1.0 must be finite and > 0"),
    (lambda h: h.update(shape=[5, 5]), "array 'logodds' has shape"),
    (lambda h: h.update(origin=[0]), "'origin' = [0] must be 2 numbers"),
    (lambda h: h.update(half_life_s=0), "'half_life_s' = 0.0"),
])
def test_bad_headers_name_the_field(tmp_path, mutate, needle):
    p, h = corrupt(tmp_path)
    mutate(h)
    p, _ = corrupt(tmp_path, header=header_bytes(h))
    with pytest.raises(MapFormatError) as exc:
        load_map(p)
    assert str(p) in str(exc.value) and needle in str(exc.value)


def test_bad_arrays(tmp_path):
    p, _ = corrupt(tmp_path, memory=np.full((23, 37), np.nan))
    with pytest.raises(MapFormatError, match="'memory' holds NaN"):
        load_map(p)
    p, _ = corrupt(tmp_path, memory=-np.ones((23, 37)))
    with pytest.raises(MapFormatError, match="negative"):
        load_map(p)
    p, _ = corrupt(tmp_path, contacts=np.zeros((3, 2)))
    with pytest.raises(MapFormatError, match="'contacts' has shape"):
        load_map(p)
    p, _ = corrupt(tmp_path, header=np.frombuffer(b"{not json", dtype=np.uint8))
    with pytest.raises(MapFormatError, match="not valid JSON"):
        load_map(p)


def test_object_arrays_are_refused(tmp_path):
    """allow_pickle=False: an object array in the file is an error, not code execution."""
    p, _ = corrupt(tmp_path, logodds=np.array([object()], dtype=object))
    with pytest.raises(MapFormatError):
        load_map(p)


def test_truncated_and_garbage_files(tmp_path):
    cmap = random_map(np.random.default_rng(4))
    good = tmp_path / "g.npz"
    save_map(cmap, good)
    data = good.read_bytes()
    for n in (0, 10, len(data) // 2, len(data) - 5):
        p = tmp_path / f"t{n}.npz"
        p.write_bytes(data[:n])
        with pytest.raises(MapFormatError, match=str(p.name)):
            load_map(p)
    with pytest.raises(MapFormatError, match="no such file"):
        load_map(tmp_path / "missing.npz")


def test_failed_write_leaves_previous_file(tmp_path, monkeypatch):
    cmap = random_map(np.random.default_rng(5))
    p = tmp_path / "m.npz"
    save_map(cmap, p)
    before = p.read_bytes()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(RuntimeError):
        save_map(cmap, p)
    assert p.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["m.npz"]


@pytest.mark.parametrize("yaml_text, needle", [
    ("resolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
     "missing key 'image'"),
    ("image: a.pgm\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
     "missing key 'resolution'"),
    ("image: a.pgm\nresolution: 0.05\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
     "key 'origin' = None"),
    ("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nfree_thresh: 0.2\n",
     "missing key 'occupied_thresh'"),
    ("image: a.pgm\nresolution: -1\norigin: [0, 0, 0]\noccupied_thresh: 0.6\nfree_thresh: 0.2\n",
     "'resolution' = -1.0 must be > 0"),
    ("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.1\nfree_thresh: 0.2\n",
     "free_thresh (0.2) < occupied_thresh (0.1)"),
    ("- just\n- a list\n", "expected a YAML mapping"),
    ("image: [unclosed\n", "not valid YAML"),
])
def test_bad_yaml(tmp_path, yaml_text, needle):
    (tmp_path / "a.pgm").write_bytes(b"P5 2 2 255\n" + bytes(4))
    p = tmp_path / "m.yaml"
    p.write_text(yaml_text)
    with pytest.raises(MapFormatError) as exc:
        load_ros_map(p)
    assert str(p) in str(exc.value) and needle in str(exc.value)


@pytest.mark.parametrize("pgm, needle", [
    (b"P5\n4 4\n255\n" + bytes(10), "has 10 bytes, header 4 x 4 needs 16"),
    (b"P6\n2 2\n255\n" + bytes(12), "not a PGM image"),
    (b"P5\n2", "truncated PGM header"),
    (b"P5\nx 2 255\n" + bytes(4), "not three integers"),
    (b"P2\n2 2\n255\n1 2 3\n", "has 3 values, header 2 x 2 needs 4"),
])
def test_bad_pgm(tmp_path, pgm, needle):
    (tmp_path / "a.pgm").write_bytes(pgm)
    p = tmp_path / "m.yaml"
    p.write_text("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                 "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    with pytest.raises(MapFormatError) as exc:
        load_ros_map(p)
    assert "a.pgm" in str(exc.value) and needle in str(exc.value)


def test_sixteen_bit_and_ascii_pgm(tmp_path):
    (tmp_path / "a.pgm").write_bytes(b"P5\n2 1\n65535\n" + bytes([0, 0, 255, 255]))
    assert read_pgm(tmp_path / "a.pgm").tolist() == [[0, 255]]
    (tmp_path / "b.pgm").write_bytes(b"P2\n# c\n2 1\n15\n0 15\n")
    assert read_pgm(tmp_path / "b.pgm").tolist() == [[0, 255]]


def test_query_and_info():
    cmap = random_map(np.random.default_rng(6))
    g = cmap.geometry
    x, y = g.cell_centre(3, 4)
    q = cmap.query(float(x), float(y))
    assert q["cell"] == [3, 4]
    assert q["memory"] == cmap.memory[4, 3]
    assert q["state"] == {0: "free", 1: "occupied", -1: "unknown"}[int(cmap.state()[4, 3])]
    info = cmap.info()
    assert info["contacts"] == 9 and sum(info["cells"].values()) == g.size
