"""`flexsat validate`: the report's numbers checked against physics, and a wrong ROM caught."""
import dataclasses
import json
import re

import numpy as np
import pytest

from flexsat.app.cli import main
from flexsat.app.validation import Validation
from flexsat.app.validation_config import ConfigError, ParameterFactors, ValidationConfig, config_from_dict
from flexsat.core import schema
from flexsat.core.params import save

SHORT = dict(open_loop_duration=1.0, closed_loop_duration=1.5, amplitudes={"impulse": [5.0, 20.0]},
             validity_amplitudes=[20.0, 400.0], controllers=["pd"])


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    out = tmp_path_factory.mktemp("validation")
    report, metrics = Validation(ValidationConfig(**SHORT), out).execute()
    return out, report, metrics


def test_frequencies_in_the_report_are_those_of_euler_bernoulli_and_of_each_other(nominal):
    _, _, m = nominal
    f = m["frequencies"]
    assert f["analytic_clamped_hz"] == pytest.approx([1.6333] * 2 + [10.2354] * 2 + [28.6594] * 2, rel=5e-4)
    assert f["clamped_modes"][:2] == ["beam1 mode1", "beam2 mode1"]
    # Bare beams: each model's own eigen-analysis against the closed form (ROM: finite elements, 5e-4 %).
    assert 0 < max(f["rom_clamped_error_percent"]) < 2e-3
    assert max(f["truth_clamped_error_percent"]) < 0.1
    # Patches in: 0.7-2.1 % below the bare beam, ROM and truth within 0.05 % of each other, clamped and free.
    assert np.allclose(np.array(f["rom_clamped_hz"]) / f["rom_bare_clamped_hz"] - 1,
                       np.repeat([-0.0074, -0.0142, -0.0210], 2), atol=2e-4)
    assert max(f["clamped_gap_percent"]) < 0.05 and len(f["free_gap_percent"]) == 6
    assert f["rom_free_hz"][0] > f["rom_clamped_hz"][0] and max(f["free_gap_percent"]) < 0.05


def test_open_loop_fidelity_and_the_rom_validity_limit(nominal):
    _, _, m = nominal
    assert m["open_loop"]["impulse_small"]["tip_nrmse"] < 0.03
    assert m["open_loop"]["impulse_large"]["attitude_nrmse"] < 0.03
    small, large = m["validity"]["tip_nrmse"]
    # Geometric nonlinearity: at 400 N (tip ~0.7 m) the small-deflection ROM departs from the truth.
    assert large > 0.2 and large > 10 * small
    assert m["validity"]["largest_valid_impulse_n"] == 20.0


def test_a_run_identical_to_an_earlier_one_is_not_repeated(nominal):
    """The 20 N validity run is the large open-loop impulse run: same system but its name, same results."""
    out, _, m = nominal
    for plant in ("rom", "truth"):
        assert (out / "runs" / f"validity_20_{plant}" / "results_in.txt").read_text().strip() == \
            f"open_impulse_large_{plant}"
        assert not (out / "runs" / f"validity_20_{plant}" / "results.csv").exists()
    assert m["validity"]["tip_nrmse"][0] == m["open_loop"]["impulse_large"]["tip_nrmse"]


def test_closed_loop_pd_performs_alike_on_rom_and_truth(nominal):
    _, _, m = nominal
    pd = m["closed_loop"]["pd"]
    assert pd["rom"]["reduction_percent"] > 5 and pd["truth"]["reduction_percent"] > 5
    assert pd["rms_gap_percent"] < 10
    assert pd["truth"]["effort_rms_v"] > 0


def test_report_and_metrics_are_written_and_agree(nominal):
    out, report, m = nominal
    html = (out / "report.html").read_text()
    assert "Verdict" in html
    # The figures this configuration must hold, each an embedded image with its caption (more may be added).
    captions = re.findall(r'<figure><img alt="([^"]*)" src="data:image/png;base64,[A-Za-z0-9+/=]{1000,}">', html)
    for expected in ("Fig. 4", "Open loop, impulse disturbance, small", "Open loop, impulse disturbance, large",
                     "Tip-deflection NRMSE", "PD in closed loop"):
        assert any(c.startswith(expected) for c in captions), (expected, captions)
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk["passed"] == report.passed == all(c["passed"] for c in on_disk["checks"])
    assert report.passed, [c for c in on_disk["checks"] if not c["passed"]]


def test_a_wrong_rom_fails_the_fidelity_checks(tmp_path, capsys):
    config = tmp_path / "wrong.toml"
    config.write_text("rom_stiffness_factor = 1.5\nopen_loop_duration = 1.0\nclosed_loop_duration = 1.0\n"
                      "controllers = ['pd']\nvalidity_amplitudes = [20.0]\n[amplitudes]\nimpulse = [5.0, 20.0]\n")
    assert main(["validate", "--config", str(config), "--out", str(tmp_path / "out")]) == 1
    failed = {c["name"] for c in json.loads((tmp_path / "out" / "metrics.json").read_text())["checks"]
              if not c["passed"]}
    assert "ROM clamped frequencies vs Euler-Bernoulli, bare beams" in failed
    assert "free-floating frequencies with patches, ROM vs truth" in failed
    assert "open-loop tip NRMSE, impulse small" in failed
    assert "FAIL" in capsys.readouterr().out


def test_bad_configuration_names_the_key():
    with pytest.raises(ConfigError, match="controllers"):
        config_from_dict({"controllers": ["lqr"]})
    with pytest.raises(ConfigError, match="tolerances.nope"):
        config_from_dict({"tolerances": {"nope": 1.0}})
    with pytest.raises(ConfigError, match="amplitudes.impulse"):
        config_from_dict({"amplitudes": {"impulse": [5.0]}})


def _frequency_metrics(params, tmp_path) -> dict:
    path = tmp_path / "sat.toml"
    save(params, path)
    validation = Validation(ValidationConfig(params=str(path)), tmp_path / "out")
    validation.frequencies()
    return validation.metrics["frequencies"]


def test_any_beam_count_and_layout_compares_the_right_modes(params, tmp_path):
    """One beam, and two beams of different lengths: each clamped ROM and truth frequency is held against its own
    beam's Euler-Bernoulli value (the spectra are not assumed to come in identical pairs)."""
    one = params.replace(beams=params.beams[:1])
    long = dataclasses.replace(params.beams[1], length=1.3)
    asymmetric = params.replace(beams=[params.beams[0], long])
    for case, expected_modes in ((one, 3), (asymmetric, 6)):
        f = _frequency_metrics(case, tmp_path)
        assert len(f["analytic_clamped_hz"]) == len(f["clamped_modes"]) == expected_modes
        assert max(f["rom_clamped_error_percent"]) < 1e-3 and max(f["truth_clamped_error_percent"]) < 0.1
        assert max(f["free_gap_percent"]) < 0.5
    # The 1.3 m beam's first mode is (1 / 1.3)^2 = 0.59 x the 1 m beam's: it comes first.
    assert f["clamped_modes"][:3] == ["beam2 mode1", "beam1 mode1", "beam2 mode2"]
    assert f["analytic_clamped_hz"][0] == pytest.approx(f["analytic_clamped_hz"][1] / 1.3**2, rel=1e-9)


def test_a_layout_the_validation_cannot_drive_is_refused_by_name(params, tmp_path):
    bare = params.replace(beams=[dataclasses.replace(params.beams[0], patches=[])] + params.beams[1:])
    path = tmp_path / "bare.toml"
    save(bare, path)
    with pytest.raises(schema.ConfigError, match=r"bare.toml: beams\[0\].patches: expected at least one PZT patch on "
                                                 r"beam 1 .*, found none"):
        Validation(ValidationConfig(params=str(path)), tmp_path / "out")


# Each perturbation and the exact set of checks it fails (docs/validation.md, "Checks and default tolerances"):
# every check of the short configuration is failed by at least one of them, and the nominal run fails none.
# "parameters": factors on the nominal parameter set itself (ROM and both truths alike).
CHECK_STUDY = {
    "ROM frequencies +1 %": (
        {"rom_perturbation": ParameterFactors(youngs_modulus=1.0201)},
        {"ROM clamped frequencies vs Euler-Bernoulli, bare beams", "clamped frequencies with patches, ROM vs truth",
         "free-floating frequencies with patches, ROM vs truth", "open-loop tip NRMSE, impulse small"}),
    "ROM PZT gain +5 %": ({"rom_perturbation": ParameterFactors(d31=1.05)}, {"PZT static tip per volt, ROM vs truth"}),
    "ROM damping x 4": ({"rom_perturbation": ParameterFactors(damping=4.0)},
                        {"open-loop tip NRMSE, impulse small", "pd: truth RMS tip vs ROM prediction"}),
    "truth mesh of 4 elements": ({"truth_elements": 4},
                                 {"truth clamped frequencies vs Euler-Bernoulli, bare beams",
                                  "clamped frequencies with patches, ROM vs truth",
                                  "free-floating frequencies with patches, ROM vs truth"}),
    "PZT gain x 0.05 everywhere": ({"parameters": ParameterFactors(d31=0.05)},
                                   {"pd: RMS tip reduction on the truth plant",
                                    "pd: RMS tip reduction on the perturbed truth plant"}),
}


@pytest.mark.validation
@pytest.mark.parametrize("case", sorted(CHECK_STUDY))
def test_each_check_fails_under_its_perturbation(tmp_path, case):
    """Checks that can fail: each perturbation of the study fails exactly its set of checks (measured values in
    docs/validation.md)."""
    from flexsat.core.params import default_params, save
    changes, expected = dict(CHECK_STUDY[case][0]), CHECK_STUDY[case][1]
    if "parameters" in changes:
        save(changes.pop("parameters").apply(default_params()), tmp_path / "params.toml")
        changes["params"] = str(tmp_path / "params.toml")
    report, _ = Validation(ValidationConfig(**SHORT, **changes), tmp_path / "out").execute()
    failed = {c.name for c in report.checks if not c.passed}
    assert failed == expected, (failed, [(c.name, c.value) for c in report.checks])


def test_the_check_study_covers_every_check(nominal):
    """The study above names a failing perturbation for every check the validation makes (a new check without
    one fails here)."""
    _, report, _ = nominal
    covered = set().union(*(failing for _, failing in CHECK_STUDY.values()))
    assert covered == {c.name for c in report.checks}, {c.name for c in report.checks} - covered
