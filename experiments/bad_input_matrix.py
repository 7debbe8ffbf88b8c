"""The bad-input matrix, as a table: what every bad input of
``tests/test_bad_inputs.py`` produced at its public entry point.

Each case builds its bad input in a fresh temporary folder and runs it; the table gives the
exception (class and message) or the warning and the documented fallback, and whether that is
what the test expects (cases marked "not yet" are strict xfails whose fix lies in a file
owned elsewhere; the reason is given).

    python experiments/bad_input_matrix.py      # from the repository root

Writes experiments/results/bad_inputs.md.
"""

from __future__ import annotations

import re
import sys
import tempfile
import time
import warnings
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"


def _clean(text: str, folder: Path) -> str:
    """One table cell: temporary and repository paths shortened, no pipes or newlines."""
    text = text.replace(str(folder), "<tmp>").replace(str(ROOT), "<repo>")
    text = re.sub(r"(\.[\w.]+)\.\w{8}\.tmp", r"\1.XXXXXXXX.tmp", text)  # mkstemp's names
    text = " ".join(line.strip() for line in text.splitlines() if line.strip())
    return text.replace("|", "\\|")


def produced(case, folder: Path) -> str:
    """What the case's entry point does with its bad input: the exception, or the
    warnings (and the fallback the case documents) when it goes through."""
    from tests.test_bad_inputs import Fallback, Raises

    made = case.make(folder)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            case.run(made)
        except Exception as err:  # the point: report whatever it raised
            return f"**{type(err).__name__}**: {_clean(str(err), folder)}"
    said = "; ".join(f"**{w.category.__name__}**: {_clean(str(w.message), folder)}" for w in caught)
    if isinstance(case.expect, Raises):
        return f"accepted: no error{', ' + said if said else ', no warning'}"
    assert isinstance(case.expect, Fallback)
    return f"{said or 'no warning'}; fallback: {case.expect.description}"


def as_expected(case, folder: Path) -> str:
    """``yes`` when the case's test passes, ``not yet (...)`` for a known gap, else ``NO``."""
    from tests.test_bad_inputs import run_case

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # as pytest's filterwarnings = error
            warnings.filterwarnings("ignore", ".*torch.jit.script", DeprecationWarning)
            run_case(case, folder)
    except BaseException as err:  # pytest's failure is an outcome here, not an abort
        if isinstance(err, KeyboardInterrupt):
            raise
        if case.not_fixed:
            return f"not yet: {case.not_fixed}"
        return f"NO ({type(err).__name__}: {_clean(str(err), folder)[:200]})"
    return "yes" if not case.not_fixed else "yes (the xfail now passes: drop not_fixed)"


def main() -> None:
    torch.set_num_threads(1)
    sys.path.insert(0, str(ROOT))
    # Imported first: PyG's and Lightning's own import-time deprecations are not the cases'.
    import mvgnn.pipeline  # noqa: F401
    from tests.test_bad_inputs import CASES

    start = time.perf_counter()
    rows = []
    for case in CASES:
        with tempfile.TemporaryDirectory() as one, tempfile.TemporaryDirectory() as two:
            outcome = produced(case, Path(one))
            verdict = as_expected(case, Path(two))
        rows.append(f"| {case.name} | `{case.entry}` | {outcome} | {verdict} |")
        print(f"{verdict[:8]:8s} {case.name}")
    seconds = time.perf_counter() - start
    fine = sum(row.endswith("| yes |") for row in rows)
    lines = [
        "# Bad inputs",
        "",
        "Every bad input of `tests/test_bad_inputs.py` (its `CASES` table) through the public",
        "entry point a user hands it to, and what came out. Written by",
        "`python experiments/bad_input_matrix.py` (repository root) on the project's 2-core",
        f"CPU machine in {seconds:.0f} s; `<tmp>` is the case's temporary folder.",
        "",
        f"{fine} of {len(rows)} cases behave as their test expects"
        + (
            "."
            if fine == len(rows)
            else "; the others are strict xfails, not fixed yet (the reason is in the last column)."
        ),
        "Errors name the file (its full path, checked by the test) or the config key, and",
        "what was expected; usable data gives at most one warning and the documented fallback.",
        "",
        "| case | entry point | what it produced | as the test expects |",
        "| --- | --- | --- | --- |",
        *rows,
        "",
    ]
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / "bad_inputs.md"
    out.write_text("\n".join(lines), encoding="utf-8")
    print(f"{fine}/{len(rows)} as expected; wrote {out}")


if __name__ == "__main__":
    main()
