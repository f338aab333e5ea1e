"""The report's fast paths give the same numbers and pages as the direct computations.

No timing is asserted: these tests pin what the speed-ups must not change (figures drawn
in a worker process, bootstraps by cumulative counts, the run frame without a full sort,
one process writing several reports).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from synth import write_results
from test_report import MANIFEST, synth

from tamerbench import cli
from tamerbench.report import intervals as iv
from tamerbench.report import render, stats


def test_figures_drawn_by_a_worker_process_give_the_same_report() -> None:
    frame = synth(betas=(1.0, 2.0), runs=4, episodes=12)
    alone = render.render(frame, MANIFEST, workers=0)
    beside = render.render(frame, MANIFEST, workers=1)
    assert list(alone.figures) == list(beside.figures) and len(alone.figures) >= 6
    assert all(alone.figures[k] == beside.figures[k] for k in alone.figures)
    assert alone.markdown() == beside.markdown()
    assert alone.html_page("t") == beside.html_page("t")
    assert beside.html_page("t").count("data:image/png;base64,") == len(beside.figures)


def _counts(idx: np.ndarray, n: int) -> np.ndarray:
    return np.stack([np.bincount(row, minlength=n) for row in idx]).astype(float)


@pytest.mark.parametrize("seed", range(4))
def test_a12_bootstrap_equals_c_w_d_of_each_resample(seed: int) -> None:
    """A12 of a resample = counts of a x win matrix x counts of b / (n1 n2), ties 1/2."""
    rng = np.random.default_rng(seed)
    a, b = rng.integers(0, 6, 9).astype(float), rng.integers(0, 6, 7).astype(float)  # ties
    draws = np.random.default_rng(10 + seed)
    ia, ib = draws.integers(0, a.size, (300, a.size)), draws.integers(0, b.size, (300, b.size))
    wins = (a[:, None] > b[None, :]) + 0.5 * (a[:, None] == b[None, :])
    want = np.einsum("ri,ij,rj->r", _counts(ia, a.size), wins, _counts(ib, b.size)) / (
        a.size * b.size)
    got = stats.a12_bootstrap(a, b, np.random.default_rng(10 + seed), n_resamples=300)
    assert np.array_equal(got, want)


def test_poi_interval_and_profile_band_equal_the_brute_force_on_the_same_draws() -> None:
    rng = np.random.default_rng(3)
    x, y = rng.integers(0, 8, 11).astype(float), rng.integers(0, 8, 6).astype(float)
    draws = np.random.default_rng(4)
    xb = x[draws.integers(0, x.size, (400, x.size))]
    yb = y[draws.integers(0, y.size, (400, y.size))]
    poi = (xb[:, :, None] > yb[:, None, :]).mean(axis=(1, 2)) + \
        0.5 * (xb[:, :, None] == yb[:, None, :]).mean(axis=(1, 2))
    got = iv.poi_interval(x, y, np.random.default_rng(4), n_resamples=400)
    assert got.low == pytest.approx(np.percentile(poi, 2.5), abs=1e-12)
    assert got.high == pytest.approx(np.percentile(poi, 97.5), abs=1e-12)
    taus = np.linspace(-1, 9, 23)
    xb = x[np.random.default_rng(5).integers(0, x.size, (300, x.size))]
    prof = (xb[:, :, None] > taus[None, None, :]).mean(axis=1)
    low, high = iv.profile_band(x, taus, np.random.default_rng(5), 300)
    assert np.array_equal(low, np.percentile(prof, 2.5, axis=0))
    assert np.array_equal(high, np.percentile(prof, 97.5, axis=0))


def test_interval_estimates_equal_each_estimator_on_the_shared_resamples() -> None:
    rng = np.random.default_rng(0)
    runs = pd.DataFrame(dict(condition=np.repeat(["a", "b"], [9, 6]),
                             mean_reward=rng.normal(size=15), end_reward=rng.normal(size=15)))
    out = iv.interval_estimates(runs, ["condition"], np.random.default_rng(7), n_resamples=500)
    draws = np.random.default_rng(7)
    for cond, g in runs.groupby("condition"):
        idx = iv.bootstrap_indices(np.zeros(len(g)), draws, 500)  # one matrix per group
        for metric in ("mean_reward", "end_reward"):
            x = g[metric].to_numpy()
            for name, fn in iv.ESTIMATORS.items():
                boot = fn(x[idx], axis=1)
                row = out[(out.condition == cond) & (out.metric == metric)
                          & (out.estimator == name)].iloc[0]
                assert row.estimate == pytest.approx(fn(x))
                assert row.low == pytest.approx(np.percentile(boot, 2.5), abs=1e-12)
                assert row.high == pytest.approx(np.percentile(boot, 97.5), abs=1e-12)


def test_run_frame_does_not_depend_on_the_episode_rows_order() -> None:
    frame = synth(betas=(1.0,), runs=3, episodes=9)
    frame.loc[frame["episode"] <= 2, "training"] = True  # sequential phase 1: not counted
    want = stats.per_run_metrics(frame, end_window=3)
    shuffled = frame.sample(frac=1.0, random_state=0)
    pd.testing.assert_frame_equal(stats.per_run_metrics(shuffled, end_window=3), want)
    counted = frame[~frame["training"]]
    by_run = counted.groupby("run_id")["reward"]
    assert want["run_id"].tolist() == sorted(by_run.groups)
    assert np.allclose(want["mean_reward"], by_run.mean().to_numpy())
    assert np.allclose(want["end_reward"], by_run.apply(lambda r: r.iloc[-3:].mean()))
    assert (want["episodes"] == 7).all()


def test_each_writes_one_report_per_folder_like_separate_commands(tmp_path, monkeypatch) -> None:
    a = write_results(tmp_path / "a", synth(betas=(1.0,), runs=3, episodes=12), MANIFEST)
    other = synth(betas=(2.0,), runs=3, episodes=12, seed=1).assign(study="synth2")
    b = write_results(tmp_path / "b", other, MANIFEST)
    manifest = json.loads((b / "manifest.json").read_text())
    (b / "manifest.json").write_text(json.dumps(dict(manifest, study="synth2")))
    monkeypatch.chdir(tmp_path)
    assert cli.main(["report", str(a), str(b), "--each", "--out", "each"]) == 0
    assert cli.main(["report", str(b), "--out", "alone"]) == 0
    for name in ("report.md", "report.html"):
        assert (tmp_path / "each" / "synth2" / name).read_bytes() == \
            (tmp_path / "alone" / name).read_bytes()
    md = (tmp_path / "each" / "synth" / "report.md").read_text()
    assert md.startswith("# tamerbench report: synth\n")
    assert cli.main(["report", str(a), "--each"]) == 0
    assert (tmp_path / "reports" / "synth" / "report.html").is_file()


def test_each_writes_the_reports_before_a_folder_that_fails(tmp_path, monkeypatch) -> None:
    a = write_results(tmp_path / "a", synth(betas=(1.0,), runs=3, episodes=12), MANIFEST)
    (tmp_path / "empty").mkdir()
    monkeypatch.chdir(tmp_path)
    assert cli.main(["report", str(a), "empty", "--each", "--out", "each"]) == 2
    assert (tmp_path / "each" / "synth" / "report.html").is_file()  # written before the error
    assert cli.main(["report", str(a), "--out", "alone"]) == 0
    assert (tmp_path / "each" / "synth" / "report.md").read_bytes() == \
        (tmp_path / "alone" / "report.md").read_bytes()


def test_each_writes_the_report_before_one_whose_statistics_fail(tmp_path, monkeypatch) -> None:
    """The next report's statistics run before the report before is written; if they fail,
    that report is still written, and the error is the command's."""
    a = write_results(tmp_path / "a", synth(betas=(1.0,), runs=3, episodes=12), MANIFEST)
    other = synth(betas=(2.0,), runs=3, episodes=12, seed=1).assign(study="synth2")
    b = write_results(tmp_path / "b", other, MANIFEST)
    manifest = json.loads((b / "manifest.json").read_text())
    (b / "manifest.json").write_text(json.dumps(dict(manifest, study="synth2")))
    start = render._start

    def failing(episodes, manifest, *args, **kwargs):  # noqa: ANN001, ANN202
        if manifest.get("study") == "synth2":
            raise RuntimeError("statistics failed")
        return start(episodes, manifest, *args, **kwargs)

    monkeypatch.setattr(render, "_start", failing)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RuntimeError, match="statistics failed"):
        cli.main(["report", str(a), str(b), "--each", "--out", "each"])
    assert (tmp_path / "each" / "synth" / "report.html").is_file()
    assert not (tmp_path / "each" / "synth2").exists()


def _square(side: float):  # noqa: ANN202 - a matplotlib Figure
    from tamerbench.report import figures

    fig = figures._figure(side, side, layout=None)
    fig.add_subplot().plot([0, side], [0, 1])
    return fig


@pytest.mark.parametrize("workers", [0, 1])
def test_one_painter_serves_several_docs_whose_figure_names_collide(workers) -> None:
    from tamerbench.report import figures

    painter = figures.Painter(workers)
    try:
        first, second = render.Doc(painter=painter), render.Doc(painter=painter)
        first.figure("f.png", figures.Drawing(_square, (1.0,)), "one")
        second.figure("f.png", figures.Drawing(_square, (2.0,)), "two")
        second.finish()
        first.finish()
    finally:
        painter.shutdown()
    assert first.figures["f.png"] == figures.Drawing(_square, (1.0,)).png()
    assert second.figures["f.png"] == figures.Drawing(_square, (2.0,)).png()
    assert first.figures["f.png"] != second.figures["f.png"]


@pytest.mark.parametrize("workers", [0, 1])
def test_a_figure_drawn_early_keeps_its_place_and_one_never_added_is_dropped(workers) -> None:
    from tamerbench.report import figures

    painter = figures.Painter(workers)
    try:
        doc = render.Doc(painter=painter)
        doc.draw_early("late.png", figures.Drawing(_square, (2.0,)))
        doc.draw_early("unused.png", figures.Drawing(_square, (3.0,)))
        doc.figure("first.png", figures.Drawing(_square, (1.0,)), "first")
        doc.para("between")
        doc.figure("late.png", figures.Drawing(_square, (9.0,)), "late")  # the early drawing
        doc.finish()
    finally:
        painter.shutdown()
    assert list(doc.figures) == ["first.png", "late.png"]
    assert doc.figures["late.png"] == figures.Drawing(_square, (2.0,)).png()
    page = doc.html_page("t")
    assert page.index('alt="first"') < page.index("between") < page.index('alt="late"')
    assert "unused.png" not in page and "unused.png" not in doc.markdown()
