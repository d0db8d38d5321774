"""The CLI's contract: --version, --help per subcommand, one-line errors with exit 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

from pipeline import __version__
from pipeline.cli import build_parser, main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline.cli", *args],
                          capture_output=True, text=True, timeout=120)


def test_version():
    r = run_cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"reconflab {__version__}"


def test_every_subcommand_has_help():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert "rules" in sub.choices
    for name, p in sub.choices.items():
        text = p.format_help()
        assert name in text and "-h, --help" in text


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    raw = tmp_path / "raw" / "c1"
    raw.mkdir(parents=True)
    (raw / "campaign.toml").write_text('[runs.a]\nkind = "thrust"\nfiles = ["missing.csv"]\n')
    out = tmp_path / "rules.mk"
    r = run_cli("rules", str(tmp_path / "raw"), "--out", str(out))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("error: ") and "missing.csv: file not found" in lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists()  # no partial output


def test_main_returns_2_without_traceback(tmp_path, capsys):
    assert main(["rules", str(tmp_path / "nope"), "--out", str(tmp_path / "x.mk")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "raw folder not found" in err


def test_unexpected_crash_keeps_its_traceback(monkeypatch, tmp_path):
    import pipeline.rules.makerules

    def boom(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(pipeline.rules.makerules, "render_rules", boom)
    raw = tmp_path / "raw"
    raw.mkdir()
    with pytest.raises(ZeroDivisionError):
        main(["rules", str(raw), "--out", str(tmp_path / "x.mk")])


def test_unknown_subcommand_is_a_usage_error():
    r = run_cli("frobnicate")
    assert r.returncode == 2 and "invalid choice" in r.stderr
