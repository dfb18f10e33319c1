"""The speed benchmark's arithmetic (benchmarks/spread_speed.py): per-round ratios and the ceiling a loop
with no overhead of its own could reach, which is what says whether a speed target is reachable at all."""

import pytest

from benchmarks.spread_speed import summarise_speed


def windows(*rates: float) -> list[dict[str, float]]:
    return [{"steps_per_s": rate} for rate in rates]


def test_ceiling_is_the_raw_env_plus_the_update_per_step():
    # Round 0: the env 500 us/step, ours 1000 acting and 2000 with updates (the update: 1000 us/step), so a
    # free loop would take 1500 us: a third of the raw env's speed, 8/3 of AgileRL's 250/s. Round 1 is 2x
    # faster everywhere, round 2 slower: the same ratios, so the medians are exact.
    scale = (1.0, 2.0, 0.8)
    runs = {
        "raw_env/1/random": windows(*(2000 * s for s in scale)),
        "ours/1/acting": windows(*(1000 * s for s in scale)),
        "ours/1/updates": windows(*(500 * s for s in scale)),
        "agilerl/1/acting": windows(*(400 * s for s in scale)),
        "agilerl/1/updates": windows(*(250 * s for s in scale)),
    }
    summary = summarise_speed(runs, [1], ("acting", "updates"), with_agilerl=True)
    updates = summary["1/updates"]
    assert updates["ours"] == "ours"
    assert updates["over_agilerl"] == pytest.approx(2.0)
    assert updates["fraction_of_raw_env"] == pytest.approx(0.25)
    assert updates["update_us_per_step"] == pytest.approx(1000.0)  # the median round's (scale 1)
    assert updates["ceiling_fraction_of_raw_env"] == pytest.approx(1 / 3)
    assert updates["ceiling_over_agilerl"] == pytest.approx(8 / 3)
    assert summary["1/acting"]["over_agilerl"] == pytest.approx(2.5)
    assert summary["ours/1/updates"]["steps_per_s"] == 500


def test_ceiling_uses_the_faster_runner_with_its_own_acting_windows():
    # SubprocVecEnv is faster with updates but slower acting: its update cost is its own two windows'.
    runs = {
        "raw_env/8/random": windows(1000),
        "ours/8/acting": windows(800),
        "ours/8/updates": windows(400),
        "ours_subproc/8/acting": windows(500),
        "ours_subproc/8/updates": windows(450),
    }
    summary = summarise_speed(runs, [8], ("acting", "updates"), with_agilerl=False)
    assert summary["8/acting"]["ours"] == "ours" and summary["8/updates"]["ours"] == "ours_subproc"
    update_s = 1 / 450 - 1 / 500
    assert summary["8/updates"]["update_us_per_step"] == pytest.approx(1e6 * update_s)
    assert summary["8/updates"]["ceiling_fraction_of_raw_env"] == pytest.approx(1e-3 / (1e-3 + update_s))
    assert "ceiling_over_agilerl" not in summary["8/updates"] and "over_agilerl" not in summary["8/acting"]
