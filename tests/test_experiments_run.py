"""``spcoa run`` end to end on a tiny SIGVerseV2 config: the result-folder contract, a kill and
resume that reproduces an uninterrupted run (resumed with one learning thread and two trials a
batch, run with two threads and one), and identical numbers on 1 and 4 devices.

Each run is a subprocess (a kill must be a real SIGINT; the device count is fixed at JAX start);
they share a persistent compilation cache so only the first pays for compiling.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

TINY = """
[experiment]
name = "tiny"
trials = 2
batch = 1
[world]
source = "dataset"
[dataset]
path = "{data}"
[teaching]
positions = "dataset"
[speech]
methods = ["bos"]
[gibbs]
chains = 4
iterations = 3
L = 10
K = 10
sampler = "blocked"   # the runner's mechanics are under test here: the model that compiles
words = "all"         # fastest (the engine's default model: test_concepts_switch.py and
hyper_prior = false   # test_dataset_cli.py)
[mcl]
particles = 32
lag = 0
max_vocab = 256
"""

pytestmark = pytest.mark.slow


def _env(tmp, devices: int = 1) -> dict:
    env = dict(os.environ)
    # a cache of this file's own (spcoa turns it on, for every program): the kill below must come
    # while the run still has work left, which the test run's warm cache could take away
    env["SPCOA_CACHE"] = str(tmp / "jax_cache")
    env["JAX_PLATFORMS"] = "cpu"
    flags = env.get("XLA_FLAGS", "")
    env["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={devices}".strip()
    return env


def _command(config: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "spcoa_jax", "run", str(config), "--out", str(out), "--json"]


_WITH_SIGINT = ("import runpy, signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
                "runpy.run_module('spcoa_jax', run_name='__main__', alter_sys=True)")


def _numbers(out: Path) -> dict:
    """(trial, condition) → the line without its wall time."""
    rows = [json.loads(l) for l in (out / "results.jsonl").read_text().splitlines()]
    keyed = {(r["trial"], r["condition"]): {k: v for k, v in r.items() if k != "seconds"}
             for r in rows}
    assert len(keyed) == len(rows), "a (trial, condition) pair was written twice"
    return keyed


@pytest.fixture(scope="module")
def tiny(tmp_path_factory, sigverse_path):
    """The uninterrupted reference run, on four (host) devices: the resumed run below, on one,
    must give its numbers, so one comparison covers both the resume and the device count."""
    tmp = tmp_path_factory.mktemp("run")
    config = tmp / "tiny.toml"
    config.write_text(TINY.format(data=sigverse_path))
    out = tmp / "uninterrupted"
    done = subprocess.run(_command(config, out), env=_env(tmp, devices=4), capture_output=True,
                          text=True, timeout=1800)
    assert done.returncode == 0, done.stderr[-3000:]
    return tmp, config, out, json.loads(done.stdout.splitlines()[-1])


def test_result_folder_contract(tiny):
    tmp, config, out, printed = tiny
    numbers = _numbers(out)
    conds = ["bos/spcoa", "bos/dpm", "mcl_baseline"]
    assert set(numbers) == {(t, c) for t in range(2) for c in conds}
    for t in range(2):
        spcoa, dpm, base = numbers[t, "bos/spcoa"], numbers[t, "bos/dpm"], numbers[t, "mcl_baseline"]
        assert set(spcoa) == {"trial", "condition", "ARI_C", "ARI_i", "PAR_sentence", "PAR_name",
                              "loc_error_m", "EAR", "names"}
        names = spcoa.pop("names")   # the concepts' names: concept → kana, romaji, p(w | C)
        assert names and all(set(n) == {"kana", "romaji", "p"} and 0 < n["p"] <= 1
                             for n in names.values())
        assert set(dpm) == {"trial", "condition", "ARI_C", "PAR_sentence"}
        assert set(base) == {"trial", "condition", "loc_error_m", "EAR"}
        assert dpm["PAR_sentence"] == spcoa["PAR_sentence"]  # one segmentation, both models
        for row in (spcoa, dpm, base):
            for k, v in row.items():
                if k not in ("trial", "condition"):
                    assert np.isfinite(v), (t, row["condition"], k)
        assert 0 <= spcoa["EAR"] <= 1 and spcoa["loc_error_m"] >= 0
        assert -1 <= spcoa["ARI_C"] <= 1 and 0 <= spcoa["PAR_sentence"] <= 1
    summary = json.loads((out / "summary.json").read_text())
    assert printed["summary"] == summary
    assert set(summary) == set(conds) | {"paired", "names"}
    first = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert summary["names"] == {"bos/spcoa": next(r["names"] for r in first
                                                  if r["trial"] == 0
                                                  and r["condition"] == "bos/spcoa")}
    claims = {(r["a"], r["b"], r["metric"]) for r in summary["paired"]}
    assert claims == {("bos/spcoa", "bos/dpm", "ARI_C"), ("bos/spcoa", "mcl_baseline", "EAR"),
                      ("bos/spcoa", "mcl_baseline", "loc_error_m")}
    ari = [numbers[t, "bos/spcoa"]["ARI_C"] for t in range(2)]
    assert summary["bos/spcoa"]["ARI_C"] == pytest.approx(
        {"mean": np.mean(ari), "std": np.std(ari), "n": 2})
    assert "| bos/spcoa |" in (out / "summary.md").read_text()
    resolved = json.loads((out / "config.json").read_text())
    assert resolved["gibbs"]["chains"] == 4 and resolved["speech"]["methods"] == ["bos"]

    art = out / "artifacts"
    with np.load(art / "map.npz") as m:
        assert m["occupancy"].ndim == 2 and m["origin"].shape == (3,) and m["resolution"].shape == ()
    trial = art / "trial000"
    with np.load(trial / "teaching.npz") as z:
        assert z["x"].shape == (90, 2) and z["labels"].shape == (90,) and z["places"].shape == (90,)
    for sub in ("bos_spcoa", "bos_dpm"):
        meta = json.loads((trial / sub / "theta.json").read_text())
        with np.load(trial / sub / "theta.npz") as th, np.load(trial / sub / "assign.npz") as a:
            assert th["log_W"].shape == (10, len(meta["vocab"]))
            assert th["mu"].shape[1:] == (2,) and th["Sigma"].shape[1:] == (2, 2)
            assert a["C"].shape == (90,) and a["i"].shape == (90,)
    with np.load(trial / "localization.npz") as loc:
        T = loc["x_true"].shape[0]
        assert set(loc.files) == {"errors_mcl_baseline", "errors_bos_spcoa", "x_true", "utter_steps"}
        assert loc["errors_bos_spcoa"].shape == (T,) and loc["utter_steps"].shape == (90,)
        assert np.mean(loc["errors_bos_spcoa"]) == pytest.approx(numbers[0, "bos/spcoa"]["loc_error_m"])
        first = int(loc["utter_steps"][0])
    with np.load(trial / "particles_bos_spcoa.npz") as p:
        assert p["before"].shape == (32, 3) and p["after"].shape == (32, 3)
        assert p["before_w"].shape == (32,) and int(p["step"]) == first
        assert np.isfinite(p["after_w"]).all() and p["x_true"].shape == (3,)


def test_kill_and_resume_on_one_device_reproduces_the_uninterrupted_run_on_four(tiny):
    tmp, config, reference, _ = tiny
    out = tmp / "resumed"
    # a harness that started us in the background (``cmd &`` in a script) left SIGINT ignored,
    # which the child would inherit, and it would then never see the interrupt; the child
    # restores Python's handler itself (a preexec_fn would fork this multithreaded process)
    command = [sys.executable, "-c", _WITH_SIGINT] + _command(config, out)[3:]
    proc = subprocess.Popen(command, env=_env(tmp), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    results = out / "results.jsonl"
    deadline = time.monotonic() + 600
    while not (results.exists() and results.read_text().count("\n") >= 1):
        assert proc.poll() is None, "the run ended before it could be interrupted"
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err[-2000:]
    partial = _numbers(out)
    assert 1 <= len(partial) < len(_numbers(reference)), "the kill came too late to test resuming"
    # resumed on one thread, two trials a batch: the numbers depend on neither
    # experiment.workers (default 2) nor experiment.batch (1 in the reference run)
    done = subprocess.run(_command(config, out) + ["--set", "experiment.workers=1",
                                                   "--set", "experiment.batch=2"],
                          env=_env(tmp), capture_output=True, text=True, timeout=1800)
    assert done.returncode == 0, done.stderr[-3000:]
    assert _numbers(out) == _numbers(reference)
    assert json.loads((out / "summary.json").read_text()) == \
        json.loads((reference / "summary.json").read_text())
    # a third run finds everything done and recomputes nothing
    again = subprocess.run(_command(config, out), env=_env(tmp), capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 0 and _numbers(out) == _numbers(reference)


def test_other_config_in_the_same_folder_is_refused(tiny):
    tmp, config, reference, _ = tiny
    done = subprocess.run(_command(config, reference) + ["--set", "gibbs.iterations=4"],
                          env=_env(tmp), capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and "gibbs.iterations" in done.stderr
