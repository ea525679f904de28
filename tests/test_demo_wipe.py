"""``make demo-wipe`` end to end at smoke size: the operator's demonstrations, a bilateral and
a position-only policy trained on them, both evaluated, the side-by-side table written."""

from dataclasses import replace


def test_the_wipe_demo_collects_trains_evaluates_and_reports(tmp_path, monkeypatch):
    from tools.demo_wipe import QUICK, run

    monkeypatch.setenv("MUJOCO_GL", "egl")
    table = run(tmp_path, replace(QUICK, eval_heights_cm=(2.0,)), progress=False)
    lines = table.splitlines()
    assert lines[2] == "| policy | +2.0 | mean | the recipe's 3 seeds, 11 x 5 (measured) |"
    bilateral, position = lines[4], lines[5]
    assert bilateral.startswith("| bilateral | ") and position.startswith("| position | ")
    for row in (bilateral, position):
        cells = [c.strip() for c in row.split("|")[2:-1]]
        assert cells[0] in ("0", "100") and float(cells[1]) in (0.0, 100.0)
    assert sorted(p.name for p in (tmp_path / "data" / "episodes").iterdir())[-1].endswith(".h5")
    assert len(list((tmp_path / "data" / "episodes").iterdir())) == 4
    for signals in ("bilateral", "position"):
        assert (tmp_path / signals / "best.pt").stat().st_size > 0
        assert (tmp_path / "eval" / signals / "success.json").exists()
    report = (tmp_path / "report.md").read_text()
    assert table in report and "evaluated position" in report
