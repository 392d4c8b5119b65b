"""`flexsat compare` (docs/compare.md): its reduced form runs every controller on the nominal and the perturbed truth
and the robustness sweep, and its metrics.json holds what the issue asks for; the configuration is checked."""
import json
import math

import pytest

from flexsat.app.cli import main
from flexsat.app.compare import paper_claims
from flexsat.app.compare_config import DEFAULT_CONTROLLERS, CompareConfig, ConfigError, load_config

PER_RUN = {"rms_tip_m", "peak_tip_m", "settling_time_s", "rms_voltage_v", "peak_voltage_v", "saturation_fraction",
           "attitude_rms_rad", "modal_rms", "modal_force_rate_rms", "reduction_percent"}


@pytest.mark.validation
def test_reduced_compare_holds_every_controller_on_both_plants(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FLEXSAT_REDUCED", "1")
    out = tmp_path / "compare"
    assert main(["compare", "--out", str(out), "--workers", "1"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert (out / "report.html").is_file() and (out / "sweep" / "report.html").is_file()
    assert set(m["closed_loop"]) == {"impulse"}                      # the reduced form: the impulse only
    loop = m["closed_loop"]["impulse"]
    assert set(loop) == set(DEFAULT_CONTROLLERS)
    for ctrl, plants in loop.items():
        assert set(plants) == {"truth", "truth_perturbed"}
        for plant, e in plants.items():
            assert PER_RUN <= set(e), (ctrl, plant)
            assert 0 < e["rms_tip_m"] <= e["peak_tip_m"]
            assert e["peak_voltage_v"] <= 100.0 and 0.0 <= e["saturation_fraction"] <= 1.0
            assert len(e["modal_rms"]["beam1"]) == 3 and len(e["modal_force_rate_rms"]) == 3
        # the perturbed truth is another plant: a softer beam moves every controller's response
        assert plants["truth_perturbed"]["rms_tip_m"] != plants["truth"]["rms_tip_m"]
    for plant in ("truth", "truth_perturbed"):      # every controller damps the impulse against its open loop
        open_rms = m["open_loop"]["impulse"][plant]["rms_tip_m"]
        assert all(loop[c][plant]["rms_tip_m"] < open_rms for c in loop)
    sweep = m["sweep"]
    assert not sweep["failed"]
    for ctrl in DEFAULT_CONTROLLERS:
        s = sweep["controllers"][ctrl]
        assert s["cases"] == 2
        assert s["worst"]["rms_tip_m"] >= s["mean"]["rms_tip_m"] > 0
        assert s["worst"]["reduction_percent"] <= s["mean"]["reduction_percent"]
    factors = [c["values"] for c in sweep["controllers"]["pd"]["per_case"]]
    assert all(0.8 <= v["plant.params.beams[*].youngs_modulus:factor"] <= 1.0 for v in factors)
    assert m["claims"] and {c["verdict"] for c in m["claims"]} <= {"holds", "does not hold",
                                                                   "not measurable (neither settles)"} | {
        c["verdict"] for c in m["claims"] if c["verdict"].startswith("does not hold (better in")}
    assert "paper claims:" in capsys.readouterr().out


def _loops(a_rms, b_rms):
    entry = lambda rms: {"rms_tip_m": rms, "settling_time_s": math.inf,                 # noqa: E731
                         "modal_rms": {"beam1": [rms, rms, rms]}, "modal_force_rate_rms": [1.0, 1.0, 1.0]}
    return {"closed_loop": {"impulse": {"nmpc": {p: entry(a_rms) for p in ("truth", "truth_perturbed")},
                                        "pd": {p: entry(b_rms) for p in ("truth", "truth_perturbed")}}}}


def test_a_claim_holds_only_on_a_strict_improvement():
    """Equal numbers do not make a claim hold; neither settling is 'not measurable', never 'holds'."""
    rows = paper_claims(_loops(0.004, 0.005), ["pd", "nmpc"])
    rms = [r for r in rows if "RMS tip" in r["claim"]]
    assert rms and all(r["verdict"] == "holds" for r in rms)
    rows = paper_claims(_loops(0.005, 0.005), ["pd", "nmpc"])
    assert all(r["verdict"] != "holds" for r in rows if "RMS tip" in r["claim"] or "smoother" in r["claim"])
    assert all(r["verdict"].startswith("not measurable") for r in rows if "settling" in r["claim"])


def test_bad_configuration_names_the_field(tmp_path):
    path = tmp_path / "compare.toml"
    path.write_text('controllers = ["pd", "hinf"]\nduration = -1.0\n[disturbances]\nthunder = 1.0\n')
    with pytest.raises(ConfigError) as err:
        load_config(path)
    text = str(err.value)
    assert "controllers[1]" in text and "hinf" in text and "duration" in text and str(path) in text
    assert main(["compare", "--config", str(path), "--out", str(tmp_path / "o")]) == 2


def test_the_reduced_form_and_the_uncertainty_set():
    reduced = CompareConfig().reduced()
    assert reduced.duration == 2.0 and list(reduced.disturbances) == ["impulse"] and reduced.sweep.samples == 2
    assert reduced.controllers == DEFAULT_CONTROLLERS
    assert CompareConfig().duration == 30.0 and set(CompareConfig().disturbances) == {"impulse", "sine", "random"}
