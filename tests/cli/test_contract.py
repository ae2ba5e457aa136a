"""The command line's contract, on mutated example files and arguments: every run ends in exit
0 or 2; exit 2 prints one line and leaves no output file, except that validate and plot follow
a limit error's line with one indented line per violation, and plot draws such a file all the
same; nothing prints a traceback or a numpy warning.

The commands run in this process (``trajgen.cli.main``), so a traceback is an exception that
escapes ``main`` and a warning is one that ``warnings`` records.
"""

import contextlib
import io
import re
import warnings
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.conftest import EXAMPLES
from trajgen.cli import main

TEXTS = {p.name: p.read_text() for p in EXAMPLES}

#: Values a careless or hostile file puts where a number, a name or a list belongs.
NASTY = [
    "nan", "-.inf", "1e308", "-1e308", "1e-200", "5e-324", "0", "-0", "1e155", "0x", "0b_",
    "0x" + "F" * 300, "1" * 5000, "1:30", "12:30", "0o17", "yes", "~", "[]", "{}", "[1, 2",
    "{a: 1", "'\\x85'", '"\\x85"', "\x07", "&a [1]", "*a", "!!python/object:os.system ls",
    "---", "...", "'" + "x" * 3000 + "'", "-1", "1e9", "1e-9", "true", "", "[[1]]",
]  # fmt: skip
NUMBER = re.compile(r"-?\d+(\.\d+)?(e-?\d+)?")


@st.composite
def mutated(draw):
    """An example file with one or two of its numbers, values or lines replaced."""
    name = draw(st.sampled_from(sorted(TEXTS)))
    text = TEXTS[name]
    for _ in range(draw(st.integers(1, 2))):
        lines = text.splitlines()
        i = draw(st.integers(0, len(lines) - 1))
        how = draw(st.sampled_from(["number", "value", "drop", "repeat"]))
        numbers = list(NUMBER.finditer(lines[i]))
        if how == "number" and numbers:
            m = draw(st.sampled_from(numbers))
            lines[i] = lines[i][: m.start()] + draw(st.sampled_from(NASTY)) + lines[i][m.end() :]
        elif how == "value" and ":" in lines[i]:
            key, _, _ = lines[i].partition(":")
            lines[i] = f"{key}: {draw(st.sampled_from(NASTY))}"
        elif how == "drop":
            del lines[i]
        else:
            lines.insert(i, lines[i])
        text = "\n".join(lines) + "\n"
    return name, text


rates = st.one_of(
    st.none(), st.sampled_from(["1e-9", "1e-308", "1e9", "1e308", "0", "-5", "nan", "inf", "50"])
)


def run(argv):
    """``main(argv)`` with its stderr captured; fails on an escaped exception or a warning."""
    err, out = io.StringIO(), io.StringIO()
    with (
        warnings.catch_warnings(record=True) as caught,
        contextlib.redirect_stderr(err),
        contextlib.redirect_stdout(out),
    ):
        warnings.simplefilter("always")
        code = main([str(a) for a in argv])
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], caught
    return code, err.getvalue()


def check(code, stderr, output: Path | None = None, lists: bool = False):
    """``lists``: the command lists every limit violation (validate, plot)."""
    assert code in (0, 2), (code, stderr)
    if code == 2:
        first, *details = stderr.splitlines()
        assert first.startswith("trajgen: error: ") and len(first) < 600, stderr
        if details:
            assert lists and "limit violation" in first, stderr
            assert all(line.startswith("  ") and len(line) < 600 for line in details), stderr
        if output is not None:
            drawn = "drawn all the same in" in first
            assert output.exists() == drawn, (output, stderr)
            if drawn:
                assert output.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Traceback" not in stderr


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def rate_args(rate):
    return [] if rate is None else ["--rate", rate]


def bounded(examples):
    return settings(
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )


@bounded(150)
@given(case=mutated(), rate=rates, retime=st.booleans())
def test_validate_and_sample_keep_the_contract(tmp_path, case, rate, retime):
    path = write(tmp_path, *case)
    extra = rate_args(rate) + (["--retime"] if retime else [])
    check(*run(["validate", path, *extra]), lists=True)
    out = tmp_path / "out.csv"
    out.unlink(missing_ok=True)
    code, stderr = run(["sample", path, "-o", out, *extra])
    check(code, stderr, out)
    assert (code == 0) == out.exists()


@bounded(12)
@given(case=mutated(), rate=rates)
def test_plot_keeps_the_contract(tmp_path, case, rate):
    path = write(tmp_path, *case)
    out = tmp_path / "out.png"
    out.unlink(missing_ok=True)
    check(*run(["plot", path, "-o", out, *rate_args(rate)]), out, lists=True)


@bounded(40)
@given(case=mutated(), rate=rates)
def test_a_dry_run_keeps_the_contract(tmp_path, case, rate):
    path = write(tmp_path, *case)
    log = tmp_path / "log.csv"
    log.unlink(missing_ok=True)
    code, stderr = run(["stream", path, "--dry-run", "--fast", "--log", log, *rate_args(rate)])
    check(code, stderr, log)


def test_a_retimed_plan_too_long_to_sample_is_one_line(tmp_path):
    text = TEXTS["pan_tilt.yaml"].replace("velocity: 2.0", "velocity: 1e-6")
    path = write(tmp_path, "slow.yaml", text)
    out = tmp_path / "out.csv"
    code, stderr = run(["sample", path, "-o", out, "--retime"])
    check(code, stderr, out)
    assert code == 2 and "(retimed to " in stderr and "above its limit" in stderr
