"""The test summary says what was skipped and why (tests/conftest.py), so that a clone without
../shared/realdata does not look like a complete green run."""

from __future__ import annotations

from pathlib import Path

pytest_plugins = ["pytester"]
REPO = Path(__file__).resolve().parents[1]


def test_skips_are_listed_with_their_reason(pytester, monkeypatch, tmp_path):
    monkeypatch.setenv("HUMREP_REALDATA", str(tmp_path / "nowhere"))
    conftest = (Path(__file__).parent / "conftest.py").read_text()
    here = "REPO = Path(__file__).resolve().parents[1]"
    assert here in conftest
    pytester.makeconftest(conftest.replace(here, f"REPO = Path({str(REPO)!r})"))
    pytester.makepyfile(test_x="""
        def test_needs_data(realdata):
            pass

        def test_needs_data_too(realdata):
            pass

        def test_bundled(cmu_jj):
            assert (cmu_jj / "14_14.amc").is_file()
    """)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-p", "no:textual-snapshot")
    result.assert_outcomes(passed=1, skipped=2)
    result.stdout.fnmatch_lines(["*2 skipped*", "*2 x real data not found at*nowhere*"])
