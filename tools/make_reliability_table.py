"""Run every wrong-input case of tests/cli_cases.py and write their table into docs/reliability.md.

    .venv/bin/python tools/make_reliability_table.py          # rewrite the table
    .venv/bin/python tools/make_reliability_table.py --check  # exit 1 when it is out of date

The table sits between the `<!-- cases -->` and `<!-- /cases -->` markers; the rest of the
document is left as it is. tests/test_cli_errors.py fails when the table is not current.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "reliability.md"
BEGIN, END = "<!-- cases -->\n", "<!-- /cases -->"


def build_table() -> str:
    """Run the cases (in this process) and return the markdown table of what each got."""
    sys.path.insert(0, str(REPO / "tests"))
    from cli_cases import CASES, doc_message, make_fixtures, markdown_table, run_case

    with tempfile.TemporaryDirectory() as root:
        blank = make_fixtures(Path(root) / "blank", render=False)
        rendered = make_fixtures(Path(root) / "rendered", render=True)
        rows = []
        for i, case in enumerate(CASES):
            tmp = Path(root) / f"case{i}"
            tmp.mkdir()
            fixtures = rendered if case.render else blank
            outcome = run_case(case, fixtures, tmp)
            if outcome.code != case.code:
                print(f"warning: {case.what}: exit {outcome.code}, expected {case.code}")
            rows.append((case, doc_message(outcome, fixtures, tmp)))
    return markdown_table(rows)


def main(argv: list[str] | None = None) -> int:
    """Rewrite (or check) the table in docs/reliability.md."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="only check that the table is current")
    args = p.parse_args(argv)
    doc = DOC.read_text()
    head, _, rest = doc.partition(BEGIN)
    _, _, tail = rest.partition(END)
    new = head + BEGIN + build_table() + END + tail
    if args.check:
        print("up to date" if new == doc else f"{DOC} is out of date")
        return 0 if new == doc else 1
    DOC.write_text(new)
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
