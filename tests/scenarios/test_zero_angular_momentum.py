"""``--zero-angular-momentum`` in the scissors scene: the centroidal momentum task lowers the
angular momentum about the CoM, and the JSON reports it."""

from __future__ import annotations

import json

from wbc.app.cli import main


def _momentum(tmp_path, *extra: str) -> dict:
    path = tmp_path / f"scissors{len(extra)}.json"
    args = ["run", "scissors", "--robot", "hubo2plus", "--solver", "hqp", "--dt", "0.002"]
    args += ["--duration", "1.0", "--no-files", "--quiet", "--json", str(path), *extra]
    assert main(args) == 0
    return json.loads(path.read_text())


def test_scissors_with_zero_angular_momentum_lowers_the_peak_angular_momentum(tmp_path):
    off = _momentum(tmp_path)
    on = _momentum(tmp_path, "--zero-angular-momentum")
    assert on["parameters"]["zero_angular_momentum"] is True
    assert off["fell"] is False and on["fell"] is False
    peak_off, peak_on = off["momentum"]["max_angular_Nms"], on["momentum"]["max_angular_Nms"]
    assert peak_off > 0.05  # the scene itself swings the arms: ‖L_c‖ of 0.09 N·m·s
    assert peak_on < 0.3 * peak_off, (peak_on, peak_off)
    assert on["momentum"]["mean_angular_Nms"] < 0.3 * off["momentum"]["mean_angular_Nms"]
    # the ECTS tasks keep tracking (within 0.1 mm in this run)
    for task in ("ects.absolute", "ects.relative"):
        assert on["tasks"][task]["max_position_error_m"] < 1e-3
