"""ROS map_server YAML + PGM: the willow map, each mode's pixel semantics, round trips, errors."""

import os

import jax.numpy as jnp
import numpy as np
import pytest

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.grid import make_grid, world_to_cell
from spcoa_jax.world.ros_map import (
    load_ros_map,
    parse_map_yaml,
    read_pgm,
    read_ros_map,
    write_ros_map,
)


def write_map(folder, pixels, yaml_extra="", maxval=255, ascii_pgm=False, name="m"):
    """A map folder with ``name.pgm`` (pixels: image top row first) and ``name.yaml``."""
    h, w = pixels.shape
    if ascii_pgm:
        rows = "\n".join(" ".join(str(v) for v in row) for row in pixels)
        data = f"P2\n# a comment\n{w} {h}\n# another\n{maxval}\n{rows}\n".encode()
    else:
        dtype = ">u2" if maxval > 255 else np.uint8
        data = f"P5\n# c\n{w} {h}\n{maxval}\n".encode() + pixels.astype(dtype).tobytes()
    (folder / f"{name}.pgm").write_bytes(data)
    text = f"image: {name}.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\n" + yaml_extra
    (folder / f"{name}.yaml").write_text(text)
    return folder / f"{name}.yaml"


PIXELS = np.array([[0, 254, 205, 100],
                   [255, 30, 160, 240]])  # top row first


def test_willow(willow_yaml, tmp_path):
    grid = read_ros_map(willow_yaml)
    assert grid.shape == (608, 566)  # PGM header "566 608": width 566, height 608
    assert float(grid.resolution) == pytest.approx(0.1)
    np.testing.assert_array_equal(np.asarray(grid.origin), [0.0, 0.0, 0.0])
    occ, unknown = np.asarray(grid.occupancy), np.asarray(grid.unknown)
    occupied, free = (occ == 1) & ~unknown, (occ == 0) & ~unknown
    assert (occupied | free | unknown).all()
    # Measured: 0.16 % occupied, 31.7 % free, 68.1 % unknown. Willow's walls are grey (p in
    # 0.2..0.6), so under its own thresholds map_server also reads most of them as unknown.
    assert 0.001 < occupied.mean() < 0.003
    assert 0.30 < free.mean() < 0.34
    assert 0.66 < unknown.mean() < 0.70
    # Flip: the PGM's top row is the grid's last row.
    pixels, maxval = read_pgm(willow_yaml.parent / "willow-2010-02-18-0.10.pgm")
    assert maxval == 255
    np.testing.assert_array_equal(free[-1], (255 - pixels[0]) / 255 < 0.196)
    # Round trip through a write.
    out = write_ros_map(grid, tmp_path / "copy.yaml")
    again = read_ros_map(out)
    for a, b in zip(grid, again):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert sorted(os.listdir(tmp_path)) == ["copy.pgm", "copy.yaml"]  # no temp files left


def test_trinary_semantics_flip_and_origin(tmp_path):
    grid = read_ros_map(write_map(tmp_path, PIXELS))
    # p = (255 - v) / 255: 0 -> 1.0 occupied, 254 -> free, 205 -> 0.196 unknown, 100 -> 0.61
    # unknown, 255 free, 30 -> 0.88 occupied, 160 -> 0.37 unknown, 240 -> 0.06 free.
    occ = np.asarray(grid.occupancy)
    unk = np.asarray(grid.unknown)
    np.testing.assert_array_equal(unk, [[False, False, True, False], [False, False, True, True]])
    np.testing.assert_array_equal(occ, [[0, 1, 0.5, 0], [1, 0, 0.5, 0.5]])
    assert float(grid.resolution) == 0.5
    # The image's top-left pixel (black) is the cell at the top-left of the world box.
    rc = np.asarray(world_to_cell(grid, jnp.array([-1.0 + 0.25, 2.0 + 1.5 * 0.5])))
    assert tuple(rc) == (1, 0) and occ[1, 0] == 1.0


def test_negate_and_thresholds(tmp_path):
    grid = read_ros_map(write_map(tmp_path, PIXELS, "negate: 1\noccupied_thresh: 0.5\n"
                                  "free_thresh: 0.1\n"))
    # negate: p = v / 255. Bottom image row [0,254,205,100] -> p [0, .996, .80, .39]
    np.testing.assert_array_equal(np.asarray(grid.unknown)[1], [False, False, False, True])
    np.testing.assert_array_equal(np.asarray(grid.occupancy)[1], [0, 1, 1, 0.5])


def test_scale_mode(tmp_path):
    grid = read_ros_map(write_map(tmp_path, PIXELS, "mode: scale\n"))
    assert not np.asarray(grid.unknown).any()
    p = (255 - np.flipud(PIXELS)) / 255
    between = (p >= 0.196) & (p <= 0.65)
    expected = np.where(p > 0.65, 1.0, np.where(p < 0.196, 0.0,
                        np.trunc(1 + 98 * (p - 0.196) / (0.65 - 0.196)) / 100))
    assert between.sum() == 3
    np.testing.assert_allclose(np.asarray(grid.occupancy), expected, atol=1e-7)


def test_raw_mode_round_trip(tmp_path):
    pixels = np.array([[0, 37, 100, 255], [101, 50, 99, 1]])
    grid = read_ros_map(write_map(tmp_path, pixels, "mode: raw\n"))
    # Grid row 0 is the image's bottom row [101, 50, 99, 1]: > 100 is unknown.
    np.testing.assert_array_equal(np.asarray(grid.unknown), [[True, False, False, False],
                                                             [False, False, False, True]])
    np.testing.assert_allclose(np.asarray(grid.occupancy),
                               [[0.5, 0.5, 0.99, 0.01], [0.0, 0.37, 1.0, 0.5]], rtol=1e-6)
    again = read_ros_map(write_ros_map(grid, tmp_path / "out.yaml", mode="raw"))
    for a, b in zip(grid, again):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("negate", [False, True])
def test_trinary_round_trip_random_grid(tmp_path, negate):
    rng = np.random.default_rng(5)
    unknown = rng.random((17, 23)) < 0.3
    occ = np.where(unknown, 0.5, (rng.random((17, 23)) < 0.4).astype(np.float32))
    grid = make_grid(occ, 0.05, origin=(-3.25, 12.1, 0.3), unknown=unknown)
    path = write_ros_map(grid, tmp_path / "sub.yaml", image_name="img.pgm", negate=negate,
                         occupied_thresh=0.7, free_thresh=0.3)
    again = read_ros_map(path)
    for a, b in zip(grid, again):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert (tmp_path / "img.pgm").exists()


def test_ascii_and_16_bit_pgm_read_like_8_bit(tmp_path):
    ref = read_ros_map(write_map(tmp_path, PIXELS, name="ref"))
    ascii_map = read_ros_map(write_map(tmp_path, PIXELS, ascii_pgm=True, name="asc"))
    wide = read_ros_map(write_map(tmp_path, PIXELS * 257, maxval=65535, name="wide"))
    for other in (ascii_map, wide):
        for a, b in zip(ref, other):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_yaml_parser_comments_quotes_lists(tmp_path):
    path = tmp_path / "a.yaml"
    path.write_text("# header\n---\nimage: 'my map.pgm'  # quoted\nresolution: 0.05\n\n"
                    "origin: [-1, 2.5, 0]\nmode: trinary\n")
    entries = parse_map_yaml(path)
    assert entries["image"] == ("my map.pgm", 3)
    assert entries["origin"] == ([-1, 2.5, 0], 6)
    assert entries["resolution"][0] == 0.05


def _error(path, *needles):
    with pytest.raises(SpcoaError) as err:
        read_ros_map(path)
    message = str(err.value)
    for needle in needles:
        assert needle in message, message
    return message


def test_not_a_pgm(tmp_path):
    path = write_map(tmp_path, PIXELS)
    (tmp_path / "m.pgm").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 32)
    _error(path, "m.pgm", "not a PGM", "P5")


def test_truncated_pixels(tmp_path):
    path = write_map(tmp_path, PIXELS)
    data = (tmp_path / "m.pgm").read_bytes()
    (tmp_path / "m.pgm").write_bytes(data[:-3])
    _error(path, "m.pgm", "truncated", "5 of 8 bytes")


def test_bad_pgm_header(tmp_path):
    path = write_map(tmp_path, PIXELS)
    (tmp_path / "m.pgm").write_bytes(b"P5\n4 x\n255\n" + bytes(8))
    _error(path, "m.pgm", "height")


def test_missing_resolution(tmp_path):
    path = write_map(tmp_path, PIXELS)
    path.write_text("image: m.pgm\norigin: [0, 0, 0]\n")
    _error(path, "m.yaml", "key 'resolution'", "missing")


def test_missing_image_file(tmp_path):
    path = write_map(tmp_path, PIXELS)
    (tmp_path / "m.pgm").unlink()
    _error(path, "m.yaml", "line 1", "key 'image'", "not found")


@pytest.mark.parametrize("image", ["/home/akira/maps/m.pgm", "C:\\maps\\m.pgm", "old/m.pgm"])
def test_image_path_of_another_machine_is_read_beside_the_yaml(tmp_path, image):
    path = write_map(tmp_path, PIXELS)
    ref = load_ros_map(path)
    assert ref.note is None and ref.image == tmp_path / "m.pgm"
    path.write_text(path.read_text().replace("image: m.pgm", f"image: '{image}'"))
    moved = load_ros_map(path)
    assert moved.image == tmp_path / "m.pgm"
    assert image in moved.note and "read m.pgm beside the YAML" in moved.note
    for a, b in zip(ref.grid, moved.grid):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    (tmp_path / "m.pgm").unlink()
    _error(path, "line 1", "key 'image'", "not found", "nor m.pgm beside the YAML")


def test_bad_mode(tmp_path):
    _error(write_map(tmp_path, PIXELS, "mode: ternary\n"), "m.yaml", "line 4", "key 'mode'",
           "trinary, scale, raw")


def test_non_numeric_value(tmp_path):
    path = write_map(tmp_path, PIXELS)
    path.write_text("image: m.pgm\nresolution: fine\norigin: [0, 0, 0]\n")
    _error(path, "m.yaml", "line 2", "key 'resolution'", "positive resolution")
    path.write_text("image: m.pgm\nresolution: 0.1\norigin: [0, zero, 0]\n")
    _error(path, "line 3", "key 'origin'", "3 numbers")
    path.write_text("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 2\n")
    _error(path, "line 4", "key 'negate'", "0 or 1")


def test_unsupported_yaml(tmp_path):
    path = write_map(tmp_path, PIXELS)
    path.write_text("image: m.pgm\nresolution: 0.1\norigin:\n  - 0\n  - 0\n")
    _error(path, "m.yaml", "line 3", "expected a value")
    path.write_text("image: m.pgm\nresolution: 0.1\n  nested: 1\n")
    _error(path, "line 3", "top-level 'key: value'")
    path.write_text("image: m.pgm\nimage: n.pgm\n")
    _error(path, "line 2", "duplicate")


def test_write_refuses_bad_mode_and_unknown_in_scale(tmp_path):
    grid = make_grid(np.zeros((2, 2)), 0.1, unknown=np.eye(2, dtype=bool))
    with pytest.raises(SpcoaError, match="mode"):
        write_ros_map(grid, tmp_path / "x.yaml", mode="ternary")
    with pytest.raises(SpcoaError, match="unknown cells"):
        write_ros_map(grid, tmp_path / "x.yaml", mode="scale")
    assert os.listdir(tmp_path) == []
