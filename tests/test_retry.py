"""Which attempt a retried build keeps (gear_twin.retry.best): a pass first, else fidelity to the capture."""
from gear_twin.retry import Attempt, best
from sim_checks.report import Check, CheckReport


def _attempt(strategy: str, failed_groups: list[str], passed_rows: int = 3) -> Attempt:
    rows = [Check(g, f"row{i}", False, 1.0, 0.5, "<=", "", "bad") for i, g in enumerate(failed_groups)]
    rows += [Check("load", f"ok{i}", True, 0.0, 1.0, "<=", "", "") for i in range(passed_rows)]
    return Attempt(strategy, "/nowhere", None, "", None, CheckReport("asset.urdf", "capture", "result", 1.0, tuple(rows)), 1.0)


def test_a_passing_attempt_wins_then_the_one_that_matches_the_capture():
    first = _attempt("first", ["physics", "physics", "interaction"])
    fewer = _attempt("fewer_parts", ["observed"])
    budget = _attempt("budget", ["physics", "physics", "interaction", "interaction"])
    assert best([first, fewer, budget]).strategy == "first"  # no observed failure beats one
    assert best([fewer, budget]).strategy == "budget"
    assert best([first, budget]).strategy == "first"  # then the fewest failures, the earliest on a tie
    ok = _attempt("budget", [])
    assert best([first, fewer, ok]).strategy == "budget"
