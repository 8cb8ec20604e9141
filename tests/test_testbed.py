"""The virtual single-wheel test bed and `rover-dyn wheel`; trends against the CMU data."""

import json
import math

import numpy as np
import pytest

from rover_dyn.cli import main
from rover_dyn.errors import ParameterError
from rover_dyn.fileio import MANIFEST
from rover_dyn.soil import WheelParameters, soil_preset, wheel_preset
from rover_dyn.terramechanics import ContactModel, quasi_static_sinkage
from rover_dyn.testbed import compare_measured, evaluate, sweep
from rover_dyn.wheel_data import load_wheel_data


def test_operating_point_json(capsys):
    assert (
        main(["wheel", "--soil", "jfr2007", "--load", "64.68", "--slip", "0.3", "--slip-angle-deg", "10", "--json"])
        == 0
    )
    obj = json.loads(capsys.readouterr().out)
    for key in ("sinkage_m", "Fx_N", "Fy_N", "Fy_shear_N", "Fy_bulldozing_N", "Fz_N", "T_Nm"):
        assert math.isfinite(obj[key])
    assert obj["Fz_N"] == pytest.approx(64.68, rel=1e-9)  # quasi-static sinkage carries the load
    assert obj["Fy_N"] == pytest.approx(obj["Fy_shear_N"] + obj["Fy_bulldozing_N"], rel=1e-12)


def test_given_sinkage_and_effect_switches(capsys):
    main(["wheel", "--slip", "0.3", "--slip-angle-deg", "10", "--sinkage-m", "0.015", "--json"])
    full = json.loads(capsys.readouterr().out)
    main(
        [
            "wheel",
            "--slip",
            "0.3",
            "--slip-angle-deg",
            "10",
            "--sinkage-m",
            "0.015",
            "--no-effects",
            "bulldozing",
            "--json",
        ]
    )
    nob = json.loads(capsys.readouterr().out)
    assert full["sinkage_m"] == nob["sinkage_m"] == 0.015
    assert nob["Fy_bulldozing_N"] == 0.0 and full["Fy_bulldozing_N"] > 0.0
    assert nob["Fy_shear_N"] == pytest.approx(full["Fy_shear_N"], rel=1e-12)


def test_bad_cli_input_is_a_clear_error(capsys):
    assert main(["wheel", "--slip", "1.5", "--json"]) == 2
    assert "s = 1.5" in capsys.readouterr().err
    assert main(["wheel", "--soil", "mars", "--slip", "0.1"]) == 2
    assert "unknown soil preset (or soil file) 'mars'" in capsys.readouterr().err
    assert main(["wheel", "--effects", "nonsense", "--slip", "0.1"]) == 2
    assert "unknown effect" in capsys.readouterr().err


def test_seed_sweep_writes_csv_and_plots(tmp_path, capsys):
    assert main(["wheel", "--out", str(tmp_path)]) == 0
    lines = (tmp_path / "wheel_sweep.csv").read_text().strip().splitlines()
    assert len(lines) == 1 + 10 * 5
    header = lines[0].split(",")
    assert header[:3] == ["slip", "slip_angle_deg", "load_N"]
    for name in ("wheel_sweep.png", "wheel_force_maps.png", "wheel_summary.json"):
        assert (tmp_path / name).stat().st_size > 1000 or name.endswith(".json")


def test_sweep_matches_pointwise_evaluation():
    m = ContactModel(soil_preset("jfr2007"), wheel_preset("seed"))
    res = sweep(m)
    i, j = 3, 4  # beta = 12°, s = 0.4
    one = evaluate(m, 0.4, math.radians(12), load=64.7)
    assert res.table["Fx_N"][i, j] == pytest.approx(one["Fx_N"][0], rel=1e-12)


def test_cmu_trends_in_data_and_model(shared_data):
    """Trend checks against the CMU smooth-wheel data (data README, 'Checks'): F_y rises with
    beta at every slip; F_y falls with slip for beta <= 45° (beyond skid, s >= 0). The model
    (cmu-sand preset, K10-mini wheel, each row at its own measured load) shows the same trends
    up to beta = 45° and ranks the rows' F_y the same way (Spearman > 0.8). Beyond 45° the
    model's F_y saturates (within ~1.5 N) while the measured one keeps rising: the data's
    sinkage there exceeds the radius (soil pushed aside), which the law does not model —
    a known discrepancy, left to the discrepancy workflow."""
    from scipy.stats import spearmanr

    data = load_wheel_data(shared_data / "cmu_3dterra_smooth.csv")
    model = ContactModel(soil_preset("cmu-sand"), wheel_preset("cmu-k10-smooth"))
    cmp = compare_measured(model, data)
    beta_deg = np.round(np.degrees(data.slip_angle)).astype(int)
    labels = data.numeric["vry_file_label"].astype(int)
    for source, fy in (("data", data.channels["Fy_N"]), ("model", cmp["pred"]["Fy_N"])):
        # rises with beta at every rim-speed label (same slip condition)
        beta_max = 90 if source == "data" else 45
        for lab in np.unique(labels):
            sel = (labels == lab) & (beta_deg <= beta_max)
            order = np.argsort(beta_deg[sel])
            assert (np.diff(fy[sel][order]) > -0.5).all(), (source, lab)
        # falls with slip for 15 <= beta <= 45 over driving slips
        for b in (15, 30, 45):
            sel = (beta_deg == b) & (data.slip >= 0)
            order = np.argsort(data.slip[sel])
            y = fy[sel][order]
            assert y[-1] < y[0] and spearmanr(np.arange(y.size), y).statistic < -0.8, (source, b)
    rho = spearmanr(data.channels["Fy_N"], cmp["pred"]["Fy_N"]).statistic
    assert rho > 0.8


def test_wheel_radius_in_millimetres_is_named(capsys):
    """A radius of 90 (mm typed as m) gave T = 11201 N m without a word: now exit 2, naming
    the flag, the value and the reading in millimetres."""
    assert main(["wheel", "--wheel-radius-m", "90", "--slip", "0.3", "--json"]) == 2
    err = capsys.readouterr().err
    assert "--wheel-radius-m = 90.0" in err and "millimetres" in err and "0.09 m" in err
    assert main(["wheel", "--wheel-width-m", "110", "--slip", "0.3"]) == 2
    assert "--wheel-width-m = 110.0" in capsys.readouterr().err
    assert main(["wheel", "--grouser-height-m", "5", "--slip", "0.3"]) == 2
    assert "0.005 m" in capsys.readouterr().err
    # plausible dimensions in metres still work
    assert main(["wheel", "--wheel-radius-m", "0.25", "--wheel-width-m", "0.4", "--slip", "0.3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["wheel_radius_m"] == 0.25


def test_out_that_is_a_file_is_refused_before_computing(tmp_path, capsys):
    afile = tmp_path / "notes.txt"
    afile.write_text("mine")
    assert main(["wheel", "--out", str(afile)]) == 2
    assert "--out" in capsys.readouterr().err
    assert afile.read_text() == "mine"
    assert main(["wheel", "--out", str(afile / "sub")]) == 2
    assert "is a file" in capsys.readouterr().err


def test_sweep_outputs_are_the_only_files_written(tmp_path, capsys):
    """An existing folder is added to, not replaced; the summary is strict JSON."""
    (tmp_path / "keep.txt").write_text("mine")
    assert main(["wheel", "--slips", "0,0.5", "--slip-angles-deg", "0,8", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "keep.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        MANIFEST,  # the hidden record of what rover-dyn wrote (rover_dyn.fileio)
        "keep.txt",
        "wheel_force_maps.png",
        "wheel_summary.json",
        "wheel_sweep.csv",
        "wheel_sweep.png",
    ]
    summary = json.loads((tmp_path / "wheel_summary.json").read_text())
    assert summary["n_points"] == 4 and summary["load_N"] == 64.7
    rows = (tmp_path / "wheel_sweep.csv").read_text().strip().splitlines()
    assert len(rows) == 5 and rows[1].split(",")[:3] == ["0", "0", "64.7"]


def test_negative_sinkage_and_empty_slip_items_are_refused(tmp_path, capsys):
    # QA: --sinkage-m -1 gave all-zero forces with exit 0; 0 is legitimate (touching, no contact)
    assert main(["wheel", "--slip", "0.3", "--sinkage-m", "-1", "--json"]) == 2
    assert "--sinkage-m = -1.0" in capsys.readouterr().err
    assert main(["wheel", "--slip", "0.3", "--sinkage-m", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["Fz_N"] == 0.0
    model = ContactModel(soil_preset("jfr2007"), wheel_preset("seed"))
    with pytest.raises(ParameterError, match="sinkage"):
        evaluate(model, [0.1, 0.2], 0.0, sinkage=[0.01, -0.01])
    # QA: --slips '' fell back to the default and '0.1,,0.2' dropped the empty item
    for argv in (["--slips", ""], ["--slips", "0.1,,0.2"], ["--slips", "0.1,"], ["--slip-angles-deg", ""]):
        assert main(["wheel", *argv, "--out", str(tmp_path / "o")]) == 2
        assert f"{argv[0]} = " in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["--slip-angle-deg", "10"], "--slip-angle-deg"),  # ran the sweep over the default angles
        (["--slip", "0.2", "--slips", "0,0.5"], "--slips"),
        (["--slip", "0.2", "--slip-angles-deg", "0,5"], "--slip-angles-deg"),
        (["--sinkage-m", "0.01", "--measured", "DATA"], "--measured"),  # only its median load was used
        (["--slip", "0.3", "--out", "OUT"], "--out"),  # created an empty directory
        (["--slip", "0.3", "--rim-speed-m-s", "1"], "--rim-speed-m-s"),
        (["--passes", "2", "--slip", "0.2", "--slips", "0.1"], "--slips"),
        (["--shear-origin", "floor"], "--shear-origin"),  # the sweep
        (["--rim-speed-m-s", "nan"], "--rim-speed-m-s"),
        (["--rim-speed-m-s", "-1"], "--rim-speed-m-s"),
    ],
)
def test_a_flag_the_chosen_test_would_ignore_is_refused(argv, flag, tmp_path, capsys):
    """QA 9: `rover-dyn wheel` chooses its test from the flags (--passes: multi-pass, --slip or
    --sinkage-m: one operating point, else the sweep); a flag of another test was accepted and
    ignored (exit 0). Now exit 2 naming the flag, once prefixed with the command, before any
    --out is made; the rim speed is checked (NaN was written as null)."""
    data = tmp_path / "m.csv"
    data.write_text("slip,slip_angle_deg,load_N,Fx_N\n0.1,0,60,5\n0.2,0,60,6\n")
    out = tmp_path / "out"
    argv = [str(data) if a == "DATA" else str(out) if a == "OUT" else a for a in argv]
    assert main(["wheel", *argv, "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and cap.err.startswith(f"rover-dyn wheel: error: {flag} = ")
    assert cap.err.count("rover-dyn wheel") == 1 and "Traceback" not in cap.err
    assert not out.exists()


def test_slip_angles_out_of_range_are_named_in_degrees(tmp_path, capsys):
    """QA9: --slip-angle-deg 400 was refused by the law as 'beta = 6.98 [rad]' (wheel 0), a
    unit the user did not type; now the flag is named with its value and range in degrees,
    for the operating point and the sweep, before anything is written."""
    for argv in (
        ["--slip", "0.2", "--slip-angle-deg", "400"],
        ["--slip", "0.2", "--slip-angle-deg", "nan"],
        ["--slip-angles-deg", "0,-91", "--out", str(tmp_path / "o")],
    ):
        assert main(["wheel", *argv]) == 2
        err = capsys.readouterr().err
        assert "slip-angle" in err and "[deg]" in err and "rad" not in err, err
    assert not (tmp_path / "o").exists()
    assert main(["wheel", "--slip", "0.2", "--slip-angle-deg", "90", "--json"]) == 0


def test_evaluate_takes_the_lateral_ratio_for_the_sinkage_too():
    """Where the velocities are known (lateral_ratio), the quasi-static sinkage is found with
    them, as the calibration's predictions find it: the forces and the sinkage of one state.
    (The sinkage ignored it before: with resultant_shear on, 15.44 mm at |v_y|/(r omega) = 1
    was reported as 15.48 mm, the sinkage of (1 - s) tan(beta) = 0.)"""
    soil = soil_preset("cmu-sand").replace(resultant_shear=0.7, side_entry=0.5)
    model = ContactModel(soil, WheelParameters(radius=0.058, width=0.05))
    for lat in (0.1, 1.0, 10.0):
        got = evaluate(model, 1.0, 1.4, load=19.5, lateral_ratio=lat)["sinkage_m"][0]
        ref = quasi_static_sinkage(
            model, np.array([19.5]), np.array([1.0]), np.array([1.4]), lateral_ratio=np.array([lat])
        )[0]
        assert got == ref
        assert abs(got - quasi_static_sinkage(model, np.array([19.5]), np.array([1.0]), np.array([1.4]))[0]) > 1e-6
