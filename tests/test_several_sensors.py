"""Logs of several sensors of one state (issue 27): the format, its round trips and its refusals."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from asami_prob.log import Log, LogFormatError, parse_column_mapping, read_log
from asami_prob.screening import screen_events

NAN = np.nan


def two_sensor_log(n: int = 40, seed: int = 3) -> Log:
    """A camera at every event and an IR ranger at every third, at times of their own (rates differ)."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.03, 0.07, n))
    camera = np.round(40 + 5 * np.sin(t))
    camera[rng.uniform(size=n) < 0.2] = NAN  # some rows the camera did not read
    ir = np.where(np.arange(n) % 3 == 0, 600 + 10 * np.cos(t), NAN)
    command = np.where(np.arange(n) % 10 == 0, 100.0, NAN)
    return Log(t=t, command=command, sensors={"camera": camera, "ir": ir}, state=np.sin(t))


def same(a: Log, b: Log) -> None:
    assert a.sensor_names == b.sensor_names
    for name in ("t", "command", "observation", "state"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for name in a.sensor_names:
        np.testing.assert_array_equal(a.readings[name], b.readings[name])


def test_a_log_knows_its_sensors_and_counts_every_reading():
    log = two_sensor_log()
    assert log.sensor_names == ("camera", "ir")
    counts = {name: int(np.count_nonzero(~np.isnan(v))) for name, v in log.readings.items()}
    assert log.n_observations == counts["camera"] + counts["ir"]
    np.testing.assert_array_equal(log.observation, log.readings["camera"])  # events(): the first sensor
    assert counts["ir"] < counts["camera"]  # the rates differ


def test_a_one_sensor_log_is_unchanged():
    log = Log(t=[0.0, 0.1], command=[1.0, NAN], observation=[3.0, 4.0])
    assert log.sensor_names == ("observation",) and log.sensors is None
    assert log.to_dataframe().columns.tolist() == ["t", "command", "observation"]


def test_csv_round_trip_bit_for_bit(tmp_path):
    log = two_sensor_log()
    log.to_csv(tmp_path / "log.csv")
    assert (tmp_path / "log.csv").read_text().splitlines()[0] == "t,command,camera,ir,state"
    same(read_log(tmp_path / "log.csv"), log)


def test_round_trip_with_the_file_names_and_the_command_line_form(tmp_path):
    log = two_sensor_log()
    names = {"t": "time", "command": "pwm", "observations": {"camera": "cam_px", "ir": "ir_mv"}}
    log.to_csv(tmp_path / "log.csv", columns=names)
    same(read_log(tmp_path / "log.csv", columns={**names, "state": "state"}), log)
    mapping = parse_column_mapping("t=time,command=pwm,observations.camera=cam_px,observations.ir=ir_mv,state=state")
    assert mapping["observations"] == {"camera": "cam_px", "ir": "ir_mv"}
    same(read_log(tmp_path / "log.csv", columns=mapping), log)


def test_a_mapping_may_read_one_sensor_of_several(tmp_path):
    log = two_sensor_log()
    log.to_csv(tmp_path / "log.csv")
    ir = read_log(tmp_path / "log.csv", columns={"t": "t", "command": "command", "observations": {"ir": "IR"}})
    assert ir.sensor_names == ("ir",)
    np.testing.assert_array_equal(ir.observation, log.readings["ir"])


def test_dataframe_and_pickle_round_trips():
    log = two_sensor_log()
    same(Log.from_dataframe(log.to_dataframe()), log)
    same(pickle.loads(pickle.dumps(log)), log)


def test_sensor_events_carry_which_sensor_read():
    log = Log(t=[0.0, 0.05, 0.08, 0.1], command=[1.0, NAN, 2.0, NAN],
              sensors={"camera": [30.0, 31.0, NAN, NAN], "ir": [NAN, 600.0, 601.0, NAN]})
    events = log.sensor_events()
    assert events.names == ("camera", "ir")
    np.testing.assert_array_equal(events.t, [0.0, 0.05, 0.05, 0.08, 0.1])
    np.testing.assert_array_equal(events.sensor, [0, 0, 1, 1, -1])
    np.testing.assert_array_equal(events.observation, [30.0, 31.0, 600.0, 601.0, NAN])
    np.testing.assert_array_equal(events.command, [1.0, NAN, NAN, 2.0, NAN])  # once, on the event's first row
    np.testing.assert_array_equal(events.of("ir").observation, [NAN, NAN, 600.0, 601.0, NAN])


def test_sensor_events_keep_every_reading_of_a_random_log():
    log = two_sensor_log(200, seed=11)
    events = log.sensor_events()
    for k, name in enumerate(log.sensor_names):
        values = log.readings[name]
        np.testing.assert_array_equal(events.observation[events.sensor == k], values[~np.isnan(values)])
    np.testing.assert_array_equal(events.command[~np.isnan(events.command)], log.command[~np.isnan(log.command)])
    assert np.all(np.diff(events.t) >= 0)


def test_screening_reads_each_sensor_of_a_two_sensor_log():
    log = two_sensor_log()
    for name in log.sensor_names:
        screened, report = screen_events(log.sensor_events().of(name))
        assert report.n_events == len(log.sensor_events().t)
    screened, report = screen_events(log.events())  # the first sensor's, as before
    assert report.n_events == len(log)


@pytest.mark.parametrize(
    "text, message",
    [
        ("t,command,camera,camera\n0,1,2,3\n", "duplicated"),
        ("t,command,camera,Camera\n0,1,2,3\n", "duplicated"),
        ("t,command,observation,ir\n0,1,2,3\n", r"unknown column\(s\) \['ir'\]"),  # one sensor or named ones
        ("t,command,2cam\n0,1,2\n", "unknown column"),  # not a sensor name
        ("t,command,camera,ir\n0,1,2,\n0.1,,3,\n", "the sensor 'ir' has no reading at all"),
        ("t,command,camera,ir\n0,1,2,x\n", "non-numeric ir cell 'x'"),
        ("t,command,camera,ir\n0,1,2,3\n0.1,,3\n", "expected 4 cells"),
        ("command,camera,ir\n1,2,3\n", "unknown column|missing column"),
    ],
)
def test_bad_two_sensor_files_are_refused(tmp_path, text, message):
    path = tmp_path / "log.csv"
    path.write_text(text)
    with pytest.raises(LogFormatError, match=message):
        read_log(path)


@pytest.mark.parametrize(
    "columns, error, message",
    [
        ({"t": "t", "command": "c", "observation": "a", "observations": {"ir": "b"}}, LogFormatError, "give one"),
        ({"t": "t", "command": "c", "observations": {}}, TypeError, "non-empty mapping"),
        ({"t": "t", "command": "c", "observations": "a"}, TypeError, "non-empty mapping"),
        ({"t": "t", "command": "c", "observations": {"state": "a"}}, LogFormatError, "sensor name"),
        ({"t": "t", "command": "c", "observations": {"ir": "a", "IR": "b"}}, LogFormatError, "ignoring case"),
        ({"t": "t", "command": "c", "observations": {"ir": "a", "cam": "a"}}, LogFormatError, "maps both"),
        ({"t": "t", "command": "c", "observations": {"ir": "zz"}}, LogFormatError, r"\['zz'\] named in columns="),
        ({"t": "t", "command": "c"}, LogFormatError, "does not name"),
    ],
)
def test_bad_mappings_of_sensors_are_refused(tmp_path, columns, error, message):
    path = tmp_path / "log.csv"
    path.write_text("t,c,a,b\n0,1,2,3\n")
    with pytest.raises(error, match=message):
        read_log(path, columns=columns)


def test_bad_logs_from_arrays_are_refused():
    with pytest.raises(LogFormatError, match="not both"):
        Log(t=[0.0], command=[1.0], observation=[2.0], sensors={"ir": [3.0]})
    with pytest.raises(LogFormatError, match="needs observation"):
        Log(t=[0.0], command=[1.0])
    with pytest.raises(LogFormatError, match="ir has 2 entries"):
        Log(t=[0.0], command=[1.0], sensors={"camera": [2.0], "ir": [3.0, 4.0]})
    with pytest.raises(LogFormatError, match="ir is infinite"):
        Log(t=[0.0], command=[1.0], sensors={"camera": [2.0], "ir": [np.inf]})
    with pytest.raises(LogFormatError, match="sensor name"):
        Log(t=[0.0], command=[1.0], sensors={"t": [2.0]})
    with pytest.raises(ValueError, match="sensor"):
        parse_column_mapping("observations.=a")


# ---- the two-sensor Aibo and faults of one sensor ------------------------------------------
def test_the_two_sensor_aibo_reads_its_ir_only_in_range_and_on_its_own_clock():
    from asami_prob.sims import TwoSensorAibo

    domain = TwoSensorAibo()
    log = domain.simulate(60.0, seed=4)
    assert log.sensor_names == ("camera", "ir")
    ir, camera = log.readings["ir"], log.readings["camera"]
    seen = ~np.isnan(ir)
    assert seen.sum() > 50 and np.all(log.state[seen] <= domain.ir_range[1])
    assert np.count_nonzero(seen & ~np.isnan(camera)) < 0.05 * seen.sum()  # mostly between the frames
    # the readings follow the response: within 5 sigma of V(d) (+ half a step), 5 sigma a 6e-7 chance each
    residual = ir[seen] - domain.ir_voltage(log.state[seen])
    assert np.all(np.abs(residual) <= 5 * domain.ir_noise + domain.ir_step / 2)
    same = domain.simulate(60.0, seed=4, engine="python")
    for name in log.sensor_names:
        np.testing.assert_array_equal(same.readings[name], log.readings[name])


def test_a_fault_damages_the_named_sensor_only():
    from asami_prob.sims import TwoSensorAibo
    from asami_prob.sims.faults import FAULTS, dead_sensor

    log = TwoSensorAibo().simulate(40.0, seed=2)
    dead = dead_sensor(log, 0, start=(0.5, 0.5), sensor="camera")
    t_dead = log.t[0] + 0.5 * log.duration
    assert np.all(np.isnan(dead.readings["camera"][dead.t >= t_dead]))
    ir = log.readings["ir"]
    np.testing.assert_array_equal(dead.readings["ir"][~np.isnan(dead.readings["ir"])], ir[~np.isnan(ir)])
    np.testing.assert_array_equal(dead.command[~np.isnan(dead.command)], log.command[~np.isnan(log.command)])
    noisy = FAULTS["5 % outliers"](log, 1, sensor="ir")
    np.testing.assert_array_equal(noisy.readings["camera"], log.readings["camera"])
    assert np.count_nonzero(noisy.readings["ir"] != ir) > 0
    with pytest.raises(ValueError, match="name the faulty one with sensor="):
        dead_sensor(log, 0)
    with pytest.raises(ValueError, match="cannot be applied to one sensor"):
        FAULTS["clock jitter + repeats"](log, 1, sensor="ir")
    with pytest.raises(ValueError, match="not one of the log's sensors"):
        dead_sensor(log, 0, sensor="sonar")


# ---- the Kalman filter of several sensors ---------------------------------------------------
def test_kalman_asami_with_sensors_builds_the_filter_of_several_and_sensor_stays_as_it_was():
    from asami_prob.estimators import KalmanASAMI
    from asami_prob.estimators.several import SeveralSensorKalman
    from asami_prob.models import Polynomial

    several = KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(3)}, action=Polynomial(4))
    assert isinstance(several, SeveralSensorKalman)
    assert several.get_params()["sensors"]["ir"] == Polynomial(3)
    one = KalmanASAMI(Polynomial(3), Polynomial(4))
    assert type(one) is KalmanASAMI and one.sensor == Polynomial(3)


def test_one_sensor_through_the_several_path_is_the_one_sensor_filter():
    """With one sensor the routing adds nothing: the same steps on the same state, so the same models."""
    from asami_prob.estimators import KalmanASAMI
    from asami_prob.models import Polynomial
    from asami_prob.sims import Aibo

    log = Aibo().simulate(40.0, seed=5)
    one = KalmanASAMI(Polynomial(3), Polynomial(4), engine="python").fit(log)
    several = KalmanASAMI(sensors={"observation": Polynomial(3)}, action=Polynomial(4)).fit(log)
    for mine, theirs in ((several.sensor_model, one.sensor_model), (several.action_model, one.action_model)):
        np.testing.assert_allclose(mine.coefficients, theirs.coefficients, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(mine.covariance, theirs.covariance, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(several.history_.state, one.history.state, rtol=1e-9, atol=1e-12)


def test_two_sensors_learn_both_models_and_go_on_when_the_camera_dies():
    from asami_prob.estimators import KalmanASAMI
    from asami_prob.evaluation import action_error, sensor_error
    from asami_prob.models import Polynomial
    from asami_prob.sims import TwoSensorAibo
    from asami_prob.sims.faults import dead_sensor

    domain = TwoSensorAibo()
    truths = domain.ground_truths()
    log = domain.simulate(90.0, seed=7)
    make = lambda: KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(3)}, action=Polynomial(4))  # noqa: E731
    kf = make().fit(log)
    assert set(kf.sensor_models) == {"camera", "ir"}
    with pytest.raises(AttributeError, match="sensor_models"):
        kf.sensor_model
    # the success thresholds of asami_prob.evaluation: 10 % of each truth's range
    for name in ("camera", "ir"):
        assert sensor_error(kf.sensor_models[name], truths[name])[0] < 0.1 * truths[name].state_range
    assert action_error(kf.action_model, truths["camera"])[0] < 0.1 * truths["camera"].velocity_range
    h = kf.history_
    assert h.sensor.size == log.n_observations and set(np.unique(h.sensor)) == {0, 1}
    dead = make().fit(dead_sensor(log, 0, start=(0.5, 0.5), sensor="camera"))
    late = dead.history_.t >= 0.5 * log.duration
    assert late.any() and np.all(dead.history_.sensor[late] == 1)  # the IR alone reads on
    assert sensor_error(dead.sensor_models["ir"], truths["ir"])[0] < 0.1 * truths["ir"].state_range


def test_the_filter_of_several_sensors_refuses_what_it_cannot_place():
    from asami_prob.estimators import KalmanASAMI
    from asami_prob.models import Polynomial
    from asami_prob.sims import TwoSensorAibo

    make = lambda sensors: KalmanASAMI(sensors=sensors, action=Polynomial(4))  # noqa: E731
    log = TwoSensorAibo().simulate(10.0, seed=1)
    with pytest.raises(ValueError, match=r"no sensor\(s\) \['sonar'\]"):
        make({"camera": Polynomial(3), "sonar": Polynomial(3)}).fit(log)
    with pytest.raises(TypeError, match="non-empty mapping"):
        make({}).fit(log)
    kf = make({"camera": Polynomial(3, (10.0, 90.0)), "ir": Polynomial(3, (400.0, 800.0))})
    kf.reset(command_domain=(-300.0, 300.0))
    with pytest.raises(ValueError, match="name the sensor"):
        kf.on_observation(0.0, 30.0)
    with pytest.raises(ValueError, match="no sensor 'sonar'"):
        kf.on_observation(0.0, 30.0, sensor="sonar")
    kf.on_command(0.0, 100.0)
    kf.on_observation(0.05, 30.0, sensor="camera")
    with pytest.raises(ValueError, match="time goes backwards"):
        kf.on_observation(0.01, 600.0, sensor="ir")


def test_the_compiled_and_readable_engines_give_the_same_models_to_the_bit():
    from asami_prob.estimators import KalmanASAMI
    from asami_prob.models import Polynomial
    from asami_prob.sims import TwoSensorAibo

    log = TwoSensorAibo().simulate(30.0, seed=3)
    fits = [KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(2)}, action=Polynomial(4),
                        engine=engine).fit(log) for engine in ("python", "compiled")]
    for name in ("camera", "ir"):
        np.testing.assert_array_equal(fits[0].sensor_models[name].coefficients, fits[1].sensor_models[name].coefficients)
        np.testing.assert_array_equal(fits[0].sensor_models[name].covariance, fits[1].sensor_models[name].covariance)
    np.testing.assert_array_equal(fits[0].action_model.coefficients, fits[1].action_model.coefficients)
    np.testing.assert_array_equal(fits[0].history_.state, fits[1].history_.state)
    with pytest.raises(ValueError, match="engine must be one of"):
        KalmanASAMI(sensors={"camera": Polynomial(3)}, action=Polynomial(4), engine="gpu").fit(log)


def test_the_filter_of_several_sensors_pickles_and_clones():
    from asami_prob.estimators import KalmanASAMI, clone
    from asami_prob.models import Polynomial
    from asami_prob.sims import TwoSensorAibo

    log = TwoSensorAibo().simulate(20.0, seed=6)
    # screening=False: a FitReport does not pickle (its read-only mappings), for KalmanASAMI(sensor, ..) too
    kf = KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(2)}, action=Polynomial(4)).fit(
        log, screening=False)
    back = pickle.loads(pickle.dumps(kf))
    np.testing.assert_array_equal(back.sensor_models["ir"].coefficients, kf.sensor_models["ir"].coefficients)
    back.on_command(float(log.t[-1]) + 0.1, 100.0)  # goes on streaming
    back.on_observation(float(log.t[-1]) + 0.2, 40.0, sensor="camera")
    again = clone(kf).fit(log)
    np.testing.assert_array_equal(again.action_model.coefficients, kf.action_model.coefficients)


def test_each_sensor_may_take_its_own_switch_ratio():
    """A mapping gives some sensors their own switch ratio (the rest 1.0); a number is every sensor's."""
    from asami_prob.estimators import KalmanASAMI
    from asami_prob.models import Polynomial
    from asami_prob.sims import TwoSensorAibo

    log = TwoSensorAibo().simulate(30.0, seed=3)
    make = lambda ratio: KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(2)},  # noqa: E731
                                     action=Polynomial(4), switch_ratio=ratio).fit(log)
    plain, named = make(1.0), make({"camera": 1.0})
    np.testing.assert_array_equal(plain.history_.state, named.history_.state)  # the same run, bit for bit
    early = make({"ir": 1e6})  # the IR switches to its reading measurement as soon as its noise is tuned
    ir = early.history_.sensor == 1
    assert np.any(early.history_.reading_update[ir]) and not np.any(plain.history_.reading_update[ir])
    camera = early.history_.sensor == 0  # the camera's own ratio is unchanged: it stays on the pseudo-measurement
    assert not np.any(early.history_.reading_update[camera]) and not np.any(plain.history_.reading_update[camera])
    with pytest.raises(ValueError, match=r"names no sensor\(s\) \['sonar'\]"):
        make({"sonar": 2.0})
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(ValueError, match="switch_ratio for 'ir'"):
            make({"ir": bad})


def test_plot_diagnosis_refuses_several_sensors_with_what_to_do():
    import matplotlib

    matplotlib.use("Agg")
    from asami_prob.estimators import KalmanASAMI
    from asami_prob.models import Polynomial
    from asami_prob.plotting import plot_diagnosis
    from asami_prob.sims import TwoSensorAibo

    log = TwoSensorAibo().simulate(20.0, seed=3)
    kf = KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(2)}, action=Polynomial(4)).fit(log)
    with pytest.raises(TypeError, match=r"sensors \['camera', 'ir'\]: diagnose it"):
        plot_diagnosis(kf, log)
