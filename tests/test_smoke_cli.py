import json

from cosim.cli import main


def test_modes_json_clamped_gives_euler_bernoulli(capsys):
    assert main(["modes", "--clamped", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plant"] == "rom" and out["clamped"] is True
    assert abs(out["frequencies_hz"][0] - 1.6333) < 1e-3
