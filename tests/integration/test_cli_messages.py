"""What ``tremorsim`` says when it is used wrongly: each message blames the right thing,
suggests near names, shows no traceback or source line, and comes before any work starts."""
import pytest

from tremorsim.cli import main
from tremorsim.run import load_scenario


def error_of(capsys, *argv, code=2) -> str:
    assert main(list(argv)) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err and ".py:" not in err  # no internals for a user's mistake
    return err


def test_a_misspelt_override_is_blamed_on_the_override_with_a_suggestion(capsys):
    err = error_of(capsys, "run", "mpc_tracking", "--set", "plant.hand_presett=cad", "--stop-time", "1")
    assert "mpc_tracking.toml with the override(s) plant.hand_presett='cad': 1 problem(s)" in err
    assert "override plant.hand_presett: WristPlant has no variable 'hand_presett' (did you mean hand_preset?)" in err


def test_a_part_of_a_parameter_name_is_enough_for_a_suggestion(capsys):
    err = error_of(capsys, "run", "posture_tremor_mpc", "--set", "controller.kp=1")
    assert "MPCController has no variable 'kp' (did you mean pd_kp_rud, pd_kp_fe?)" in err


def test_a_boolean_says_its_values(capsys):
    err = error_of(capsys, "run", "pd_posture", "--set", "plant.with_exoskeleton=yes")
    assert "with_exoskeleton is Boolean (true or false), got str 'yes'" in err


def test_a_misspelt_scenario_gets_the_near_name_not_the_whole_list(capsys):
    err = error_of(capsys, "run", "pd_postur")
    assert "(did you mean pd_posture?); `tremorsim scenarios` lists all" in err
    assert "measured_tracking_user_intent" not in err


def test_a_missing_fmu_file_is_one_problem_not_one_per_use(tmp_path, capsys):
    path = tmp_path / "missing.toml"
    path.write_text('stop_time = 1.0\nrecord = ["controller.tau_exo_*"]\n[fmus.plant]\nfmu = "WristPlant"\n'
                    '[fmus.controller]\nfmu = "nothere/MPCController.fmu"\n'
                    '[[connections]]\nfrom = "plant.*"\nto = "controller.*"\n')
    err = error_of(capsys, "run", str(path))
    assert "1 problem(s)" in err and "no such FMU file" in err and "no FMU instance" not in err


def test_a_missing_tremor_record_is_refused_at_load(tmp_path, capsys):
    missing = tmp_path / "nope.csv"
    err = error_of(capsys, "run", "posture_tremor_mpc", "--set", "tremor.mode=replay",
                   "--set", f"tremor.record_file={missing}", "--out", str(tmp_path / "run"))
    assert f"tremor.record_file = '{missing}': no such file" in err
    assert not (tmp_path / "run").exists()  # refused before the run folder is made


def test_a_predictor_told_another_delay_is_one_line(capsys):
    err = error_of(capsys, "run", "posture_tremor_mpc_bmflc", "--set", "predictor.tremor_delay=0.01")
    assert err.count("predictor.tremor_delay = 0.01 s but tremor.tremor_delay = 0.005 s") == 1


def test_an_exoskeleton_plant_under_a_forearm_controller_is_warned_at_load():
    scenario = load_scenario("pd_posture", {"plant.with_exoskeleton": True})
    assert any("plant.with_exoskeleton = true but controller.with_exoskeleton = false" in w
               for w in scenario.warnings)
    assert not load_scenario("pd_posture").warnings


def test_run_ends_with_a_metrics_summary_and_keeps_notes_behind_verbose(tmp_path, capsys):
    assert main(["run", "posture_tremor_mpc_hold", "--stop-time", "2", "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "note:" not in out and "--verbose prints them" in out
    assert "metrics over t = 1-2 s, RUD / FE:" in out and "counter-tremor" in out
    assert len(out.strip().splitlines()) <= 12  # one screen
    assert main(["run", "pd_posture", "--stop-time", "1.5", "--out", str(tmp_path / "b"), "--verbose"]) == 0
    assert "note: plant: " in capsys.readouterr().out


@pytest.mark.parametrize("argv,message", [
    (["--stop-time", "1"], "stop time must be at least 3 s"),
    (["--tremors", "S9"], "tremors: unknown 'S9'; choose from S1, S2, S3, S4, S5, harmonic"),
    (["--record", "nope.csv"], "record nope.csv: no such file"),
])
def test_demo_arguments_are_checked_before_anything_runs(tmp_path, capsys, argv, message):
    out = tmp_path / "demo"
    err = error_of(capsys, "demo", "--out", str(out), *argv)
    assert message in err
    assert not out.exists()


def test_demo_refuses_a_folder_it_did_not_write(tmp_path, capsys):
    (tmp_path / "mine.txt").write_text("keep me")
    err = error_of(capsys, "demo", "--out", str(tmp_path))
    assert "holds files the demo did not write" in err
    assert (tmp_path / "mine.txt").read_text() == "keep me"


def test_tawe_map_says_the_file_it_writes(tmp_path, capsys):
    assert main(["tawe-map", "--points", "5", "--out", str(tmp_path / "tawe")]) == 0
    assert f"wrote {tmp_path / 'tawe.png'}" in capsys.readouterr().out
    assert (tmp_path / "tawe.png").exists()


def test_plant_demo_feeds_every_input(tmp_path, capsys):
    assert main(["plant-demo", "--out", str(tmp_path)]) == 0
    assert "missing input" not in capsys.readouterr().out
