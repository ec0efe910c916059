"""SpCoDataset loader: SIGVerseV2 semantics and alignment, the other layouts, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.grid import free_mask, world_to_cell
from spcoa_jax.world.sigverse import interpolate_truth
from spcoa_jax.world.spcodataset import load_spcodataset

# romaji syllables of the SIGVerseV2 place names -> hiragana, longest match first
KANA = {"chi": "ち", "fa": "ふぁ", "ge": "げ", "ka": "か", "te": "て", "bu": "ぶ", "ru": "る",
        "no": "の", "ta": "た", "ri": "り", "ho": "ほ", "da": "だ", "na": "な", "so": "そ",
        "ma": "ま", "ki": "き", "do": "ど", "ko": "こ", "ro": "ろ", "go": "ご", "mi": "み",
        "ba": "ば", "re": "れ", "bi": "び", "N": "ん", "q": "っ", "a": "あ", "i": "い", "e": "え"}


def to_kana(romaji: str) -> str:
    out, i = "", 0
    while i < len(romaji):
        for n in (3, 2, 1):
            if romaji[i:i + n] in KANA:
                out += KANA[romaji[i:i + n]]
                i += n
                break
        else:
            raise KeyError(romaji[i:])
    return out


@pytest.fixture(scope="module")
def sig(sigverse_path):
    return load_spcodataset(sigverse_path)


def test_sigverse_shapes_and_units(sig):
    assert sig.x.shape == sig.x_true.shape == (90, 2) and sig.labels.shape == (90,)
    assert len(sig.sentences) == len(sig.place_codes) == 90
    assert len(sig.place_names) == 7 and sig.place_names[4] == ("kiqchiN", "daidokoro")
    # the room is 5 m x 10 m around the origin
    assert np.abs(sig.x[:, 0]).max() < 2.6 and np.abs(sig.x[:, 1]).max() < 5.0
    assert sig.grid.shape == (375, 250) and float(sig.grid.resolution) == pytest.approx(0.04)
    z = np.asarray(sig.stream.z)
    assert z.shape == (6712, 64) and z.min() == pytest.approx(0.08) and z.max() == pytest.approx(2.55)
    assert float(sig.sensor.max_range) == pytest.approx(2.55)


def test_sigverse_alignment_places_cluster_and_sentences_name_them(sig):
    codes = np.array(sig.place_codes)
    means = {}
    for code in np.unique(codes):
        m = codes == code
        assert m.sum() == 10 and len(set(sig.labels[m])) == 1  # one label per place
        spread = np.linalg.norm(sig.x_true[m] - sig.x_true[m].mean(0), axis=1).max()
        assert spread < 1.2, code  # the rug round the low table is 2 m wide
        means[code] = (sig.x_true[m].mean(0), sig.labels[m][0], spread)
    for a, (ma, la, sa) in means.items():
        for b, (mb, lb, sb) in means.items():
            if la != lb:  # places of different concepts lie apart
                assert np.linalg.norm(ma - mb) > max(sa, sb), (a, b)
    for sentence, label, code in zip(sig.sentences, sig.labels, sig.place_codes):
        names = [to_kana(n) for n in sig.place_names[label]]
        assert any(n in sentence.split() for n in names), (sentence, code)
        if code in ("kt", "dd"):  # the kitchen spots were taught with different names
            assert to_kana({"kt": "kiqchiN", "dd": "daidokoro"}[code]) in sentence.split()


def test_sigverse_teaching_steps_index_the_stream(sig):
    # X_To is the odometry at step - 1 (xst there; xt differs by under 7 mm)
    assert np.abs(sig.odom[sig.teach_steps, :2] - sig.x).max() < 0.007
    x_true = np.asarray(sig.stream.x_true)
    np.testing.assert_allclose(x_true[sig.teach_steps, :2], sig.x_true, atol=1e-5)
    # the odometry drifts away from the truth over the run
    err = np.linalg.norm(sig.x - sig.x_true, axis=1)
    assert err[:20].mean() < 0.15 < err[-30:].mean()


def test_sigverse_controls_and_odometry(sig):
    u, c = np.asarray(sig.stream.u), sig.controls
    fwd = (c[:, 0] == 0) & (c[:, 1] == 1)
    back = (c[:, 0] == 0) & (c[:, 1] == -1)
    spin = c[:, 1] == 0
    assert np.median(u[fwd, 1]) == pytest.approx(0.05, abs=5e-4)
    # forward steps go straight ahead (δrot1 is the 0.1 deg median wobble of the direction of
    # motion); backward ones straight back (δrot1 = ±π)
    assert np.median(np.abs(u[fwd, 0])) < 0.01 and np.median(np.abs(u[fwd, 2])) < 1e-3
    assert np.median(np.abs(np.abs(u[back, 0]) - np.pi)) < 0.01
    assert (u[spin, 1] == 0).all()
    turn = np.rad2deg(u[spin, 2] * c[spin, 0])  # positive: rotations follow the control's sign
    assert 4.0 < np.median(turn) < 6.0
    # each increment takes the previous odometry pose to the next; rotation-only steps drop
    # the in-place jitter (under MIN_TRANS)
    prev, nxt = sig.odom[:-1].astype(np.float64), sig.odom[1:]
    rot1, trans, rot2 = u[1:].T
    reach = prev[:, :2] + trans[:, None] * np.stack([np.cos(prev[:, 2] + rot1),
                                                     np.sin(prev[:, 2] + rot1)], -1)
    miss = np.linalg.norm(reach - nxt[:, :2], axis=1)
    assert miss[~spin[1:]].max() < 1e-4 and miss.max() < 0.02 and np.quantile(miss, 0.99) < 0.006
    turned = np.angle(np.exp(1j * (prev[:, 2] + rot1 + rot2 - nxt[:, 2])))
    assert np.abs(turned).max() < 1e-4


def test_sigverse_map_and_sensor_geometry(sig):
    free = np.asarray(free_mask(sig.grid))
    rc = np.asarray(world_to_cell(sig.grid, sig.odom[:, :2]))
    assert free[rc[:, 0], rc[:, 1]].mean() > 0.99
    # at the first pose the robot faces the wall 2.35 m ahead: ray-cast the map there
    occupied = np.asarray(sig.grid.occupancy) >= 0.5
    pose = sig.odom[0]
    s = np.arange(0.0, 3.0, 0.005)
    th = pose[2] + np.asarray(sig.sensor.angles)
    xy = pose[:2] + np.stack([np.cos(th), np.sin(th)], -1)[:, None, :] * s[None, :, None]
    cells = np.asarray(world_to_cell(sig.grid, xy))
    hit = occupied[cells[..., 0], cells[..., 1]]
    cast = s[np.argmax(hit, axis=1)]
    z = np.asarray(sig.stream.z[0])
    # every beam within 0.25 m pins the geometry: reversed beams, 40 or 60 deg, or a 5 deg turn
    # leave some beam 0.35 m+ off (the fit's worst beam: 0.195 m; median 0.055 m)
    assert np.median(np.abs(cast - z)) < 0.06 and np.abs(cast - z).max() < 0.25


def _arc(steps: int) -> np.ndarray:
    """Odometry poses [T, 3] of a robot driving 5 cm steps along a curve that keeps turning."""
    yaw = np.cumsum(np.full(steps, 0.03)) + 0.4 * np.sin(np.arange(steps) / 9.0)
    xy = np.cumsum(0.05 * np.stack([np.cos(yaw), np.sin(yaw)], -1), axis=0)
    return np.column_stack([xy, yaw])


def test_interpolate_truth_recovers_a_turned_odometry_path():
    # the true run is the odometry turned by 7 deg and shifted: known at three rows only, every
    # pose and heading in between (and before/after) comes back; a correction interpolated
    # linearly between the known rows misses the curve by centimetres
    odom = _arc(120)
    phi = np.deg2rad(7.0)
    c, s = np.cos(phi), np.sin(phi)
    truth = np.column_stack([c * odom[:, 0] - s * odom[:, 1] + 0.3,
                             s * odom[:, 0] + c * odom[:, 1] - 0.2, odom[:, 2] + phi])
    known = np.array([70, 10, 110])  # any order
    est = interpolate_truth(odom, known, truth[known, :2])
    np.testing.assert_allclose(est[:, :2], truth[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (est[:, 2] - truth[:, 2]))), 0.0, atol=1e-9)
    t, k = np.arange(120), np.sort(known)
    linear = odom[:, :2] + np.stack([np.interp(t, k, (truth - odom)[k, i]) for i in range(2)], -1)
    assert np.linalg.norm(linear - truth[:, :2], axis=1).max() > 0.05


def test_interpolate_truth_stretch_without_motion_is_linear():
    # a robot turning on the spot between two known rows: no direction to turn, so the
    # correction moves linearly in time and the heading stays the odometry's
    odom = np.zeros((5, 3))
    odom[:, 2] = np.linspace(0.0, 1.0, 5)
    est = interpolate_truth(odom, np.array([0, 4]), np.array([[0.0, 0.0], [0.04, 0.0]]))
    np.testing.assert_allclose(est[:, 0], [0.0, 0.01, 0.02, 0.03, 0.04], atol=1e-12)
    np.testing.assert_allclose(est[:, 1:], odom[:, 1:], atol=1e-12)


def test_sigverse_truth_between_teachings_fits_the_scans(sig):
    # between teachings the pseudo-truth (each stretch of odometry turned onto the next
    # teaching) puts more beam endpoints on mapped obstacles than a linearly interpolated
    # correction does, and far more than the odometry itself
    from spcoa_jax.localize.problem import sigverse_fitted_sensor
    from spcoa_jax.robot.grid import occupied_mask

    sensor = sigverse_fitted_sensor(sig.sensor)
    occ = np.asarray(occupied_mask(sig.grid))
    near = np.zeros_like(occ)  # within one cell (4 cm) of an occupied cell
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            near |= np.roll(np.roll(occ, dr, 0), dc, 1)
    other = np.setdiff1d(np.arange(len(sig.odom)), sig.teach_steps)
    z = np.asarray(sig.stream.z)[other]
    returned = z < float(sensor.max_range)

    def on_obstacle(x):
        x = np.asarray(x, np.float64)[other]
        th = x[:, 2:3] + np.asarray(sensor.angles)[None]
        start = x[:, :2] + float(sensor.offset[0]) * np.stack([np.cos(x[:, 2]), np.sin(x[:, 2])], -1)
        end = start[:, None] + z[..., None] * np.stack([np.cos(th), np.sin(th)], -1)
        rc = np.asarray(world_to_cell(sig.grid, end))
        rc = np.clip(rc, 0, np.array(occ.shape) - 1)
        return near[rc[..., 0], rc[..., 1]][returned].mean()

    t, k = np.arange(len(sig.odom)), sig.teach_steps
    linear = sig.odom.astype(np.float64).copy()
    for i in range(2):
        linear[:, i] += np.interp(t, k, sig.x_true[:, i] - sig.odom[k, i])
    truth, lin, odom = on_obstacle(sig.stream.x_true), on_obstacle(linear), on_obstacle(sig.odom)
    assert truth > lin + 0.005 and lin > odom + 0.1, (truth, lin, odom)


def _write(folder, name, text, encoding="utf-8"):
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(text.encode(encoding))
    return path


def _folder(tmp_path, positions="1,100,0\n2,-50,20\n3,110,5\n", encoding="utf-8", stream=True):
    """A tiny SIGVerse-layout folder: 3 teachings, 2 labels, a 2x4-cell CSV map, a 3-step run."""
    _write(tmp_path, "Data_position_X_To.csv", positions)
    _write(tmp_path, "Data_words_jp.csv", "ここ わ だいどころ\nげんかん です\nだいどころ だ よ\n",
           encoding)
    _write(tmp_path, "Correct_categorize_Ct.csv", "0,1,0\n")
    _write(tmp_path, "Correct_place_names_list_jp.csv", "daidokoro,kiqchiN\ngeNkaN\n")
    _write(tmp_path, "map/MAP_bm.csv", "16,8,4,,\n0,0,0.5,1,\n0,0,0,1,\n")
    if stream:
        _write(tmp_path, "stream_data/run_ut.csv", "0,1\n1,0\n0,1\n")
        _write(tmp_path, "stream_data/run_xt.csv", "5,0\n5,0\n9.9,0.9\n")
        _write(tmp_path, "stream_data/run_xst.csv", "5,0\n5,0\n9.9,0.9\n")
        _write(tmp_path, "stream_data/run_zt.csv", "100,255,\n90,80,\n70,60,\n")
    return tmp_path


def test_minimal_sigverse_layout(tmp_path):
    d = load_spcodataset(_folder(tmp_path))
    np.testing.assert_allclose(d.x, [[1.0, 0.0], [-0.5, 0.2], [1.1, 0.05]], rtol=1e-6)
    np.testing.assert_array_equal(d.teach_steps, [0, 1, 2])
    assert d.sentences[1] == "げんかん です" and d.labels.tolist() == [0, 1, 0]
    assert d.place_names == (("daidokoro", "kiqchiN"), ("geNkaN",))
    assert d.x_true is None and d.place_codes is None
    # file row r runs along x, column c along y; the grid is its transpose (row = y)
    occ = np.asarray(d.grid.occupancy)
    np.testing.assert_array_equal(occ, [[0, 0], [0, 0], [0.5, 0], [1, 1]])
    np.testing.assert_array_equal(np.asarray(d.grid.unknown), occ == 0.5)
    np.testing.assert_allclose(np.asarray(d.grid.origin), [-0.04, -0.08, 0.0])
    np.testing.assert_allclose(np.asarray(d.stream.z), [[1.0, 2.55], [0.9, 0.8], [0.7, 0.6]])
    u = np.asarray(d.stream.u)
    # the only translating step fixes the heading; the turn before it is the commanded one
    yaw = np.arctan2(0.9, 4.9)
    assert d.odom[2, 2] == pytest.approx(yaw, abs=1e-5)
    assert u[1, :2].tolist() == [0.0, 0.0] and u[1, 2] == pytest.approx(np.deg2rad(4.95), abs=1e-5)
    # x0 is 5 cm behind the first position, along the heading
    yaw0 = d.odom[0, 2]
    np.testing.assert_allclose(np.asarray(d.stream.x0), [0.05 - 0.05 * np.cos(yaw0),
                                                         -0.05 * np.sin(yaw0), yaw0], atol=1e-6)
    assert u[0, 1] == pytest.approx(0.05) and abs(u[0, 0]) < 1e-6


def test_metre_layouts_with_heading(tmp_path):
    folder = _folder(tmp_path, positions="1.0,0.0,0,1\n-0.5,0.2,1,0\n1.1,0.05,0,1\n",
                     stream=False)
    d = load_spcodataset(folder)
    np.testing.assert_allclose(d.x, [[1.0, 0.0], [-0.5, 0.2], [1.1, 0.05]], rtol=1e-6)
    assert d.teach_steps is None and d.stream is None and d.sensor is None
    _write(folder, "Data_position_X_To.csv", "4,1.0,0.0,0,1\n9,-0.5,0.2,1,0\n12,1.1,0.05,0,1\n")
    d = load_spcodataset(folder)
    np.testing.assert_array_equal(d.teach_steps, [3, 8, 11])
    np.testing.assert_allclose(d.x[1], [-0.5, 0.2], rtol=1e-6)


def test_shift_jis_text_and_encoding_override(tmp_path):
    folder = _folder(tmp_path, encoding="cp932")
    assert load_spcodataset(folder).sentences[0] == "ここ わ だいどころ"
    with pytest.raises(SpcoaError, match="Data_words_jp.csv.*utf-8"):
        load_spcodataset(folder, encoding="utf-8")


def test_ros_map_layout(tmp_path):
    folder = _folder(tmp_path, stream=False)
    (folder / "map" / "MAP_bm.csv").unlink()
    # 3 x 2 pixels, top row first: black (occupied), grey (unknown), white (free)
    (folder / "map" / "room.pgm").write_bytes(b"P5\n2 3\n255\n" + bytes([0, 0, 205, 205, 254, 254]))
    _write(folder, "map/room.yaml", "image: room.pgm\nresolution: 0.5\norigin: [-1.0, -2.0, 0.0]\n"
           "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    g = load_spcodataset(folder).grid
    np.testing.assert_array_equal(np.asarray(g.occupancy), [[0, 0], [0.5, 0.5], [1, 1]])
    np.testing.assert_allclose(np.asarray(g.origin), [-1.0, -2.0, 0.0])


def test_htw_codes_reorder_grouped_files(tmp_path):
    """Grouped sentence / label / name files are put in teaching order by the HTW codes."""
    order = ["ge", "tv", "hd", "tew", "sf", "kt", "teb", "dd", "go"] * 2
    blocks = ["ge", "tew", "teb", "hd", "sf", "kt", "dd", "go", "tv"]
    names = ["geNkaN", "teeburunoatari", "teeburunoatari", "hoNdana", "sofaamae", "kiqchiN",
             "daidokoro", "gomibako", "terebimae"]
    label_of = [0, 1, 1, 2, 3, 4, 4, 5, 6]
    _write(tmp_path, "Data_position_X_To.csv",
           "".join(f"{i + 1},{10 * i},0\n" for i in range(18)))
    _write(tmp_path, "test000_HTW.csv", "".join(f"{c},{i + 1}\n" for i, c in enumerate(order)))
    _write(tmp_path, "Data_words_jp.csv",
           "".join(f"{to_kana(n)} {k}\n" for n in names for k in ("a", "b")))
    _write(tmp_path, "Correct_categorize_Ct.csv", ",".join(str(lab) for lab in label_of
                                                           for _ in range(2)) + "\n")
    _write(tmp_path, "Correct_place_names_list_jp.csv", "\n".join(names) + "\n")
    _write(tmp_path, "map/MAP_bm.csv", "16,8,4\n0,0,0,0\n0,0,0,0\n")
    d = load_spcodataset(tmp_path)
    for i, code in enumerate(order):
        b = blocks.index(code)
        assert d.sentences[i] == f"{to_kana(names[b])} {'ab'[i // 9]}"
        assert d.labels[i] == label_of[b]
    assert d.place_codes == tuple(order)
    assert d.place_names[1] == ("teeburunoatari",)


@pytest.mark.parametrize("name, text, expected", [
    ("stream_data/run_zt.csv", "100,255,\n90,80,\n", r"run_zt.csv: expected 3 rows like run_ut"),
    ("stream_data/run_zt.csv", "100,255,\n90,nan,\n70,60,\n", r"run_zt.csv: line 2: expected finite"),
    ("Data_position_X_To.csv", "1,100,0\n2,-50,x\n3,110,5\n", r"X_To.csv: line 2: expected a number, got 'x'"),
    ("Correct_categorize_Ct.csv", "0,2,0\n", r"names_list_jp.csv: labels go up to 2"),
    ("Correct_categorize_Ct.csv", "0,1\n", r"Ct.csv: expected 3 entries"),
    ("map/MAP_bm.csv", "16,8,4\n0,0,0\n", r"MAP_bm.csv: line 2: expected 4 columns|MAP_bm.csv: expected 2 rows"),
])
def test_bad_input_names_file_and_problem(tmp_path, name, text, expected):
    folder = _folder(tmp_path)
    _write(folder, name, text)
    with pytest.raises(SpcoaError, match=expected):
        load_spcodataset(folder)


def test_missing_required_file(tmp_path):
    folder = _folder(tmp_path)
    (folder / "Correct_place_names_list_jp.csv").unlink()
    with pytest.raises(SpcoaError, match=r"Correct_place_names_list_jp.csv: required file is missing"):
        load_spcodataset(folder)
    with pytest.raises(SpcoaError, match="expected a SpCoDataset folder"):
        load_spcodataset(tmp_path / "nowhere")
