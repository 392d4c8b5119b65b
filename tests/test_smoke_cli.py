import json

import pytest

from flexsat.app.cli import main


def test_modes_json_clamped_gives_euler_bernoulli(capsys):
    assert main(["modes", "--clamped", "--bare", "--json"]) == 0       # bare beams: Euler-Bernoulli's closed form
    out = json.loads(capsys.readouterr().out)
    assert out["plant"] == "rom" and out["clamped"] is True and out["bare"] is True
    assert abs(out["frequencies_hz"][0] - 1.6333) < 1e-4
    assert main(["modes", "--clamped", "--json"]) == 0                 # patches in: 0.74 % lower
    assert json.loads(capsys.readouterr().out)["frequencies_hz"][0] == pytest.approx(1.6333 * (1 - 0.00735), rel=1e-4)


def test_help_lists_every_subcommand(capsys):
    import pytest
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for command in ("modes", "demo", "build-fmus", "run", "validate"):
        assert command in out


def test_demo_runs_the_default_validation_with_no_argument(tmp_path, monkeypatch, capsys):
    """The README's main job: `flexsat demo` from an empty folder."""
    monkeypatch.chdir(tmp_path)
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "checks passed" in out and "report:" in out
    metrics = json.loads((tmp_path / "flexsat-demo" / "metrics.json").read_text())
    assert set(metrics["closed_loop"]) == {"pd", "nmpc", "narx"}
    assert "Fig. 7 / 8" in (tmp_path / "flexsat-demo" / "report.html").read_text()
    assert (tmp_path / "flexsat-demo" / "report.html").stat().st_size > 100_000
