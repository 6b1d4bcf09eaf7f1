"""The benchmark table's bookkeeping (no timing): rows of a partial sitting merge into the
existing table without losing the rows measured before."""
from pmps.tools.bench import SIZES_3D, _merged, _write


def _row(size, ranks, us, when, live=None):
    r = {"size": size, "ranks": ranks, "dimension": 3 if size in SIZES_3D else 2,
         "from_time_s": 0.0, "fluid_particles": 1000, "all_particles": 3000, "steps": 2,
         "wall_per_step_s": us * 1e-3, "us_per_particle_step": us,
         "split_us_per_particle_step": {"neighbours": 1.0, "ppe_assembly": 1.0, "ppe_solve": 1.0,
                                        "shifting": 0.0, "rest": 1.0},
         "cg_iterations_per_step": 14.0, "peak_memory_mib_per_rank": 100.0,
         "est_wall_per_simulated_second_s": 10.0, "solver": "cg+hypre",
         "runs_us_per_particle_step": [us, us * 1.1], "measured_utc": when}
    if live:
        r["live"] = live
    if live == "on":
        r.update(live_share=0.05, runs_live_share=[0.05, 0.06], live_refreshes=10,
                 live_seconds_per_refresh=0.2)
    return r


def test_a_3d_sitting_replaces_only_the_rows_it_measured_again(tmp_path):
    two_d = _row("20k", 1, 3.0, "2026-12-14 14:11 UTC")
    old = [two_d, _row("100k-3d", 1, 18.0, "2026-12-20 16:59 UTC"),
           _row("100k-3d", 2, 10.0, "2026-12-20 16:59 UTC"),
           _row("1M-3d", 2, 12.0, "2026-12-20 16:00 UTC")]
    new = [_row("1M-3d", 1, 20.0, "2026-12-20 17:04 UTC"),
           _row("1M-3d", 2, 11.7, "2026-12-20 17:04 UTC")]
    rows = _merged(old, new)
    assert [(r["size"], r["ranks"], r["us_per_particle_step"]) for r in rows] == [
        ("20k", 1, 3.0), ("100k-3d", 1, 18.0), ("100k-3d", 2, 10.0), ("1M-3d", 1, 20.0),
        ("1M-3d", 2, 11.7)]
    out = tmp_path / "results.md"
    _write(rows, out, [])
    text = out.read_text()
    # the 2D table keeps its own date; every 3D row says when it was measured and how often
    assert "written 2026-12-14 14:11 UTC" in text
    three_d = text.split("## 3D")[1].splitlines()
    assert sum("| 2026-12-20 16:59 UTC |" in ln for ln in three_d) == 2
    assert sum("| 2026-12-20 17:04 UTC |" in ln for ln in three_d) == 2
    assert all("| 2 |" in ln for ln in three_d if ln.startswith("| 1M-3d"))


def test_a_live_cost_sitting_replaces_the_live_rows_only():
    old = [_row("20k", 2, 2.0, "a"), _row("20k", 2, 2.3, "a", live="off"),
           _row("20k", 2, 2.4, "a", live="on"), _row("100k-3d", 2, 10.0, "b")]
    new = [_row("20k", 2, 2.2, "c", live="off"), _row("20k", 2, 2.5, "c", live="on")]
    rows = _merged(old, new)
    assert [(r.get("live"), r["measured_utc"]) for r in rows] == [
        (None, "a"), (None, "b"), ("off", "c"), ("on", "c")]


def test_a_2d_sitting_keeps_the_3d_and_live_rows_and_dates_the_old_ones(tmp_path):
    """A full 2D sitting replaces the 2D rows it measured; the 3D and live-view rows stay, and
    old rows that carry no date get the old table's; a scaling figure never pairs rows of two
    sittings (the machine's speed differs between them)."""
    undated = _row("80k", 2, 1.6, None)
    del undated["measured_utc"]
    old = [_row("20k", 1, 3.0, "2026-12-14 14:11 UTC"), _row("20k", 2, 1.8, "2026-12-14 14:11 UTC"),
           undated, _row("20k", 2, 2.3, "a", live="off"), _row("20k", 2, 2.4, "a", live="on"),
           _row("100k-3d", 2, 10.0, "b")]
    new = [_row("20k", 2, 2.9, "2026-12-21 00:10 UTC"), _row("1k", 1, 5.5, "2026-12-21 00:10 UTC")]
    rows = _merged(old, new, old_date="2026-12-14 14:11 UTC")
    assert [(r["size"], r["ranks"], r.get("live"), r["measured_utc"]) for r in rows] == [
        ("1k", 1, None, "2026-12-21 00:10 UTC"), ("20k", 1, None, "2026-12-14 14:11 UTC"),
        ("20k", 2, None, "2026-12-21 00:10 UTC"), ("80k", 2, None, "2026-12-14 14:11 UTC"),
        ("100k-3d", 2, None, "b"), ("20k", 2, "off", "a"), ("20k", 2, "on", "a")]
    out = tmp_path / "results.md"
    _write(rows, out, [])
    text = out.read_text()
    assert "written 2026-12-21 00:10 UTC" in text
    assert "## 3D" in text and "## Live view" in text
    assert "- 20k, start: parallel efficiency 1 -> 2 ranks not given" in text
    main = text.split("## 3D")[0]
    assert sum("| 2026-12-14 14:11 UTC |" in ln for ln in main.splitlines()) == 2


def test_the_time_left_scales_the_time_so_far_by_the_work_left():
    import time
    from pmps.tools.bench import _eta, _work
    small, big = ("1k", 1, 0.0, None), ("80k", 1, 0.0, None)
    assert _work(big) > _work(small)
    assert _eta([small, big], 0, time.time()) == ""
    left = _eta([small, big], 1, time.time() - 10.0)   # the small run took 10 s
    expect = 10.0 * _work(big) / _work(small)
    unit, value = ("min", expect / 60) if expect >= 90 else ("s", expect)
    assert left == f", about {value:.0f} {unit} left"


def test_the_3d_table_names_each_rows_flow_and_scales_rows_of_one_sitting(tmp_path):
    """The developed flow's 3D rows (`pmps bench --3d --sizes 100k-3d --from-time 0.1`) sit
    below the start's with their flow named, and each size and flow measured on 1 and 2 ranks
    in one sitting gets its efficiency."""
    developed = [_row("100k-3d", 1, 12.0, "b"), _row("100k-3d", 2, 8.0, "b")]
    for r in developed:
        r["from_time_s"] = 0.1
    rows = [_row("100k-3d", 1, 10.0, "a"), _row("100k-3d", 2, 5.0, "a"),
            _row("1M-3d", 1, 11.0, "a"), _row("1M-3d", 2, 6.0, "c")] + developed
    out = tmp_path / "results.md"
    _write(rows, out, [])
    three_d = out.read_text().split("## 3D")[1]
    table = [ln for ln in three_d.splitlines() if ln.startswith("| 100k-3d")]
    assert [ln.split(" | ")[4] for ln in table] == ["start", "start", "developed (t = 0.1 s)",
                                                      "developed (t = 0.1 s)"]
    assert "- 100k-3d, start: parallel efficiency 1 -> 2 ranks 100%" in three_d
    assert "- 100k-3d, developed (t = 0.1 s): parallel efficiency 1 -> 2 ranks 75%" in three_d
    assert "- 1M-3d, start: parallel efficiency 1 -> 2 ranks not given" in three_d
