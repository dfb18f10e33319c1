"""
The bad-input table: run every case of the test catalogue (``tests/bad_inputs.py`` and
``tests/bad_inputs_use.py``) and record what really happened: the exception (or warning) and its message,
whether it is the one the test expects, and whether the call hung (no answer within ``--timeout`` seconds)
or was silently accepted.

Run from the repository root: ``python tests/bad_input_table.py`` (``--help`` for options); as a script beside
the catalogue, it imports the catalogue and ``conftest`` as the tests do. Writes a JSON list and a Markdown
table, and exits non-zero if any case hung, was accepted, or gave another outcome.
"""

import argparse
import json
import re
import signal
import sys
import warnings
from pathlib import Path
from typing import Any

import bad_inputs
import bad_inputs_use
import torch as th

DEFAULT_OUTPUT = Path(__file__).resolve().parent.parent / "benchmarks" / "results" / "bad_inputs.json"


class Hang(Exception):
    """The case did not answer within the timeout."""


def _alarm(signum: int, frame: Any) -> None:
    raise Hang


def run_case(case: Any, timeout: int) -> dict[str, Any]:
    """Run one case and describe its outcome."""
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(timeout)
    expects_warning = issubclass(case.error, Warning)
    outcome, message = "accepted", ""
    try:
        with warnings.catch_warnings(record=True) as record:
            warnings.simplefilter("always")
            case.run()
        found = [w for w in record if issubclass(w.category, case.error)] if expects_warning else []
        if found:
            outcome, message = found[0].category.__name__, str(found[0].message)
    except Hang:
        outcome = "hang"
    except Exception as error:  # the outcome being recorded
        outcome, message = type(error).__name__, str(error)
    finally:
        signal.alarm(0)
    as_expected = outcome == case.error.__name__ and re.search(case.match, message) is not None
    return {
        "area": case.area,
        "input": case.id,
        "expected": case.error.__name__,
        "outcome": outcome,
        "as_expected": as_expected,
        "message": message,
    }


def markdown(rows: list[dict[str, Any]], width: int = 160) -> str:
    """The table, one row per input, messages cut to ``width`` characters."""

    def cell(text: str) -> str:
        text = " ".join(text.split()).replace("|", "\\|")
        return text if len(text) <= width else text[: width - 3] + "..."

    lines = ["| area | input | outcome | message |", "|---|---|---|---|"]
    for row in rows:
        mark = "" if row["as_expected"] else " **(unexpected)**"
        lines.append(
            f"| {row['area']} | `{cell(row['input'])}` | {row['outcome']}{mark} | {cell(row['message'])} |"
        )
    return "\n".join(lines)


def summary(rows: list[dict[str, Any]]) -> str:
    counts = {key: sum(row["outcome"] == key for row in rows) for key in ("hang", "accepted")}
    areas = sorted({row["area"] for row in rows})
    by_area = ", ".join(f"{area} {sum(row['area'] == area for row in rows)}" for area in areas)
    unexpected = sum(not row["as_expected"] for row in rows)
    return (
        f"{len(rows)} bad inputs ({by_area}): {counts['hang']} hangs, {counts['accepted']} silent "
        f"acceptances, {unexpected} outcomes other than the test expects"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--output", type=Path, default=DEFAULT_OUTPUT, help="JSON file (default: %(default)s)"
    )
    parser.add_argument("--markdown", type=Path, default=None, help="also write the Markdown table here")
    parser.add_argument("--timeout", type=int, default=60, help="seconds before a case counts as a hang")
    args = parser.parse_args()
    th.set_num_threads(1)
    cases = [
        *bad_inputs.ALGORITHM,
        *bad_inputs.POLICY,
        *bad_inputs.BUFFER,
        *bad_inputs.ENVS,
        *bad_inputs_use.PREDICT,
        *bad_inputs_use.LOAD,
        *bad_inputs.WARNINGS,
        *bad_inputs_use.WARNINGS,
    ]
    rows = [run_case(case, args.timeout) for case in cases]
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(rows, indent=1) + "\n")
    table = f"{summary(rows)}\n\n{markdown(rows)}\n"
    if args.markdown is not None:
        args.markdown.write_text(table)
    print(table)
    return 0 if all(row["as_expected"] for row in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
