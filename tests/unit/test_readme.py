"""The README's run figures are copied from the committed reports by drive/report/readme.py, never by
hand: a report regenerated without the README, or a block edited by hand, fails here."""

from __future__ import annotations

from pathlib import Path

from drive.report import readme


def test_the_readme_blocks_match_the_committed_reports() -> None:
    assert readme.stale() == [], "run `python -m drive.report.readme` (or `make reports`)"


def test_render_replaces_only_known_blocks(tmp_path: Path) -> None:
    text = (
        "intro 1.0 V\n<!-- from: a -->\nold\n<!-- end: a -->\nmiddle\n"
        "<!-- from: zz -->\nkept\n<!-- end: zz -->\n"
    )
    new, unknown = readme.render(text, {"a": "new text\n"})
    assert new == (
        "intro 1.0 V\n<!-- from: a -->\nnew text\n<!-- end: a -->\nmiddle\n"
        "<!-- from: zz -->\nkept\n<!-- end: zz -->\n"
    )
    assert unknown == ["zz"]


def test_the_run_block_is_the_reports_verdict_and_figures(tmp_path: Path) -> None:
    folder = tmp_path / "reports" / "x"
    folder.mkdir(parents=True)
    (folder / "summary.md").write_text(
        "# drive-sim report: x\n\n## Verdict\n\n- **channel 1** (yes): Yes.\n\n## Figures\n\n"
        "```\nscene x\n\nchannel 1:\n  V_C peak 219 V\n```\n\n## Per cycle\n",
        encoding="utf-8",
    )
    block = readme.run_block(tmp_path, "x")
    assert block == (
        "- **channel 1** (yes): Yes.\n\n```\n$ drive-sim run x\nscene x\n\nchannel 1:\n"
        "  V_C peak 219 V\n```\n"
    )
    assert readme.verdict_block(tmp_path, "x") == "- **channel 1** (yes): Yes.\n"


def test_the_committed_reports_are_the_models_of_this_commit() -> None:
    """The reference reports the README quotes are runs of the current models and scenes: the
    paper-demo report's figures lie within the golden case's tolerances of its gold (the
    golden case, drive-sim check, runs the same scene at device/accurate; the report is
    what ``auto`` runs for a scene that asks for part stress, device/stress, whose figures
    agree with accurate's within those tolerances), and the regulated report is the
    regulated scene's."""
    import json

    root = readme.ROOT
    gold = json.loads((root / "drive" / "scenes" / "paper-demo.gold.json").read_text())
    report = json.loads((root / "reports" / "paper-demo" / "result.json").read_text())
    assert (report["fidelity"], report["preset"]) == ("device", "stress")
    import tomllib

    case = tomllib.loads((root / "drive" / "scenes" / "paper-demo.check.toml").read_text())
    assert (case["fidelity"], case["preset"]) == ("device", "accurate")
    ch = report["channels"][0]
    for name in ("v_c_peak_V", "charge_deficit", "discharge_residual", "stroke_pp_m"):
        tol = gold["tolerances"][f"metric ch1.{name}"]["abstol"]
        assert abs(ch[name] - gold["metrics"][f"ch1.{name}"]) <= tol, name
    regulated = json.loads((root / "reports" / "paper-demo-regulated" / "result.json").read_text())
    assert regulated["scene"] == "paper-demo-regulated"
    for name in ("paper-demo", "paper-demo-regulated", "three-channel"):
        md = (root / "reports" / name / "summary.md").read_text(encoding="utf-8")
        assert "## Verdict" in md and "margin" in md, name
