"""SpCoDataset layouts beyond SIGVerseV2: CC4F as shipped, albertB-like and other folders
written here, units and their plausibility check, explicit files, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from spcoa_jax.errors import SpcoaError
from spcoa_jax.robot.grid import free_mask, world_to_cell
from spcoa_jax.world.spcodataset import (
    load_spcodataset,
    load_teaching,
    load_teaching_files,
    position_report,
)


def _write(folder, name, text, encoding="utf-8"):
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(text.encode(encoding))
    return path


def test_cc4f_as_shipped(cc4f_path):
    d = load_spcodataset(cc4f_path)
    assert d.units == "m" and d.x.shape == (100, 2) and len(d.sentences) == 100
    # metres: the floor is tens of metres across, and the teachings lie on its free cells
    assert 30 < max(d.extent) < 100
    rc = np.asarray(world_to_cell(d.grid, d.x))
    assert np.asarray(free_mask(d.grid))[rc[:, 0], rc[:, 1]].mean() > 0.85
    assert float(d.grid.resolution) == pytest.approx(0.05) and d.stream is None
    # labels merge same-named places and leave gaps; names come per place (20 blocks of 5)
    assert sorted(set(d.labels.tolist())) == [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 13, 16, 17, 18]
    np.testing.assert_array_equal(d.places, np.repeat(np.arange(20), 5))
    assert d.place_names[4] == ("souhatsukeN", "taniguchikeN") and d.place_names[10] == ()
    assert d.place_names[11] == ("watarirouka", "watarirooka")
    # trailing commas dropped, two transcriptions kept as alternatives, the first one spoken
    assert d.sentences[0] == "ここ が といれ"
    assert d.alternatives[60] == ("わたりろおか です", "わたりろうか です")
    assert d.sentences[60] == "わたりろおか です" and sum(len(a) == 2 for a in d.alternatives) == 10
    assert position_report(d) == {"units": "m", "extent_m": [round(v, 3) for v in d.extent]}


def _albert_like(folder, image="/home/akira/Dropbox/map/albert.pgm"):
    """An albertB-like folder: x y in metres, Shift-JIS morphological transcripts beside
    phrase-segmented ones, names per place index (two places share a concept), a ROS map
    whose image path is another machine's."""
    _write(folder, "Data_position_X_To.csv", "1.0,2.0\n12.0,3.5\n1.5,2.2\n6.0,-4.0\n11.5,3.0\n"
           "6.5,-4.5\n")
    _write(folder, "Data_words_morphological_segment_jp.csv",
           "ここ わ だいどころ\nげんかん です\nだいどころ だ よ\nきっちん です\nげんかん\n"
           "ここ わ きっちん\n", "cp932")
    _write(folder, "Data_words_phrase_segment_jp.csv", "ここわ だいどころ\n" * 6)
    _write(folder, "Correct_categorize_Ct.csv", "0\n1\n0\n0\n1\n0\n")
    _write(folder, "Correct_categorize_it.csv", "0,1,0,2,1,2\n")
    _write(folder, "Correct_place_names_list_jp.csv", "daidokoro\ngeNkaN\nkiqchiN,daidokoro\n")
    (folder / "map").mkdir(exist_ok=True)
    (folder / "map" / "albert.pgm").write_bytes(b"P5\n2 2\n255\n" + bytes([0, 254, 254, 254]))
    _write(folder, "map/albert.yaml", f"image: {image}\nresolution: 0.5\n"
           "origin: [-1.0, -5.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return folder


def test_albert_like_layout(tmp_path):
    d = load_spcodataset(_albert_like(tmp_path))
    assert d.units == "m" and d.extent == pytest.approx((11.0, 8.0))
    np.testing.assert_allclose(d.x[1], [12.0, 3.5])
    assert d.sentences[3] == "きっちん です"  # the morphological file, not the phrase one
    # names per place index: place 2 (kiqchiN, daidokoro) joins place 0 in concept 0
    assert d.place_names == (("daidokoro", "kiqchiN"), ("geNkaN",))
    np.testing.assert_array_equal(d.places, [0, 1, 0, 2, 1, 2])
    assert d.grid.shape == (2, 2) and len(d.notes) == 1 and "albert.pgm beside" in d.notes[0]
    assert position_report(d)["notes"] == list(d.notes)


def test_units_override_and_implausible_extent(tmp_path):
    folder = _albert_like(tmp_path)
    with pytest.raises(SpcoaError, match=r"X_To.csv: the positions read in cm span 0.11 m x "
                                         r"0.08 m, expected 0.5 m to 2 km; read in m they would "
                                         r"span 11 m: give units 'm' \(--units m\)"):
        load_spcodataset(folder, units="cm")
    with pytest.raises(SpcoaError, match="key 'units': expected units 'm' or 'cm'"):
        load_spcodataset(folder, units="mm")


def test_two_metre_columns_beside_a_sigverse_map(tmp_path):
    """Two columns are metres by layout; in a SIGVerse folder (CSV map) they are cm, which makes
    a metre file implausibly small: refused, and read as metres when told so."""
    _write(tmp_path, "Data_position_X_To.csv", "x,y\n0.5,1.0\n3.0,1.0\n2.0,6.5\n")
    _write(tmp_path, "Data_words_jp.csv", "ここ わ だいどころ\nげんかん です\nだいどころ だ よ\n")
    _write(tmp_path, "Correct_categorize_Ct.csv", "0,1,0\n")
    _write(tmp_path, "Correct_place_names_list_jp.csv", "daidokoro\ngeNkaN\n")
    d = load_spcodataset(tmp_path)  # no map: learning needs none
    assert d.units == "m" and d.grid is None and d.extent == pytest.approx((2.5, 5.5))
    _write(tmp_path, "map/MAP_bm.csv", "16,8,4\n0,0,0,0\n0,0,0,0\n")
    with pytest.raises(SpcoaError, match="read in cm span 0.025 m x 0.055 m.*give units 'm'"):
        load_spcodataset(tmp_path)
    d = load_spcodataset(tmp_path, units="m")
    np.testing.assert_allclose(d.x, [[0.5, 1.0], [3.0, 1.0], [2.0, 6.5]])


def test_sigverse_teaching_files_alone_are_cm(tmp_path):
    """SIGVerse's step, x, y positions are cm by their layout, with no map or stream beside
    them (what learning needs): read as metres they would span 391 m x 823 m, which the
    plausibility check alone would let through."""
    _write(tmp_path, "Data_position_X_To.csv", "10,-150.0,200.0\n20,241.7,-623.2\n30,0.0,0.0\n")
    _write(tmp_path, "Data_words_jp.csv", "ここ わ だいどころ\nげんかん です\nだいどころ だ よ\n")
    _write(tmp_path, "Correct_categorize_Ct.csv", "0,1,0\n")
    _write(tmp_path, "Correct_place_names_list_jp.csv", "daidokoro\ngeNkaN\n")
    d = load_spcodataset(tmp_path)
    assert d.units == "cm" and d.grid is None
    assert d.extent == pytest.approx((3.917, 8.232), abs=1e-4)


def test_metres_read_as_cm_too_large_is_refused(tmp_path):
    path = _write(tmp_path, "pos.csv", "150 2000\n3200 -80000\n")
    sentences = _write(tmp_path, "s.csv", "げんかん\nだいどころ\n")
    with pytest.raises(SpcoaError, match=r"pos.csv: .*read in m span 3050 m x 8.2e\+04 m.*"
                                         r"read in cm they would span 820 m: give units 'cm'"):
        load_teaching_files(path, sentences)
    assert load_teaching_files(path, sentences, units="cm").extent == pytest.approx((30.5, 820.0))


def test_space_separated_positions_with_heading_and_sin_cos(tmp_path):
    _write(tmp_path, "Data_position_Xt.csv", "x y sin cos\n25.2 -6.1 -0.9 0.3\n"
           "26.3 -7.1 -1.0 0.0\n20.0 -1.0 0.0 1.0\n")
    _write(tmp_path, "Data_words_jp.csv", "ここ が といれ,\nといれ です,\nつぼけん です,\n")
    _write(tmp_path, "Correct_categorize_Ct.csv", "0\r\n0\r\n1\r\n")
    _write(tmp_path, "Correct_place_names_list_jp.csv", "toire\r\ntsubokeN\r\n")
    d = load_spcodataset(tmp_path)
    np.testing.assert_allclose(d.x[0], [25.2, -6.1], rtol=1e-6)
    assert d.sentences == ("ここ が といれ", "といれ です", "つぼけん です") and d.units == "m"
    assert d.places is None and d.labels.tolist() == [0, 0, 1]


def _names_folder(folder, labels, names, sentences=None):
    n = len(labels)
    _write(folder, "Data_position_Xt.csv", "".join(f"{i} {2 * i} 0 1\n" for i in range(n)))
    _write(folder, "Data_words_jp.csv", "".join(f"ここ {i}\n" for i in range(n)))
    _write(folder, "Correct_categorize_Ct.csv", ",".join(map(str, labels)) + "\n")
    _write(folder, "Correct_place_names_list_jp.csv", "".join(f"{n}\n" for n in names))
    return folder


def test_names_per_block_with_label_gaps(tmp_path):
    d = load_spcodataset(_names_folder(tmp_path, [0, 0, 2, 2, 2, 2, 3, 3],
                                       ["toire", "gomibako", "gomibako", "kaidaN"]))
    assert d.place_names == (("toire",), (), ("gomibako",), ("kaidaN",))
    np.testing.assert_array_equal(d.places, [0, 0, 1, 1, 2, 2, 3, 3])


@pytest.mark.parametrize("labels, names, match", [
    ([0, 1, 1, 0], ["a", "b", "c"], r"labels go up to 1 but there are 3 names lines \(expected "
     r"one per label \(2\), or one per equal block of teachings \(4 do not split into 3 blocks"),
    ([1, 1, 0, 0], ["a", "b"], r"the 2 names lines fit one per label and one per block, which "
     r"name the labels differently"),
    ([0, 1, 1, 1, 2, 2], ["a", "b", "c", "d", "e"],
     r"labels go up to 2 but there are 5 names lines"),
    ([0, 0, 1, 1, 0, 1], ["a", "b", "c"], r"labels go up to 1 .* one per equal block of 2 "
     r"teachings of one label \(block 3 has labels \[0, 1\]\)"),
])
def test_names_that_fit_no_rule_or_two(tmp_path, labels, names, match):
    _names_folder(tmp_path, labels, names)
    with pytest.raises(SpcoaError, match=r"Correct_place_names_list_jp.csv: " + match):
        load_spcodataset(tmp_path)


def test_place_index_file_that_fits_nothing(tmp_path):
    folder = _albert_like(tmp_path)
    _write(folder, "Correct_categorize_it.csv", "0,1,0,3,1,3\n")
    with pytest.raises(SpcoaError, match=r"one per place of Correct_categorize_it.csv "
                                         r"\(places 0..3\)"):
        load_spcodataset(folder)
    _write(folder, "Correct_categorize_it.csv", "0,1,0,2,1\n")
    with pytest.raises(SpcoaError, match=r"it.csv: expected 6 entries like Data_position_X_To"):
        load_spcodataset(folder)


def test_explicit_files_without_labels(tmp_path):
    pos = _write(tmp_path, "p.txt", "1 0\n2.5 0.5\n0 3\n")
    sentences = _write(tmp_path, "s.txt", "ここ わ だいどころ\nげんかん,げんかん です\nここ\n",
                       "cp932")
    d = load_teaching_files(pos, sentences)
    assert d.labels is None and d.place_names == () and d.places is None and d.grid is None
    assert d.sentences[1] == "げんかん" and d.alternatives[1] == ("げんかん", "げんかん です")
    assert d.units == "m" and d.extent == pytest.approx((2.5, 3.0))
    labels = _write(tmp_path, "l.txt", "0\n1\n0\n")
    names = _write(tmp_path, "n.txt", "daidokoro\ngeNkaN\n")
    d = load_teaching(positions=pos, sentences=sentences, labels=labels, names=names)
    assert d.labels.tolist() == [0, 1, 0] and d.place_names == (("daidokoro",), ("geNkaN",))
    with pytest.raises(SpcoaError, match="n.txt: names are given per label: the labels file"):
        load_teaching_files(pos, sentences, names=names)
    with pytest.raises(SpcoaError, match="not both"):
        load_teaching(tmp_path, positions=pos)
    with pytest.raises(SpcoaError, match="key 'sentences'"):
        load_teaching(positions=pos)


@pytest.mark.parametrize("name, text, match", [
    ("s.txt", "ここ\n , \nここ\n", r"s.txt: line 2: expected a transcript"),
    ("s.txt", "ここ\nここ\n", r"s.txt: expected 3 entries like p.txt, got 2"),
    ("p.txt", "1 0\n2.5 0.5 7\n0 3\n", r"p.txt: line 2: expected 2 columns like the first row"),
    ("p.txt", "1 0 0 0 0 1\n", r"p.txt: line 1: expected 2-5 columns"),
    ("l.txt", "0\n1\nzwei\n", r"l.txt: line 3: expected a number, got 'zwei'"),
    ("l.txt", "0\n-1\n0\n", r"l.txt: expected whole labels >= 0"),
    ("n.txt", "daidokoro\n,\n", r"n.txt: line 2: expected one or more names"),
    ("n.txt", "\n", r"n.txt: expected a line of names per label, place or block, the file is "
     r"empty"),
])
def test_bad_explicit_files(tmp_path, name, text, match):
    files = {"p.txt": "1 0\n2.5 0.5\n0 3\n", "s.txt": "ここ\nここ\nここ\n", "l.txt": "0\n1\n0\n",
             "n.txt": "daidokoro\ngeNkaN\n"}
    files[name] = text
    paths = {k: _write(tmp_path, k, v) for k, v in files.items()}
    with pytest.raises(SpcoaError, match=match):
        load_teaching_files(paths["p.txt"], paths["s.txt"], paths["l.txt"], paths["n.txt"])


def test_missing_positions_names_both_layouts(tmp_path):
    _write(tmp_path, "Data_words_jp.csv", "ここ\n")
    with pytest.raises(SpcoaError, match="Data_position_X_To.csv: required file is missing "
                                         r"\(expected one of .*Data_position_Xt.csv\)"):
        load_spcodataset(tmp_path)


def test_config_names_the_unit(sigverse_path):
    from spcoa_jax.experiments.config import from_dict

    config = from_dict({"world": {"source": "dataset"},
                        "dataset": {"path": str(sigverse_path), "units": "cm"}})
    assert config.dataset.units == "cm" and from_dict({}).dataset.units == ""
    with pytest.raises(SpcoaError, match="dataset.units"):
        from_dict({"dataset": {"units": "mm"}})
