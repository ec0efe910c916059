"""``spcoa run`` with ``[learning] online = true`` on the albert-B building's real lattices (a
file of its own, so that the suite's workers share the long end-to-end runs)."""

import json

from test_dataset_cli import RUN_LATTICES, _albert_building, _run


def test_run_learns_online_from_a_datasets_real_lattices(tmp_path, capsys, step30_path):
    """``learning.online = true`` in ``spcoa run``: the building's real lattices segmented one
    utterance at a time and its concepts learned through the particle filter; the resolved
    config records the settings, and the names come out. Online lattice words are far below
    batch learning here (ARI_C 0.49 at 30 particles); the bar catches the collapse that
    syllable features online bring (2 concepts for 7 places, ARI_C 0.22: docs/log.md)."""
    data = _albert_building(tmp_path, step30_path)
    config = tmp_path / "run.toml"
    config.write_text(RUN_LATTICES.format(out=tmp_path / "out", data=data,
                                          lattices=step30_path / "fst_gmm")
                      + "[learning]\nonline = true\nparticles = 30\n")
    code, printed = _run(capsys, "run", str(config), "--set", 'speech.methods=["lattice"]',
                         "--quiet", "--json")
    assert code == 0, printed
    line, = [json.loads(s) for s in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    assert line["condition"] == "lattice/spcoa" and line["ARI_C"] >= 0.4, line
    assert 0.6 <= line["PAR_sentence"] <= 0.9  # batch segmentation: 0.77 (test_online_segment)
    resolved = json.loads((tmp_path / "out" / "config.json").read_text())
    assert resolved["learning"] == {"online": True, "particles": 30, "lag": 10, "sweeps": 2,
                                    "segment_sweeps": 10, "syllable_features": False}
    assert all(isinstance(n["romaji"], str)
               for n in printed["summary"]["names"]["lattice/spcoa"].values())
