"""Which attempt a retried build keeps (gear_twin.retry.best): a pass first, else fidelity to the capture."""
from types import SimpleNamespace

from gear_twin.retry import Attempt, best
from sim_checks.report import Check, CheckReport


def _attempt(strategy: str, failed_groups: list[str], passed_rows: int = 3, heldout: float | None = None) -> Attempt:
    rows = [Check(g, f"row{i}", False, 1.0, 0.5, "<=", "", "bad") for i, g in enumerate(failed_groups)]
    rows += [Check("load", f"ok{i}", True, 0.0, 1.0, "<=", "", "") for i in range(passed_rows)]
    result = None if heldout is None else SimpleNamespace(selection={"heldout_final": heldout})
    return Attempt(strategy, "/nowhere", result, "", None, CheckReport("asset.urdf", "capture", "result", 1.0, tuple(rows)),
                   1.0)


def test_a_passing_attempt_wins_then_the_one_that_matches_the_capture():
    first = _attempt("first", ["physics", "physics", "interaction"])
    fewer = _attempt("fewer_parts", ["observed"])
    budget = _attempt("budget", ["physics", "physics", "interaction", "interaction"])
    assert best([first, fewer, budget]).strategy == "first"  # no observed failure beats one
    assert best([fewer, budget]).strategy == "budget"
    assert best([first, budget]).strategy == "first"  # then the fewest failures, the earliest on a tie
    ok = _attempt("budget", [])
    assert best([first, fewer, ok]).strategy == "budget"


def test_fewer_parts_wins_only_on_the_capture():
    """Two doors found as two parts fail a penetration row per pair; one part holding both doors cannot.
    With the capture matched alike, the row count does not drop a part the reconstruction kept."""
    two = _attempt("first", ["physics", "physics", "interaction"], heldout=0.0250)
    one = _attempt("fewer_parts", ["interaction"], heldout=0.0249)
    assert best([two, one]).strategy == "first"
    assert best([_attempt("first", ["observed", "physics"]), one]).strategy == "fewer_parts"  # the capture decides
    budget = _attempt("budget", ["physics", "physics"], heldout=0.02)
    assert best([two, one, budget]).strategy == "budget"  # then the rows, between the others
    assert best([one]).strategy == "fewer_parts"


def test_fewer_parts_that_renders_the_held_out_views_worse_is_not_kept():
    """Five drawers found, one failing a per-part depth row; one drawer fewer passes that row but renders the
    held-out views worse (the same budget, so the losses compare): the part the selection kept stays."""
    first = _attempt("first", ["observed", "interaction"], heldout=0.025232)
    fewer = _attempt("fewer_parts", ["interaction"], heldout=0.025554)
    budget = _attempt("budget", ["observed", "interaction"], heldout=0.024695)
    assert best([first, fewer, budget]).strategy == "first"
    as_well = _attempt("fewer_parts", ["interaction"], heldout=0.025232)
    assert best([first, as_well, budget]).strategy == "fewer_parts"  # no worse on the views: the capture decides
    assert best([_attempt("first", ["observed"]), fewer]).strategy == "fewer_parts"  # no loss recorded: as before
