"""The data options of the commands: explicit files and units for ``spcoa learn``, lattice
folders and formats for ``spcoa segment``; what their JSON reports of the data read."""

from __future__ import annotations

import json

import pytest

from spcoa_jax.cli import main
from spcoa_jax.speech.lattice import best_path, chain
from spcoa_jax.speech.lattice_folder import read_lattice_dir
from spcoa_jax.speech.openfst import write_openfst, write_symbols
from spcoa_jax.speech.openfst_binary import write_fst_binary
from spcoa_jax.speech.par import par_batch
from spcoa_jax.speech.syllables import kana_to_syllables, sentence_to_words
from spcoa_jax.world.spcodataset import load_spcodataset

SENTENCES = ["ここ わ だいどころ", "だいどころ です", "げんかん です", "ここ わ げんかん"]


def _files(folder):
    (folder / "p.txt").write_text("0.0 0.0\n0.3 0.1\n5.0 4.0\n5.2 4.1\n")
    (folder / "s.txt").write_bytes("\n".join(SENTENCES).encode("cp932"))
    (folder / "l.txt").write_text("0,0,1,1\n")
    (folder / "n.txt").write_text("daidokoro\ngeNkaN\n")
    return folder


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, (json.loads(out.strip().splitlines()[-1]) if code == 0 else err)


SHORT = ("--seeds", "1", "--chains", "2", "--iterations", "3", "--json")


def test_learn_from_explicit_files(tmp_path, capsys):
    f = _files(tmp_path)
    code, result = _run(capsys, "learn", "--positions", str(f / "p.txt"), "--sentences",
                        str(f / "s.txt"), *SHORT)
    assert code == 0 and result["units"] == "m" and result["extent_m"] == [5.2, 4.1]
    assert "ARI_C" not in result and "ARI_i" not in result and "PAR_name" not in result
    # R̂ needs 8 sweeps at least: with 3 it is reported as NaN (documented), not as a number
    assert all(result[k]["mean"] != result[k]["mean"] for k in ("rhat_log_joint", "rhat_concepts"))
    code, result = _run(capsys, "learn", "--positions", str(f / "p.txt"), "--sentences",
                        str(f / "s.txt"), "--labels", str(f / "l.txt"), "--names",
                        str(f / "n.txt"), *SHORT)
    assert code == 0 and {"ARI_C", "ARI_i", "PAR_name"} <= set(result)
    vocab = {w for line in SENTENCES for w in line.split()}
    assert result["names"] and all(n["kana"] in vocab for n in result["names"].values())


def test_learn_refuses_an_implausible_unit(tmp_path, capsys):
    f = _files(tmp_path)
    code, err = _run(capsys, "learn", "--positions", str(f / "p.txt"), "--sentences",
                     str(f / "s.txt"), "--units", "cm", *SHORT)
    assert code == 2 and "p.txt: the positions read in cm span 0.052 m x 0.041 m" in err
    assert "read in m they would span 5.2 m: give units 'm' (--units m)" in err
    code, err = _run(capsys, "learn", "--positions", str(f / "p.txt"), *SHORT)
    assert code == 2 and "explicit files need --positions and --sentences" in err


def test_segment_reads_binaries_on_request(tmp_path, capsys):
    write_symbols(tmp_path / "isyms.txt")
    for k, kana in enumerate(SENTENCES):
        lattice = chain(kana_to_syllables(kana.replace(" ", "")), -1.0)
        write_openfst(tmp_path / f"{k:03d}.txt", lattice)
        write_fst_binary(tmp_path / f"{k:03d}.fst", lattice)
    (tmp_path / "fstlist.txt").write_text("".join(f"/elsewhere/{k:03d}.fst\n" for k in range(4)))
    (tmp_path / "reference.txt").write_text("\n".join(SENTENCES) + "\n")
    runs = {}
    for fmt in ("auto", "fst"):
        code, runs[fmt] = _run(capsys, "segment", "--lattices", str(tmp_path), "--reference",
                               str(tmp_path / "reference.txt"), "--iterations", "2",
                               "--lattice-format", fmt, "--json")
        assert code == 0
    assert runs["auto"]["lattices"] == {"utterances": 4, "order": "fstlist.txt", "txt": 4}
    assert runs["fst"]["lattices"] == {"utterances": 4, "order": "fstlist.txt", "fst": 4}
    assert runs["fst"]["PAR_sentence"] == runs["auto"]["PAR_sentence"]


def test_a_seed_gives_the_same_numbers_alone_and_beside_others(tmp_path, capsys):
    """``spcoa learn`` and ``spcoa segment``: seed 1 of ``--seeds 2`` is ``--seeds 1
    --seed-offset 1``, number for number."""
    f = _files(tmp_path)
    learn = ("learn", "--positions", str(f / "p.txt"), "--sentences", str(f / "s.txt"),
             "--labels", str(f / "l.txt"), "--chains", "2", "--iterations", "3", "--json")
    _, both = _run(capsys, *learn, "--seeds", "2")
    _, alone = _run(capsys, *learn, "--seeds", "1", "--seed-offset", "1")
    assert alone["seed_offset"] == 1 and len(both["per_seed"]["ARI_C"]) == 2
    for k, v in alone["per_seed"].items():
        assert v == both["per_seed"][k][1:], k
    write_symbols(tmp_path / "isyms.txt")
    for k, kana in enumerate(SENTENCES):
        write_openfst(tmp_path / f"{k:03d}.txt", chain(kana_to_syllables(kana.replace(" ", "")), -1.0))
    (tmp_path / "reference.txt").write_text("\n".join(SENTENCES) + "\n")
    segment = ("segment", "--lattices", str(tmp_path), "--reference",
               str(tmp_path / "reference.txt"), "--iterations", "3", "--json")
    _, both = _run(capsys, *segment, "--seeds", "3")
    _, alone = _run(capsys, *segment, "--seeds", "1", "--seed-offset", "1")
    assert both["per_seed"]["PAR_sentence"][1:2] == alone["per_seed"]["PAR_sentence"]


def test_learn_from_a_real_lattice_folder(tmp_path, capsys, step30_path):
    """``spcoa learn --positions F --lattices DIR``: the authors' Julius folder (fstlist order)
    segmented into words and learned from, with 30 positions of five places made up here; a
    folder that does not match the positions, transcripts of lattices and a built-in world's
    lattices are refused, each naming what was expected."""
    lattices = step30_path / "fst_gmm"
    place = [k for k in range(5) for _ in range(6)]
    (tmp_path / "p.txt").write_text("".join(f"{4.0 * (k % 3)} {4.0 * (k // 3) + 0.1 * j}\n"
                                            for j, k in enumerate(place)))
    (tmp_path / "l.txt").write_text(",".join(map(str, place)) + "\n")
    lines = (tmp_path / "p.txt").read_text().splitlines(True)
    (tmp_path / "p29.txt").write_text("".join(lines[:29]))
    code, err = _run(capsys, "learn", "--positions", str(tmp_path / "p29.txt"), "--lattices",
                     str(lattices), *SHORT)
    assert code == 2 and "30 lattices for 29 teaching positions" in err and "fst_gmm" in err
    code, err = _run(capsys, "learn", "--positions", str(tmp_path / "p.txt"), "--lattices",
                     str(lattices), "--words", "transcripts", *SHORT)
    assert code == 2 and "choose --words lattice, nbest1 or bos" in err
    code, err = _run(capsys, "learn", "--world", "room", "--lattices", str(lattices), *SHORT)
    assert code == 2 and "--lattices goes with --data or --positions" in err
    code, result = _run(capsys, "learn", "--positions", str(tmp_path / "p.txt"), "--labels",
                        str(tmp_path / "l.txt"), "--lattices", str(lattices),
                        "--segment-iterations", "2", *SHORT)
    assert code == 0 and result["words"] == "lattice"
    assert result["lattices"] == {"utterances": 30, "order": "fstlist.txt", "txt": 30}
    assert result["lattice_folder"] == str(lattices) and "ARI_C" in result
    words = [w for ws in result["top_words"].values() for w in ws]
    assert words and all(isinstance(w, str) and w for w in words)
    # the words come with syllable features, which are never a concept's word or name
    assert result["syllable_features"] is True and not any(w.startswith("#") for w in words)
    # each concept's name: its top word (romaji as segmented), also as kana, with p(w | l)
    assert set(result["names"]) == set(result["top_words"])
    for concept, name in result["names"].items():
        assert name["romaji"] == result["top_words"][concept][0] and 0 < name["p"] <= 1
        assert name["kana"] and all("\u3041" <= ch <= "\u30ff" for ch in name["kana"])


def test_learn_reads_sentences_in_romaji_as_segment_writes_them(tmp_path, capsys):
    """What ``spcoa segment --out`` writes (romaji words) is read as the kana it spells, and
    the JSON says so; a file of both scripts is refused, naming where they meet."""
    f = _files(tmp_path)
    kana = _run(capsys, "learn", "--positions", str(f / "p.txt"), "--sentences",
                str(f / "s.txt"), *SHORT)[1]
    (f / "r.txt").write_text("koko wa daidokoro\ndaidokoro desu\ngeNkaN desu\nkoko wa geNkaN\n")
    code, romaji = _run(capsys, "learn", "--positions", str(f / "p.txt"), "--sentences",
                        str(f / "r.txt"), *SHORT)
    assert code == 0 and any("romaji" in n for n in romaji["notes"])
    assert romaji["top_words"] == kana["top_words"] and romaji["names"] == kana["names"]
    (f / "m.txt").write_text("koko wa daidokoro\nだいどころ です\ngeNkaN desu\nkoko wa geNkaN\n")
    code, err = _run(capsys, "learn", "--positions", str(f / "p.txt"), "--sentences",
                     str(f / "m.txt"), *SHORT)
    assert code == 2 and "m.txt" in err and "utterance 2" in err and "not both" in err


RUN_LATTICES = """
[experiment]
name = "real lattices"
trials = 1
out = "{out}"
[world]
source = "dataset"
[dataset]
path = "{data}"
lattices = "{lattices}"
[teaching]
positions = "dataset"
[speech]
methods = ["lattice", "bos"]
iterations = 2
[gibbs]
models = ["spcoa"]
chains = 2
iterations = 3
"""


PLACES = [0] * 4 + [1] * 4 + [0] + [2] * 2 + [3] * 5 + [4] * 3 + [3] * 2 + [4] * 2 + [5] * 5 + [6] * 2
"""The place each of the 30 albert-B transcripts names (the 9th names place 0 again)."""


def _albert_building(tmp_path, step30_path):
    """A SpCoDataset folder of the 30 albert-B transcripts at made-up positions: seven places
    4 m apart on a grid, each utterance 0.1 m further along (no stream)."""
    data = tmp_path / "building"
    data.mkdir()
    (data / "Data_position_Xt.csv").write_text("".join(
        f"{4.0 * (k % 3)},{4.0 * (k // 3) + 0.1 * j}\n" for j, k in enumerate(PLACES)))
    (data / "Data_words_jp.csv").write_bytes((step30_path / "reference.txt").read_bytes())
    (data / "Correct_categorize_Ct.csv").write_text("".join(f"{k}\n" for k in PLACES))
    (data / "Correct_place_names_list_jp.csv").write_text(
        "kyouyuuseki\nkyuukeijo\nroboqtookiba\nikidomari\nmiitiNgusupeisu\n"
        "kyouiNkeNkyuushitsu\npuriNtaabeya\n")
    return data


def test_run_learns_from_a_datasets_real_lattices(tmp_path, capsys, step30_path):
    """``dataset.lattices`` in ``spcoa run``: a building given as SpCoDataset teaching files (the
    30 albert-B transcripts, labelled by the place they name, at positions made up here; no
    stream) learns from the authors' real Julius lattices, not the simulated recognizer's; its
    localization is skipped and the summary says so; the names come out; a folder of another
    length is refused."""
    lattices = step30_path / "fst_gmm"
    data = _albert_building(tmp_path, step30_path)
    config = tmp_path / "run.toml"
    config.write_text(RUN_LATTICES.format(out=tmp_path / "out", data=data, lattices=lattices))
    code, printed = _run(capsys, "run", str(config), "--quiet", "--json")
    assert code == 0, printed
    summary = printed["summary"]
    assert set(summary) >= {"lattice/spcoa", "bos/spcoa", "names"}
    assert "mcl_baseline" not in summary and "loc_error_m" not in summary["lattice/spcoa"]
    assert summary["notes"] and "localization skipped" in summary["notes"][0]
    lines = [json.loads(s) for s in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    assert [r["condition"] for r in lines] == ["lattice/spcoa", "bos/spcoa"]
    # bos words are the syllables of each lattice's best path: its PAR is that of Julius's real
    # 1-best against the transcripts
    reference = [sentence_to_words(t) for t in load_spcodataset(data).sentences]
    best = [[(s,) for s in best_path(lat)] for lat in read_lattice_dir(lattices)]
    assert lines[1]["PAR_sentence"] == pytest.approx(float(par_batch(reference, best).mean()),
                                                     abs=1e-6)
    assert all(isinstance(n["romaji"], str) for n in summary["names"]["lattice/spcoa"].values())
    # a rerun resumes: nothing left to do, the same summary
    code, again = _run(capsys, "run", str(config), "--quiet", "--json")
    assert code == 0 and again["summary"] == summary
    # no stream to smooth teaching positions on
    code, err = _run(capsys, "run", str(config), "--set", "teaching.positions=smoother",
                     "--set", f"experiment.out={tmp_path / 'o1'}", "--quiet")
    assert code == 2 and "no stream_data/ and map" in err and "teaching.positions" in err
    # 29 lines of teaching for 30 lattices
    for name in ("Data_position_Xt.csv", "Data_words_jp.csv", "Correct_categorize_Ct.csv"):
        path = data / name
        path.write_bytes(b"".join(path.read_bytes().splitlines(True)[:29]))
    code, err = _run(capsys, "run", str(config), "--set", f"experiment.out={tmp_path / 'o2'}",
                     "--quiet")
    assert code == 2 and "30 lattices for the dataset's 29 utterances" in err
    assert "fst_gmm" in err

