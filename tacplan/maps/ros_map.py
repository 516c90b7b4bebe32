"""Import and export of the ROS map_server format (YAML + PGM), so maps move to Nav2.

YAML keys: ``image``, ``resolution``, ``origin`` [x, y, yaw], ``negate``,
``occupied_thresh``, ``free_thresh``, optional ``mode`` (``trinary``, the default, or
``scale``/``raw``). A pixel's occupancy is ``p = (255 − v)/255`` (``v/255`` when negated);
``p > occupied_thresh`` is occupied, ``p < free_thresh`` free, anything else unknown. Image
row 0 is the top of the map (largest y). Export writes 0 (occupied), 254 (free) and 205
(unknown) with ``free_thresh: 0.196`` so grey-205 stays unknown.

The memory field does not travel: imported maps have zero memory; the memory can be
exported separately as a second PGM (``<name>_memory.pgm``, 0..255 scaled to its max).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import yaml

from tacplan.atomic import write_bytes, write_text
from tacplan.errors import MapFormatError
from tacplan.maps.contact_map import ContactMap
from tacplan.maps.grid import GridGeometry
from tacplan.maps.occupancy import FREE, OCCUPIED

PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205
_L_SURE = 4.0  # log-odds given to imported occupied (+) and free (−) cells


def read_pgm(path: Path) -> np.ndarray:
    """Read a binary (P5) or ASCII (P2) PGM into a uint16 array (rows top to bottom)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MapFormatError(f"{path}: no such image file") from None
    except OSError as exc:
        raise MapFormatError(f"{path}: cannot read: {exc.strerror}") from None
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise MapFormatError(f"{path}: not a PGM image (magic {magic!r}, expected P5 or P2)")
    # Header: magic, width, height, maxval, separated by whitespace and comments.
    tokens: list[bytes] = []
    pos = 2
    pat = re.compile(rb"\s+|#[^\n]*\n?")
    while len(tokens) < 3:
        m = pat.match(data, pos)
        if m:
            pos = m.end()
            continue
        m = re.compile(rb"\S+").match(data, pos)
        if not m:
            raise MapFormatError(f"{path}: truncated PGM header")
        tokens.append(m.group())
        pos = m.end()
    try:
        width, height, maxval = (int(t) for t in tokens)
    except ValueError:
        raise MapFormatError(f"{path}: PGM header {tokens!r} is not three integers") from None
    if width < 1 or height < 1 or not 0 < maxval < 65536:
        raise MapFormatError(f"{path}: PGM size {width} x {height}, maxval {maxval} invalid")
    if magic == b"P5":
        pos += 1  # exactly one whitespace byte before the raster
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        need = width * height * dtype.itemsize
        raster = data[pos:pos + need]
        if len(raster) != need:
            raise MapFormatError(f"{path}: PGM raster has {len(raster)} bytes, header "
                                 f"{width} x {height} needs {need}")
        img = np.frombuffer(raster, dtype=dtype).reshape(height, width)
    else:
        try:
            vals = np.array(data[pos:].split(), dtype=np.int64)
        except ValueError:
            raise MapFormatError(f"{path}: ASCII PGM raster holds non-integers") from None
        if vals.size != width * height:
            raise MapFormatError(f"{path}: PGM raster has {vals.size} values, header "
                                 f"{width} x {height} needs {width * height}")
        img = vals.reshape(height, width)
    if img.max(initial=0) > maxval:
        raise MapFormatError(f"{path}: PGM values exceed maxval {maxval}")
    return (img.astype(np.float64) * (255.0 / maxval)).round().astype(np.uint16)


def write_pgm(path: Path, img: np.ndarray) -> None:
    """Write an 8-bit binary PGM (rows top to bottom) atomically."""
    img = np.asarray(img, dtype=np.uint8)
    h, w = img.shape
    write_bytes(path, f"P5\n# tacplan\n{w} {h}\n255\n".encode() + img.tobytes())


def _num(doc: dict, key: str, path: Path) -> float:
    if key not in doc:
        raise MapFormatError(f"{path}: missing key '{key}'")
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise MapFormatError(f"{path}: key '{key}' = {v!r} must be a finite number")
    return float(v)


def load_ros_map(path: str | Path) -> ContactMap:
    """Read a map_server YAML and its image into a ContactMap (memory zero)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise MapFormatError(f"{path}: no such file") from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise MapFormatError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise MapFormatError(f"{path}: expected a YAML mapping with keys image, resolution, "
                             "origin, negate, occupied_thresh, free_thresh")
    if "image" not in doc or not isinstance(doc["image"], str):
        raise MapFormatError(f"{path}: missing key 'image' (the PGM file name)")
    res = _num(doc, "resolution", path)
    if res <= 0:
        raise MapFormatError(f"{path}: key 'resolution' = {res} must be > 0")
    origin = doc.get("origin")
    if (not isinstance(origin, list) or len(origin) != 3 or
            not all(isinstance(v, int | float) and math.isfinite(v) for v in origin)):
        raise MapFormatError(f"{path}: key 'origin' = {origin!r} must be [x, y, yaw]")
    if abs(origin[2]) > 1e-9:
        raise MapFormatError(f"{path}: key 'origin' yaw = {origin[2]} is not supported "
                             "(only axis-aligned maps, yaw 0)")
    occ_t = _num(doc, "occupied_thresh", path)
    free_t = _num(doc, "free_thresh", path)
    if not 0 <= free_t < occ_t <= 1:
        raise MapFormatError(f"{path}: need 0 <= free_thresh ({free_t}) < occupied_thresh "
                             f"({occ_t}) <= 1")
    negate = doc.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise MapFormatError(f"{path}: key 'negate' = {negate!r} must be 0 or 1")
    mode = doc.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise MapFormatError(f"{path}: key 'mode' = {mode!r} must be trinary, scale or raw")
    img_path = (path.parent / doc["image"]).resolve()
    if img_path.suffix.lower() != ".pgm":
        raise MapFormatError(f"{path}: image {doc['image']!r}: only PGM images are supported")
    img = read_pgm(img_path)
    height, width = img.shape
    v = img.astype(np.float64)
    p = v / 255.0 if negate else (255.0 - v) / 255.0
    p = np.flipud(p)  # row 0 of the image is the top of the map
    logodds = np.zeros(p.shape)
    if mode == "trinary":
        logodds[p > occ_t] = _L_SURE
        logodds[p < free_t] = -_L_SURE
    else:  # scale / raw: keep the grey level as a probability in between
        pc = np.clip(p, 1e-3, 1 - 1e-3)
        logodds = np.log(pc / (1 - pc))
        logodds[p > occ_t] = _L_SURE
        logodds[p < free_t] = -_L_SURE
    geom = GridGeometry(res, float(origin[0]), float(origin[1]), width, height)
    return ContactMap(geometry=geom, logodds=logodds, memory=np.zeros(p.shape), time_s=0.0,
                      contacts=np.zeros((0, 4)), half_life_s=10.0, alpha=1.0,
                      metadata={"source": str(path), "imported_from": "ros_map_server"})


def save_ros_map(cmap: ContactMap, path: str | Path, with_memory: bool = True) -> None:
    """Write ``path`` (.yaml) and ``<stem>.pgm`` beside it (and ``<stem>_memory.pgm``)."""
    path = Path(path)
    st = cmap.state()
    img = np.full(st.shape, PGM_UNKNOWN, dtype=np.uint8)
    img[st == OCCUPIED] = PGM_OCCUPIED
    img[st == FREE] = PGM_FREE
    pgm = path.with_suffix(".pgm")
    write_pgm(pgm, np.flipud(img))
    if with_memory:
        m = cmap.memory
        top = float(m.max()) if m.size else 0.0
        mem_img = np.zeros(m.shape, dtype=np.uint8) if top <= 0 else \
            np.round(255.0 * m / top).astype(np.uint8)
        write_pgm(path.with_name(path.stem + "_memory.pgm"), np.flipud(mem_img))
    g = cmap.geometry
    doc = {"image": pgm.name, "resolution": g.resolution_m,
           "origin": [g.origin_x_m, g.origin_y_m, 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary"}
    write_text(path, yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
