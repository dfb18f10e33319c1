"""The headline numbers' check (``python -m benchmarks.headline``): it passes on the repository, and it names
a number that no longer matches the data, or a checked sentence that is gone."""

import re
from pathlib import Path

import numpy as np
import pytest

from benchmarks import headline

MADDPG_ROW = "| MADDPG | -170.7 ± 0.5 | -165.4 ± 0.1 |"
GRU_CLAIM = "+88.7 ± 6.1 over MADDPG"


def test_repository_numbers_match_the_data(capsys: pytest.CaptureFixture[str]) -> None:
    """What CI runs as ``python -m benchmarks.headline --check``: every block and claim matches the data."""
    assert headline.main(["--check"]) == 0, capsys.readouterr().out


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """A repository root with a copy of README.md (to edit) and the real documents and results (linked)."""
    (tmp_path / "README.md").write_text((headline.ROOT / "README.md").read_text())
    for linked in ("benchmarks", "docs", "zoo"):
        (tmp_path / linked).symlink_to(headline.ROOT / linked)
    return tmp_path


def _edit(root: Path, old: str, new: str) -> int:
    """Replace ``old`` (found once) in the copied README.md; return the line it is on."""
    path = root / "README.md"
    text = path.read_text()
    assert text.count(old) == 1
    path.write_text(text.replace(old, new))
    return text[: text.index(old)].count("\n") + 1


def _check(root: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    status = headline.main(["--check", "--root", str(root)])
    return status, capsys.readouterr().out


def test_a_changed_table_number_is_named(root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _edit(root, MADDPG_ROW, MADDPG_ROW.replace("-170.7", "-170.8"))
    status, out = _check(root, capsys)
    assert status == 1
    assert f"README.md:{line}: printed -170.8, the data gives -170.7 (memory-table)" in out
    assert len(out.strip().splitlines()) == 2  # that number, then the count


def test_regenerating_restores_the_table(root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _edit(root, MADDPG_ROW, MADDPG_ROW.replace("-170.7", "-170.8"))
    assert headline.main(["--root", str(root)]) == 0
    assert (root / "README.md").read_text() == (headline.ROOT / "README.md").read_text()


def test_a_changed_prose_number_is_named(root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _edit(root, GRU_CLAIM, GRU_CLAIM.replace("88.7", "88.6"))
    status, out = _check(root, capsys)
    assert status == 1
    assert re.search(rf"^README\.md:{line}: printed \+88\.6, the data gives \+88\.7 in ", out, re.MULTILINE)


def test_a_missing_prose_claim_is_reported(root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _edit(root, GRU_CLAIM, "+88.7 ± 6.1 beyond MADDPG")
    status, out = _check(root, capsys)
    assert status == 1
    claim = re.escape("{:+.1f} ± {:.1f} over MADDPG (")
    assert re.search(rf"^README\.md: registered text not found: .{claim}", out, re.MULTILINE)


def test_a_missing_block_is_reported(root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _edit(root, "<!-- headline:mpe-table -->\n", "")
    status, out = _check(root, capsys)
    assert status == 1
    assert "README.md: generated block 'mpe-table' not found" in out


def test_claims_wrap_and_fields_match_numbers() -> None:
    """A claim's text matches across a line break, and captures each number with its sign and percent."""
    claim = headline.Claim(
        "README.md", "{:+.1f} ± {:.1f} over MADDPG, {:.0%} of the gap", lambda r: (1.0, 0.5, 0.4)
    )
    match = claim.pattern().search("gains +88.7 ± 6.1\n  over MADDPG, 85% of the gap")
    assert match is not None and match.groups() == ("+88.7", "6.1", "85%")
    assert claim.specs() == ["+.1f", ".1f", ".0%"]


def test_missing_data_is_reported(tmp_path: Path) -> None:
    """A claim whose data is gone is a problem on its line, not a crash."""
    claim = headline.Claim("README.md", "scores {:.1f}", lambda r: (r.json("memory/summary.json")["x"],))
    problems = list(headline.check_claim(claim, "one\nscores -1.0", headline.Results(tmp_path)))
    assert len(problems) == 1 and str(problems[0]).startswith(
        "README.md:2: the data gives no 'scores {:.1f}'"
    )


def test_tie_needs_every_value_to_print_the_same() -> None:
    """``tie`` gives the first value where all print alike (the paper reward's four levels), else NaN."""
    assert headline.tie(0.47851, 0.47849, 0.47853, spec=".4f") == 0.47851
    assert np.isnan(headline.tie(0.47851, 0.47849, 0.47861, spec=".4f"))
