"""SSP 1.0 import and export (cosim/ssp, docs/ssp.md): the archives we write validate against the SSP schemas
fmpy ships; export then run reproduces the TOML run of every shipped scenario exactly; an SSP written by hand
(two C FMUs, parameter sets in a file, inline and at the system level, a connection) runs and gives the
amplifiers' closed-form responses; what the master cannot honour is refused by name with exit code 2."""
import json
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from lxml import etree

from flexsat.app.cli import main
from flexsat.cosim.runner import load_results, run_system
from flexsat.cosim.ssp import SCHEMA_DIR, SSD_NAME
from flexsat.cosim.ssp.write import export_ssp
from flexsat.cosim.system import check_system, load_system
from tests.test_master import amplifier_response

from conftest import REDUCED

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
SCENARIOS = sorted(SCENARIO_DIR.glob("*.toml"))
SOURCE = "disturbance_plant_beam1_force1"    # the impulse's source component (cosim/ssp/write.py)
WN = 314.15926535897932           # the C amplifier's natural frequency [rad/s] (tests/cfmu/modelDescription.xml)


def shortened(scenario: Path, folder: Path, stop_time: float) -> Path:
    """A copy of `scenario` in `folder` stopping at `stop_time` [s] (its open-loop twin left out)."""
    data = tomllib.loads(scenario.read_text())
    data["system"]["stop_time"] = stop_time
    data.get("metrics", {}).pop("open_loop", None)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / scenario.name
    path.write_text(tomli_w.dumps(data))
    return path


def validate(xsd: str, document: bytes) -> None:
    schema = etree.XMLSchema(etree.parse(str(SCHEMA_DIR / xsd)))
    doc = etree.fromstring(document)
    assert schema.validate(doc), schema.error_log


# --- export ---------------------------------------------------------------------------------------------------
def test_exported_ssd_and_ssv_validate_against_fmpys_ssp_schemas(tmp_path, fmu_cache):
    system = shortened(SCENARIO_DIR / "pd_rom_impulse.toml", tmp_path, 0.1)
    result = export_ssp(system, tmp_path / "pd.ssp", embed_fmus=True, fmu_dir=fmu_cache)
    with zipfile.ZipFile(result.path) as z:
        names = set(z.namelist())
        assert names == {SSD_NAME, "resources/plant.ssv", "resources/plant.fmu", "resources/ctrl.fmu",
                         f"resources/{SOURCE}.fmu"}
        validate("SystemStructureDescription.xsd", z.read(SSD_NAME))
        validate("SystemStructureParameterValues.xsd", z.read("resources/plant.ssv"))
        ssd = etree.fromstring(z.read(SSD_NAME))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    written = {(c.get("startElement") + "." + c.get("startConnector"), c.get("endElement") + "." +
                c.get("endConnector")) for c in ssd.findall(".//ssd:Connection", ns)}
    coupled = {(a.name, b.name) for a, b in check_system(load_system(system), fmu_cache).connections}
    assert len(coupled) == 22           # 6 sensors, 3 rates, 4 quaternion to ctrl; 9 commands back
    assert written == coupled | {(f"{SOURCE}.beam1.force1", "plant.beam1.force1")}   # and the disturbance
    assert any(SOURCE in n for n in result.notes)


def test_fmpy_reads_our_archive(tmp_path, fmu_cache):
    """FMPy's own SSD reader (used by fmpy.ssp.simulate_ssp) reads the components and connections we write."""
    from fmpy.ssp.ssd import read_ssd
    system = shortened(SCENARIO_DIR / "pd_rom_impulse.toml", tmp_path, 0.1)
    path = export_ssp(system, tmp_path / "pd.ssp", embed_fmus=True, fmu_dir=fmu_cache).path
    ssd = read_ssd(str(path))
    assert [c.name for c in ssd.system.elements] == ["plant", "ctrl", SOURCE]
    assert [c.source for c in ssd.system.elements] == ["resources/plant.fmu", "resources/ctrl.fmu",
                                                       f"resources/{SOURCE}.fmu"]
    assert len(ssd.system.connections) == 23


def test_fmpy_simulate_ssp_applies_the_disturbance_of_our_archive(tmp_path, fmu_cache):
    """docs/ssp.md: a plain importer gets the disturbance too (the source FMU): the impulse's peak tip deflection
    (undisturbed it was 5e-6 m), larger than ours by FMPy's stepping (Jacobi: the controller acts one step late,
    from zero inputs in its first step; measured 26.5 mm against 20.6 mm)."""
    from fmpy.ssp.simulation import simulate_ssp
    system = shortened(SCENARIO_DIR / "pd_rom_impulse.toml", tmp_path, 0.3)
    path = export_ssp(system, tmp_path / "pd.ssp", embed_fmus=True, fmu_dir=fmu_cache).path
    rows = simulate_ssp(str(path), stop_time=0.3, step_size=0.01)
    assert len(rows) == 30
    run_system(path, tmp_path / "ours", fmu_cache)
    ours = np.max(np.abs(load_results(tmp_path / "ours")[1]["plant.beam1.tip_deflection"]))
    theirs = np.max(np.abs(rows["plant.beam1.tip_deflection"]))
    assert ours > 5e-3 and ours < theirs < 1.5 * ours, (theirs, ours)


# --- round trip ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scenario", SCENARIOS, ids=[s.stem for s in SCENARIOS])
@pytest.mark.parametrize("embed", [True, False])
def test_export_then_run_gives_the_results_of_the_toml_run(tmp_path, fmu_cache, scenario, embed):
    system = shortened(scenario, tmp_path, 0.3)
    archive = export_ssp(system, tmp_path / "x.ssp", embed_fmus=embed, fmu_dir=fmu_cache).path
    direct = run_system(system, tmp_path / "toml", fmu_cache)
    again = run_system(archive, tmp_path / "ssp", fmu_cache)
    assert direct.ok and again.ok
    assert (tmp_path / "toml" / "results.csv").read_bytes() == (tmp_path / "ssp" / "results.csv").read_bytes()
    assert direct.summary["metrics"] == again.summary["metrics"]


@pytest.mark.validation
@pytest.mark.parametrize("scenario", SCENARIOS, ids=[s.stem for s in SCENARIOS])
def test_round_trip_over_the_whole_scenario(tmp_path, fmu_cache, scenario):
    system = shortened(scenario, tmp_path, 2.0 if REDUCED else tomllib.loads(scenario.read_text())["system"]
                       ["stop_time"])
    archive = export_ssp(system, tmp_path / "x.ssp", embed_fmus=True, fmu_dir=fmu_cache).path
    assert main(["run", str(system), "--out", str(tmp_path / "toml"), "--fmu-cache", str(fmu_cache)]) == 0
    assert main(["run", str(archive), "--out", str(tmp_path / "ssp"), "--fmu-cache", str(fmu_cache)]) == 0
    assert (tmp_path / "toml" / "results.csv").read_bytes() == (tmp_path / "ssp" / "results.csv").read_bytes()


def test_export_ssp_command(tmp_path, fmu_cache, capsys):
    system = shortened(SCENARIO_DIR / "pd_rom_impulse.toml", tmp_path, 0.1)
    out = tmp_path / "pd.ssp"
    assert main(["export-ssp", str(system), "--out", str(out), "--fmu-cache", str(fmu_cache)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    with zipfile.ZipFile(out) as z:                      # without --embed-fmus: file: URIs, no FMU inside
        assert not any(n.endswith(".fmu") for n in z.namelist())
        assert b'source="file:///' in z.read(SSD_NAME)
    assert main(["export-ssp", str(system), "--out", str(tmp_path / "pd.zip")]) == 2
    assert "an SSP archive is named *.ssp" in capsys.readouterr().err


# --- an SSP written by hand --------------------------------------------------------------------------------------
HEAD = ('<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="chain">')


def parameter_set(values: dict, units: dict | None = None) -> str:
    units = units or {}
    rows = "".join(f'<ssv:Parameter name="{k}"><ssv:Real value="{v}"'
                   f'{f" unit={chr(34)}{units[k]}{chr(34)}" if k in units else ""}/></ssv:Parameter>'
                   for k, v in values.items())
    return (f'<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
            f'version="1.0" name="p"><ssv:Parameters>{rows}</ssv:Parameters></ssv:ParameterSet>')


def component(name: str, bindings: str = "", unit: str = "V") -> str:
    connectors = "".join(f'<ssd:Connector name="{k}" kind="{kind}"><ssc:Real unit="{unit}"/></ssd:Connector>'
                         for k, kind in (("u", "input"), ("y", "output")))
    return (f'<ssd:Component name="{name}" source="resources/{name}.fmu"><ssd:Connectors>{connectors}'
            f'</ssd:Connectors>{bindings}</ssd:Component>')


def chain_ssd(first_binding='<ssd:ParameterBinding source="resources/first.ssv"/>', connection=None,
              second_unit="V", system_set=None, extra_elements="") -> str:
    second_binding = (f'<ssd:ParameterBinding><ssd:ParameterValues>{parameter_set({"gain": 2.0})}'
                      '</ssd:ParameterValues></ssd:ParameterBinding>')
    system = (f'<ssd:ParameterBindings><ssd:ParameterBinding prefix="second."><ssd:ParameterValues>'
              f'{system_set or parameter_set({"damping_ratio": 0.5})}</ssd:ParameterValues></ssd:ParameterBinding>'
              '</ssd:ParameterBindings>')
    connection = connection or '<ssd:Connection startElement="first" startConnector="y" endElement="second" ' \
                               'endConnector="u"/>'
    return (f'{HEAD}<ssd:System name="chain">{system}<ssd:Elements>'
            f'{component("first", f"<ssd:ParameterBindings>{first_binding}</ssd:ParameterBindings>")}'
            f'{component("second", f"<ssd:ParameterBindings>{second_binding}</ssd:ParameterBindings>", second_unit)}'
            f'{extra_elements}</ssd:Elements><ssd:Connections>{connection}</ssd:Connections></ssd:System>'
            '<ssd:DefaultExperiment startTime="0" stopTime="0.05"/></ssd:SystemStructureDescription>')


@pytest.fixture
def amplifiers(c_fmu):
    """Two builds of the C amplifier FMU (different model identifiers, so two libraries)."""
    return {"first": c_fmu(), "second": c_fmu(state=False)}


def write_ssp(path: Path, ssd: str, fmus: dict, first_ssv: str | None = None) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr(SSD_NAME, ssd)
        for name, fmu in fmus.items():
            z.write(fmu, f"resources/{name}.fmu")
        z.writestr("resources/first.ssv", first_ssv or parameter_set({"u": 1.0, "limit": 0.8}, {"u": "V"}))
    return path


def test_a_hand_built_ssp_runs_with_its_parameters_and_connection(tmp_path, amplifiers):
    """first: a 1 V step held on its input by a parameter set in resources/, clamped at 0.8 V; second: gain 2
    (inline binding) and damping 0.5 (system-level binding with a prefix), fed by first. The step is the FMUs'
    default stepSize (1 ms, SSP 1.0 has none). Each output is its filter's closed-form response (test_master)."""
    ssd = chain_ssd()
    validate("SystemStructureDescription.xsd", ssd.encode())
    path = write_ssp(tmp_path / "chain.ssp", ssd, amplifiers)
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["result"]["steps"] == 50
    _, s = load_results(out)
    first = amplifier_response(np.ones(51), 0.001, 1.0, WN, 0.7, 0.8)
    assert np.max(first) == 0.8                                   # the clamp is reached: limit was bound
    assert np.allclose(s["first.y"], first, rtol=0, atol=1e-4)
    assert np.array_equal(s["second.u"][1:], s["first.y"][1:])    # the connection, Gauss-Seidel
    second = amplifier_response(s["second.u"], 0.001, 2.0, WN, 0.5, 100.0)
    assert np.allclose(s["second.y"], second, rtol=0, atol=1e-4)
    assert not np.allclose(second, amplifier_response(s["second.u"], 0.001, 2.0, WN, 0.7, 100.0), atol=1e-3)


# --- what is refused, by name, exit 2 -----------------------------------------------------------------------------
@pytest.mark.parametrize("change, expected", [
    (dict(fmus={"first"}), "Component 'second': FMU 'resources/second.fmu' is missing from the archive"),
    (dict(connection='<ssd:Connection startElement="first" startConnector="out" endElement="second" '
                     'endConnector="u"/>'), "unknown connector 'out' of 'first'; its connectors are ['u', 'y']"),
    (dict(first_ssv=parameter_set({"gian": 1.0})), "fmus.first.parameters: FMU 'first' has no variable 'gian'; did you mean gain?"),
    (dict(first_ssv=parameter_set({"u": 1.0}, {"u": "mV"})), "parameter 'u' in 'mV' but the variable is in 'V'"),
    (dict(system_set=parameter_set({"u": 1.0}, {"u": "mV"})),
     "parameter 'second.u' in 'mV' but the variable is in 'V'"),
    (dict(connection='<ssd:Connection startElement="first" startConnector="y" endElement="second" '
                     'endConnector="u"><ssc:LinearTransformation factor="2"/></ssd:Connection>'),
     "LinearTransformation is not supported"),
    (dict(second_unit="mV"), "'V' to 'mV' needs a unit conversion, which is not supported"),
    (dict(extra_elements='<ssd:System name="inner"/>'), "nested system 'inner' is not supported"),
    (dict(first_binding='<ssd:ParameterBinding source="resources/first.ssv"><ssd:ParameterMapping '
                        'source="m.ssm"/></ssd:ParameterBinding>'), "parameter mappings are not supported"),
])
def test_what_the_master_cannot_honour_is_refused_by_name(tmp_path, amplifiers, capsys, change, expected):
    kept = change.pop("fmus", set(amplifiers))
    fmus = {k: v for k, v in amplifiers.items() if k in kept}
    first_ssv = change.pop("first_ssv", None)
    path = write_ssp(tmp_path / "bad.ssp", chain_ssd(**change), fmus, first_ssv)
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and expected in err, err
    assert json.loads((out / "summary.json").read_text())["result"]["status"] == "invalid"


def test_an_archive_without_a_system_structure_is_named(tmp_path, capsys):
    path = tmp_path / "empty.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("resources/readme.txt", "no ssd")
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 2
    assert "'SystemStructure.ssd' is not in the archive" in capsys.readouterr().err
    (tmp_path / "junk.ssp").write_text("not a zip")
    assert main(["run", str(tmp_path / "junk.ssp"), "--out", str(tmp_path / "run2")]) == 2
    assert "cannot open the SSP archive" in capsys.readouterr().err
