"""Parameter set: Table I defaults, TOML round trip, errors that name the field."""
import numpy as np
import pytest

from flexsat.core import params as P


def test_table_one_defaults(params):
    b = params.beams[0]
    assert (b.length, b.width, b.thickness) == (1.0, 0.3, 2e-3)
    assert b.second_moment == pytest.approx(2.0e-10)
    assert b.bending_stiffness == pytest.approx(13.8)
    assert b.mass == pytest.approx(1.62)
    assert [(p.start, p.end) for p in b.patches] == [(0.1, pytest.approx(0.2)), (0.5, 0.6), (0.9, 1.0)]
    assert params.beams[0].patches[0].d31 == -1.75e-10


def test_plate_rigidity_option_raises_frequencies_by_one_over_sqrt_one_minus_nu_squared(params):
    b = params.beams[0]
    b.rigidity_model = "plate"
    assert b.bending_stiffness == pytest.approx(15.49, rel=1e-3)
    assert np.sqrt(b.bending_stiffness / 13.8) == pytest.approx(1.0593, rel=1e-4)


def test_paper_inertia_is_not_a_rigid_body_and_the_consistent_one_is():
    def triangle_ok(J):
        a, b, c = np.linalg.eigvalsh(np.asarray(J))
        return a + b >= c
    assert not triangle_ok(P.PAPER_INERTIA)
    assert triangle_ok(P.CONSISTENT_INERTIA)
    J = P.default_params("consistent").hub.inertia
    assert J[0][0] == 1.2 and J[2][2] == 4.0


def test_toml_round_trip(tmp_path, params):
    params.beams[1].damping_ratio = 0.02
    params.beams[0].patches[2].voltage_max = 150.0
    path = tmp_path / "sat.toml"
    P.save(params, path)
    again = P.load(path)
    assert again == params


def test_partial_file_takes_defaults(tmp_path):
    path = tmp_path / "sat.toml"
    path.write_text("[hub]\nmass = 50.0\n")
    p = P.load(path)
    assert p.hub.mass == 50.0 and len(p.beams) == 2 and p.beams[1].root == [0.0, -0.25, 0.0]


@pytest.mark.parametrize("text, field", [
    ("[hub]\nmass = -1.0\n", "hub.mass"),
    ("[hub]\ninertia = [[1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]]\n", "hub.inertia"),
    ("[hub]\nmas = 1.0\n", "mas"),
    ("[wheels]\ntorque_max = 'big'\n", "wheels.torque_max"),
])
def test_bad_values_are_rejected_by_name(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(P.ParameterError, match=field.replace(".", r"\.")):
        P.load(path)


def test_bad_beam_and_patch_values_name_the_field(params):
    data = params.to_dict()
    data["beams"][0]["thickness"] = -2e-3
    with pytest.raises(P.ParameterError, match=r"beams\[0\]\.thickness"):
        P.from_dict(data)
    data = params.to_dict()
    data["beams"][1]["patches"][2]["end"] = 1.2
    with pytest.raises(P.ParameterError, match=r"beams\[1\]\.patches\[2\].*lie on the beam"):
        P.from_dict(data)
    data = params.to_dict()
    data["beams"][0]["patches"][1]["start"] = 0.15
    with pytest.raises(P.ParameterError, match="overlap"):
        P.from_dict(data)
    data = params.to_dict()
    data["beams"][0]["deflection"] = [0.0, 1.0, 0.0]
    with pytest.raises(P.ParameterError, match="perpendicular"):
        P.from_dict(data)


def test_missing_and_malformed_files_are_reported(tmp_path):
    with pytest.raises(P.ParameterError, match="no such parameter file"):
        P.load(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[hub\n")
    with pytest.raises(P.ParameterError, match="not valid TOML"):
        P.load(bad)
