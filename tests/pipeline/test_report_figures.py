"""pipeline.report: the paper's figures with the paper's hinge and the corrected one, side by side."""

from pipeline import report


def test_figures_are_run_with_both_hinges_and_compared(tmp_path):
    item = report.FigureItem("Fig. test", "k_b ~ 13.5", "params", lambda ds: f"k_b = {float(ds['k_b'].values):.4g}")
    rows = report.build_figures([item], runs_root=tmp_path / "runs", n_workers=0, progress=False)
    (cell_paper, cell_default), = [r["cells"] for r in rows]
    assert cell_paper[0] == "k_b = 13.48" and cell_default[0] == "k_b = 13.24"  # Eq. k printed / corrected
    md = report.render_figures(rows, relative_to=tmp_path)
    line = next(x for x in md.splitlines() if x.startswith("| Fig. test"))
    assert "**yes**" in line and line.count("`runs/params/report/") == 2
    # every registered figure names a scene that exists
    from pipeline import scenes

    assert {it.scene for it in report.FIGURES} <= set(scenes.available())
