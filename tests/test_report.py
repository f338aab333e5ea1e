"""The rendered report of small synthetic studies with a built-in effect."""

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from synth import write_results

from tamerbench import cli
from tamerbench.report.render import build_report

PNG = b"\x89PNG\r\n\x1a\n"
MANIFEST = dict(study="synth", study_text='[study]\nname = "synth"\n', study_hash="abc123",
                package_version="0.1.0", git_commit="deadbeef", started="2024-01-01T00:00:00",
                finished="2024-01-01T00:01:00", backend="serial")


def _conditions(techniques, betas, mistakes):
    """(condition, technique, beta, trainer_mistake_prob or NaN)."""
    base = [(t, 0.0) for t in techniques] + [("action_biasing", b) for b in betas]
    for tech, beta in base:
        label = tech if beta == 0.0 else f"{tech} b={beta:g}"
        if tech == "sarsa" or mistakes is None:
            yield label, tech, beta, np.nan
        else:
            yield from ((f"{label} m={m:g}", tech, beta, m) for m in mistakes)


def synth(tasks=("mountain_car",), betas=(1.0, 2.0), runs=6, episodes=30, mistakes=None,
          techniques=("sarsa", "tamer"), seed=0):
    """Episode frame: baselines + action biasing per beta; action biasing is clearly better."""
    rng = np.random.default_rng(seed)
    frames = []
    for task in tasks:
        for cond, tech, beta, mistake in _conditions(techniques, betas, mistakes):
            lift = {"sarsa": 0.0, "tamer": 5.0}.get(tech, 20.0 + 5.0 * beta)
            lift *= 1.0 - np.nan_to_num(mistake)
            for r in range(runs):
                ep = np.arange(1, episodes + 1)
                frames.append(pd.DataFrame(dict(
                    study="synth", condition=cond, run_id=f"{task}-{cond}-{r}".replace(" ", ""),
                    seed=r, replicate=r, task=task, variant="rl-library", technique=tech,
                    mode="sequential", beta=beta, cs=0.0,
                    trainer="none" if tech == "sarsa" else "oracle", train_start=1,
                    train_episodes=0, episode=ep, trainer_mistake_prob=mistake,
                    reward=-200.0 + 3.0 * ep + lift + rng.normal(0, 5, episodes), steps=100,
                    feedback_events=0, training=False, mean_beta=beta)))
    frame = pd.concat(frames, ignore_index=True)
    return frame if mistakes else frame.drop(columns="trainer_mistake_prob")


INTERVAL_FIGURES = ("intervals_", "poi_", "profiles_")


def _figs(folder: Path) -> list[Path]:
    """The figure files other than the interval-estimate figures (tested in test_intervals)."""
    return sorted(p for p in folder.glob("*.png") if not p.name.startswith(INTERVAL_FIGURES))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    build_report(synth(), MANIFEST, out)
    return out, (out / "report.md").read_text(), (out / "report.html").read_text()


def test_report_tables_have_their_headers_and_condition_rows(report):
    _, md, _ = report
    assert "### Per-condition results" in md
    assert "| condition | technique | beta | trainer | runs | mean reward over the run (95% CI) " \
           "| end-run reward (last 10 episodes) (95% CI) |" in md
    for cond in ("sarsa", "tamer", "action_biasing b=1", "action_biasing b=2"):
        assert f"| {cond} | " in md
    assert "#### mean reward over the run: conditions vs baseline 'sarsa'" in md
    assert "#### end-run reward (last 10 episodes): conditions vs baseline 'tamer'" in md
    # a beta grid against a baseline is an exploratory family: BH, and every result says
    # better or worse
    assert "| p (BH) | result | Hedges' g | A12 (95% bootstrap CI) |" in md
    assert ("exploratory grid, Benjamini-Hochberg. Significantly better than 'tamer': "
            "action_biasing b=1, action_biasing b=2. Significantly worse than 'tamer': none."
            in md)
    assert "| better |" in md and "significant (Holm)" not in md


def test_full_success_power_note_and_provenance(report):
    _, md, _ = report
    full = md.split("### Full success")[1].split("###")[0]
    # the synthetic conditions share replicates 0..5: paired tests (common random numbers)
    assert "| action_biasing b=1 | <0.001 | <0.001 | <0.001 | <0.001 | paired t | yes |" in full
    assert "Power note" in md and "n = 6: d >= 1.80" in md
    assert md.index("## Study file and provenance") > md.index("### Full success")
    assert 'name = "synth"' in md and "| git_commit | deadbeef |" in md


def test_figures_are_written_and_embedded(report):
    out, md, page = report
    names = sorted(p.name for p in _figs(out / "figures"))
    assert names == ["curves_mountain_car.png", "scores_mountain_car.png",
                     "sensitivity_beta_mountain_car.png"]
    for name in names:
        data = (out / "figures" / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 1000
        assert f"(figures/{name})" in md
    n_png = len(list((out / "figures").glob("*.png")))  # interval figures included
    assert page.count('src="data:image/png;base64,') == n_png
    assert page.count("<img ") == n_png
    assert not list(out.rglob("*.tmp"))


def test_no_beta_plot_without_a_beta_sweep_and_no_full_success_without_tamer(tmp_path):
    build_report(synth(betas=(1.0,), techniques=("sarsa",)), MANIFEST, tmp_path)
    md = (tmp_path / "report.md").read_text()
    assert sorted(p.name for p in _figs(tmp_path / "figures")) == [
        "curves_mountain_car.png", "scores_mountain_car.png"]
    assert "Sensitivity" not in md and "### Full success" not in md
    assert "conditions vs baseline 'sarsa'" in md and "vs baseline 'tamer'" not in md


def test_a_report_over_an_earlier_one_leaves_only_its_own_figures(tmp_path):
    """A report with a β sweep, then one without, into one folder: figures/ then holds
    exactly the second report's figures (the sweep's figure is gone), and files that are
    not PNGs, and subfolders, are left alone."""
    build_report(synth(betas=(1.0, 2.0), runs=3, episodes=10), MANIFEST, tmp_path)
    figs = tmp_path / "figures"
    first = {p.name for p in figs.glob("*.png")}
    assert "sensitivity_beta_mountain_car.png" in first
    (figs / "notes.txt").write_text("mine")
    (figs / "kept").mkdir()
    (figs / "kept" / "old.png").write_bytes(PNG)
    build_report(synth(betas=(1.0,), runs=3, episodes=10), MANIFEST, tmp_path)
    md = (tmp_path / "report.md").read_text()
    linked = set(re.findall(r"\(figures/([^)]+\.png)\)", md))
    assert {p.name for p in figs.glob("*.png")} == linked
    assert "sensitivity_beta_mountain_car.png" not in linked and first - linked
    assert (figs / "notes.txt").read_text() == "mine" and (figs / "kept" / "old.png").exists()


def test_two_tasks_se_band_and_trainer_robustness(tmp_path):
    frame = synth(tasks=("mountain_car", "cart_pole"), betas=(1.0,), runs=6, mistakes=(0.0, 0.3))
    build_report(frame, MANIFEST, tmp_path, band="se")
    md = (tmp_path / "report.md").read_text()
    names = {p.name for p in _figs(tmp_path / "figures")}
    assert names == {"curves_mountain_car.png", "curves_cart_pole.png",
                     "scores_mountain_car.png", "scores_cart_pole.png",
                     "robust_trainer_mistake_prob_mountain_car.png",
                     "robust_trainer_mistake_prob_cart_pole.png"}
    assert "## Task: cart_pole" in md and "end-run reward (last 5 episodes) (95% CI)" in md
    assert "band ±1 SE" in md and "band 95% CI" not in md


def test_cli_report_writes_the_default_folder(tmp_path, monkeypatch):
    study = write_results(tmp_path, synth(betas=(1.0,), runs=3, episodes=12), MANIFEST)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["report", str(study)]) == 0
    out = tmp_path / "reports" / "synth"
    md = (out / "report.md").read_text()
    assert "| run_ids | 9 item(s) |" in md and "### Execution sessions" in md
    assert "data:image/png;base64," in (out / "report.html").read_text()


def test_cli_report_on_an_empty_folder_is_a_one_line_user_error(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(tmp_path / "nothing") in err


def test_mixed_modes_give_one_curve_figure_per_mode_and_a_cs_plot(tmp_path):
    seq = synth(betas=(1.0,), runs=3, episodes=10)
    sim = synth(betas=(1.0, 2.0), techniques=(), runs=3, episodes=10, seed=1)
    sim = sim.assign(technique="control_sharing", mode="simultaneous", cs=sim["beta"], beta=0.0,
                     condition="cs " + sim["condition"], run_id="sim" + sim["run_id"])
    build_report(pd.concat([seq, sim]), MANIFEST, tmp_path)
    names = {p.name for p in _figs(tmp_path / "figures")}
    assert names == {"curves_mountain_car_sequential.png", "curves_mountain_car_simultaneous.png",
                     "scores_mountain_car.png", "sensitivity_cs_mountain_car.png"}


def _sim_frame():
    """Two simultaneous conditions, 3 runs x 6 episodes; training from 1 or from 3 (n = 2)."""
    rows = []
    for cond, start, base in (("ab start", 1, 0.0), ("ab later", 3, 10.0)):
        for r in range(3):
            for ep in range(1, 7):
                rows.append(dict(study="s", condition=cond, run_id=f"{cond}-{r}", seed=r,
                                 replicate=r, task="mountain_car", variant="rl-library",
                                 technique="action_biasing", mode="simultaneous", beta=0.0,
                                 cs=100.0, trainer="ideal", train_start=start,
                                 train_episodes=2, episode=ep, reward=base + ep + r,
                                 steps=10, feedback_events=0, training=False, mean_beta=0.0))
    return pd.DataFrame(rows)


def test_prior_learning_windows_are_hand_computable():
    from tamerbench.report.claims import prior_learning

    table = prior_learning(_sim_frame())
    assert len(table) == 1
    row = table.iloc[0]
    assert row["window"] == 4
    # from start: episodes 1..4 -> run r mean = 2.5 + r; later: episodes 3..6 -> 14.5 + r
    assert row["mean_start"] == pytest.approx(3.5)
    assert row["mean_later"] == pytest.approx(15.5)
    assert row["diff"] == pytest.approx(12.0)


# --- reduced copies of the shipped studies, run for real and loaded from their files ------

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def _run_reduced(root: Path, name: str, subs: dict[str, str], extra: str = "") -> Path:
    """Run a reduced copy of ``studies/<name>.toml`` (serial backend) under ``root``."""
    from tamerbench.harness.execute import run_study
    from tamerbench.harness.study import load_study

    text = (STUDIES / f"{name}.toml").read_text()
    for pattern, repl in subs.items():
        text = re.sub(pattern, repl, text, flags=re.M)
    path = root / f"{name}.toml"
    path.write_text(text + extra)
    return run_study(load_study(path), root / "results", backend="serial", progress=False)


@pytest.fixture(scope="module")
def robustness(tmp_path_factory):
    root = tmp_path_factory.mktemp("robust")
    subs = {r"^runs = \d+": "runs = 2", r"^episodes = \d+": "episodes = 6",
            r"^train_episodes = \d+": "train_episodes = 2"}
    src = _run_reduced(root, "robustness-mistakes", subs)
    return src, root / "report"


@pytest.mark.slow
def test_robustness_figure_is_drawn_for_the_shipped_robustness_study(robustness):
    from tamerbench.report import claims
    from tamerbench.report.render import context, load_results

    src, out = robustness
    assert cli.main(["report", str(src), "--out", str(out)]) == 0
    assert (out / "figures" / "robust_trainer_mistake_mountain_car.png").is_file()
    episodes, manifests, _ = load_results([src])
    runs = context(episodes, manifests[0]).runs
    assert runs["trainer_mistake"].dtype == float  # numeric whatever the store's dtype
    assert claims.robustness_axes(runs) == ["trainer_mistake"]
    sarsa = runs[runs["technique"] == "sarsa"]  # no trainer runs, but its resolved preset is
    assert len(sarsa) == 2 and sarsa["trainer_mistake"].notna().all()  # recorded (run identity)


@pytest.mark.slow
def test_no_robustness_figure_for_a_trainer_field_that_only_the_preset_sets(tmp_path):
    """sim-cp-cause-ab varies the preset (typical, expert-cp, ideal), so every resolved
    trainer field differs between the preset facets but none varies within one: no
    robustness figure (it would be empty panels), while c_s, swept within each, is drawn."""
    from tamerbench.report import claims
    from tamerbench.report.render import context, load_results

    subs = {r"^runs = \d+": "runs = 1", r"^episodes = \d+": "episodes = 4",
            r"^train_episodes = \d+": "train_episodes = 2"}
    src = _run_reduced(tmp_path, "sim-cp-cause-ab", subs)
    out = tmp_path / "report"
    assert cli.main(["report", str(src), "--out", str(out)]) == 0
    episodes, manifests, _ = load_results([src])
    assert "trainer_attend" in claims.robustness_axes(context(episodes, manifests[0]).runs)
    figs = {p.name for p in (out / "figures").iterdir()}
    assert not any(f.startswith("robust_trainer_") for f in figs), sorted(figs)
    assert "sensitivity_cs_cart_pole.png" in figs


SIM_EXTRA = """
[[conditions]]
technique = "action_biasing"
cs = 50.0
train_start = 1
train_episodes = 16

[[conditions]]
technique = "action_biasing"
cs = 50.0
train_start = 21
train_episodes = 12
"""


@pytest.fixture(scope="module")
def simultaneous(tmp_path_factory):
    """paper-sim-mc with 2 runs of 34 episodes and action biasing also at c_s = 50."""
    root = tmp_path_factory.mktemp("sim")
    src = _run_reduced(root, "paper-sim-mc", {r"^runs = \d+": "runs = 2",
                                              r"^episodes = \d+": "episodes = 34"}, SIM_EXTRA)
    out = root / "report"
    assert cli.main(["report", str(src), "--out", str(out)]) == 0
    return src, out


@pytest.mark.slow
def test_prior_learning_pairs_only_conditions_equal_but_for_the_window(simultaneous):
    from tamerbench.report import claims
    from tamerbench.report.render import context, load_results

    src, out = simultaneous
    episodes, manifests, _ = load_results([src])
    runs = context(episodes, manifests[0]).runs
    cs = runs.drop_duplicates("condition").set_index("condition")["cs"]
    pairs = claims.prior_pairs(runs)
    assert len(pairs) == 3  # AB at c_s 100, AB at c_s 50, CS at c_s 2; never across c_s
    assert all(cs[a] == cs[b] for a, b in pairs)
    table = claims.prior_learning(episodes, runs)
    assert sorted(table["window"]) == [14, 14, 14]  # m - n = 34 - 20
    md = (out / "report.md").read_text()
    assert md.count("| action_biasing | typical |") == 2
    assert (out / "figures" / "prior_mountain_car.png").is_file()


@pytest.mark.slow
def test_trainer_diagnostics_match_the_run_files(simultaneous):
    from tamerbench.harness import results
    from tamerbench.report import stats

    src, out = simultaneous
    loaded = results.load(src)
    frames = [f for _, f in loaded.groupby("run_id")]
    cond = "control_sharing cs=2.0 train_start=21 train_episodes=12"
    mine = [f for f in frames if f["condition"].iloc[0] == cond]
    assert len(mine) == 2
    per_run = [f.loc[f["training"], "presses"].sum() / f["training"].sum() for f in mine]
    table = stats.trainer_diagnostics(pd.concat(frames)).set_index("condition")
    assert table.loc[cond, "recorded training episodes"] == 12
    cell = table.loc[cond, "presses / training episode"]
    assert cell.startswith(f"{np.mean(per_run):.3g}")
    agree = [f.sort_values("episode")["oracle_agreement"].iloc[-1] for f in mine]
    assert table.loc[cond, "oracle agreement at the end"].startswith(f"{np.mean(agree):.3g}")
    md = (out / "report.md").read_text()
    assert "### Trainer diagnostics" in md and f"| {cond} | simultaneous | 2 |" in md


def _ids_and_links(page: str) -> tuple[set[str], list[str]]:
    return set(re.findall(r'id="([^"]+)"', page)), re.findall(r'href="#([^"]+)"', page)


def test_html_page_has_contents_viewport_links_and_collapsible_parts(report):
    out, md, page = report
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in page
    ids, links = _ids_and_links(page)
    assert links and set(links) <= ids and len(links) == len(set(links))
    for name in re.findall(r'<a href="figures/([^"]+)"><img ', page):
        assert (out / "figures" / name).is_file()
    n_png = len(list((out / "figures").glob("*.png")))  # interval figures included
    assert n_png >= 3 and page.count("<a href=\"figures/") == page.count("<img ") == n_png
    assert "<details><summary>the study file of synth (show)</summary><pre>" in page
    assert page.count('<div class="scroll"><table') == page.count("<table")
    toc = md.split("Contents:")[1].split("## Methods")[0]
    assert "- [Methods](#methods)" in toc
    assert "  - [Per-condition results](#per-condition-results)" in toc


def test_long_tables_collapse(tmp_path):
    build_report(synth(betas=tuple(float(b) for b in range(1, 16)), runs=3, episodes=8),
                 MANIFEST, tmp_path)
    page = (tmp_path / "report.html").read_text()
    assert "<details><summary>per-condition results: 17 rows (show)</summary>" in page


def test_several_results_folders_make_one_report(tmp_path, monkeypatch):
    a = write_results(tmp_path / "a", synth(betas=(1.0,), runs=3, episodes=12), MANIFEST)
    other = synth(betas=(2.0,), runs=3, episodes=12, seed=1).assign(study="synth2")
    other["run_id"] = "b" + other["run_id"]
    b = write_results(tmp_path / "b", other, MANIFEST)
    manifest = json.loads((b / "manifest.json").read_text())
    (b / "manifest.json").write_text(json.dumps(dict(manifest, study="synth2")))
    monkeypatch.chdir(tmp_path)
    assert cli.main(["report", str(a), str(b)]) == 2  # several folders need --out
    assert cli.main(["report", str(a), str(b), "--out", "combined"]) == 0
    md = (tmp_path / "combined" / "report.md").read_text()
    assert md.startswith("# tamerbench report: synth + synth2")
    assert "## synth, mountain_car" in md and "## synth2, mountain_car" in md
    assert "| action_biasing b=2 | " in md.split("## synth2, mountain_car")[1]
    first = md.split("## synth, mountain_car")[1].split("## synth2, mountain_car")[0]
    assert "| action_biasing b=2 | " not in first  # study sections hold their own conditions
    assert cli.main(["report", str(a), str(a), "--out", "x"]) == 2


PAGE_CHECKS = """() => {
  const imgs = [...document.images].map(i => [i.complete, i.naturalWidth]);
  const links = [...document.querySelectorAll('a[href^="#"]')].map(a => a.getAttribute('href'));
  const missing = links.filter(h => !document.getElementById(decodeURIComponent(h.slice(1))));
  const body = document.body.getBoundingClientRect().right;
  const wide = [...document.querySelectorAll('table')].filter(t => {
    const box = t.closest('.scroll');
    const shown = t.closest('details') === null || t.closest('details').open;
    return shown && (box === null ? t.getBoundingClientRect().right > body + 1
                                  : box.getBoundingClientRect().right > body + 1);
  }).length;
  const overflow = document.documentElement.scrollWidth > window.innerWidth + 1;
  return {imgs, links: links.length, missing, wide, overflow};
}"""


def _check_page(page, html_file: Path, width: int) -> dict:
    page.set_viewport_size({"width": width, "height": 900})
    page.goto(html_file.as_uri())
    page.evaluate("() => document.querySelectorAll('details').forEach(d => d.open = true)")
    return page.evaluate(PAGE_CHECKS)


def _browser_checks(html_file: Path) -> None:
    from tests.browser import browser_page

    with browser_page() as page:
        for width in (400, 1400):
            got = _check_page(page, html_file, width)
            assert got["imgs"] and all(ok and w > 0 for ok, w in got["imgs"]), got["imgs"]
            assert got["links"] > 3 and got["missing"] == []
            assert got["wide"] == 0, f"{got['wide']} table(s) wider than the page at {width} px"
            assert not got["overflow"], f"the page scrolls sideways at {width} px"
        assert page.console_errors == []


def test_report_page_in_a_real_browser(report):
    out, _, _ = report
    _browser_checks(out / "report.html")


@pytest.mark.slow
def test_report_page_of_a_shipped_study_in_a_real_browser(simultaneous):
    _, out = simultaneous
    _browser_checks(out / "report.html")


def test_provenance_names_rays_session_not_the_machines_path(tmp_path):
    """The execution-sessions table names Ray's session folder, not its path on this machine."""
    manifest = dict(MANIFEST, sessions=[dict(
        started="2024-01-01T00:00:00", status="complete", backend="ray",
        ray_session_dir="/tmp/ray/session_2024-01-01_00-00-00_000000_1", failures=[])])
    build_report(synth(), manifest, tmp_path / "r", workers=0)
    md = (tmp_path / "r" / "report.md").read_text()
    table = md.split("### Execution sessions")[1].split("###")[0]
    assert "| session_2024-01-01_00-00-00_000000_1 |" in table
    assert "/tmp/ray" not in md


def test_beta_sensitivity_has_a_panel_per_trainer_level_never_pooling_two(tmp_path):
    """A study crossing a trainer field (here the mistake probability, one preset) with a β
    grid: the β-sensitivity figure draws one panel per trainer level, each with that level's
    TAMER-only line, and SARSA-only in every panel; the trainer field's own robustness
    figure has one panel. Read back from files."""
    from tamerbench.report import render
    from tamerbench.results import load

    frame = synth(betas=(1.0, 2.0), runs=4, episodes=12, mistakes=(0.0, 0.4))
    loaded = load(write_results(tmp_path, frame, MANIFEST))
    runs = render.context(loaded, MANIFEST).runs
    by_beta = render._sweep_facet(runs, "beta")
    want = {"sarsa": {""}, "tamer": {"mistake_prob=0", "mistake_prob=0.4"},
            "action_biasing": {"mistake_prob=0", "mistake_prob=0.4"}}
    assert {t: set(by_beta[runs["technique"] == t]) for t in want} == want
    # within one panel a β line holds one trainer level only
    ab = runs[runs["technique"] == "action_biasing"].assign(facet=by_beta)
    assert (ab.groupby(["facet", "beta"])["trainer_mistake_prob"].nunique() == 1).all()
    assert set(render._sweep_facet(runs, "trainer_mistake_prob")) == {""}
    build_report(loaded, MANIFEST, tmp_path / "r", workers=0)
    md = (tmp_path / "r" / "report.md").read_text()
    assert "metrics against beta per trainer" in md
    assert "metrics against trainer_mistake_prob per trainer" not in md


def test_learning_curve_panels_split_by_trainer_level_when_a_technique_crowds_one(tmp_path):
    """Four β x two trainer levels put eight action-biasing lines in one panel: the panels
    split by level, each with its own TAMER-only and SARSA-only, none over the line limit."""
    from tamerbench.report import claims, render
    from tamerbench.results import load

    frame = synth(betas=(1.0, 2.0, 3.0, 4.0), runs=3, episodes=12, mistakes=(0.0, 0.4))
    runs = render.context(load(write_results(tmp_path, frame, MANIFEST)), MANIFEST).runs
    levels = dict(zip(runs["condition"], render._sweep_facet(runs), strict=True))
    panels = render._panels(claims.conditions(runs), False, levels)
    assert [p.title for p in panels] == ["action_biasing, mistake_prob=0",
                                         "action_biasing, mistake_prob=0.4"]
    for p, m in zip(panels, ("m=0", "m=0.4"), strict=True):
        assert len(p.conditions) == 6 <= render.MAX_LINES + 1
        assert {c for c in p.conditions if c.startswith("action")} == \
            {f"action_biasing b={b} {m}" for b in (1, 2, 3, 4)}
        assert "sarsa" in p.conditions and f"tamer {m}" in p.conditions
    # without the levels (or with few lines) the panels are as before
    assert [p.title for p in render._panels(claims.conditions(runs), False)] == \
        ["action_biasing", "tamer"]


@pytest.mark.parametrize("label", [
    "b=1", "trainer.attend=0.15 cs=200.0 train_start=26 train_episodes=8"])
def test_curve_legends_stay_within_their_panel_pair(label):
    """Two legend columns only where the labels fit: a legend never runs into the next panel."""
    from tamerbench.report import figures

    conds = [f"action_biasing {label} {i}" for i in range(5)] + ["sarsa"]
    ep = np.arange(1, 61)
    summary = pd.concat([pd.DataFrame(dict(condition=c, episode=ep, mean=-100.0 + ep,
                                           low=-110.0 + ep, high=-90.0 + ep)) for c in conds])
    styles = figures.line_styles(pd.DataFrame(dict(condition=conds,
                                                   technique=["action_biasing"] * 5 + ["sarsa"])),
                                 ["sarsa"])
    panels = [figures.Panel("action_biasing", tuple(conds)), figures.Panel("tamer", ("sarsa",))]
    fig = figures.learning_curves(figures.Curves(summary, panels, styles, {}, 30, "95% CI"), "t")
    fig.canvas.draw()
    legend = fig.axes[0].get_legend()
    width = legend.get_window_extent(fig.canvas.get_renderer()).width / fig.dpi
    assert width <= 6.6  # one panel pair (whole run and zoom) is 6.6 inches wide
