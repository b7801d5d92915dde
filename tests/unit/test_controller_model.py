"""The controller's nominal model: dynamics against wrist_model and the Exudyn plant,
analytical Jacobians against finite differences, Euler and ZOH discretisation."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu import ControllerSettings, NominalWristModel
from controller_fmu.nominal_model import nominal_model_from_settings
from wrist_model.hand import HAND_PRESETS, hand_preset

H = 0.005
LINEARISATION_RELATIVE_TOLERANCE = 1e-6   # relative, against central differences
ONE_STEP_TOLERANCE = 1e-6                 # rad, against one 5 ms step of the Exudyn plant


def random_points(seed, n=8):
    rng = np.random.default_rng(seed)
    lower, upper = ControllerSettings().state_bounds   # the range of motion
    x = np.column_stack([rng.uniform(lower[0], upper[0], n), rng.uniform(lower[1], upper[1], n),
                         rng.uniform(-4.0, 4.0, (n, 2))])
    return x, rng.uniform(-3.0, 3.0, (n, 2)), rng.uniform(-0.5, 0.5, (n, 2))


@pytest.mark.parametrize("preset", HAND_PRESETS)
def test_mass_matrix_and_gravity_equal_wrist_model(preset):
    gravity = (1.5, -2.0, -9.0)
    hand = hand_preset(preset, "serial").scaled(1.3)
    model = NominalWristModel(hand, gravity=gravity)
    for x in random_points(1)[0]:
        assert_allclose(model.mass_matrix(x[:2]), hand.mass_matrix(x[:2]), rtol=1e-12, atol=1e-15)
        assert_allclose(model.gravity_torque(x[:2]), hand.gravity_torque(x[:2], gravity),
                        rtol=1e-12, atol=1e-15)


def test_dynamics_conserve_energy_without_damping():
    """A check of the Coriolis term independent of the Jacobians: with zero damping and
    torque, RK4 of the nominal dynamics keeps the hand's energy (wrist_model) constant."""
    hand = hand_preset("cad", "serial")
    model = NominalWristModel(hand, damping=(0.0, 0.0))
    x = np.array([0.1, -0.3, 3.0, -2.0])
    energy0 = hand.energy(x[:2], x[2:])
    x = rk4(model, x, np.zeros(2), 0.5, 2000)
    assert abs(hand.energy(x[:2], x[2:]) - energy0) < 1e-9 * max(1.0, abs(energy0))


@pytest.mark.parametrize("preset", HAND_PRESETS)
def test_linearisation_matches_central_differences(preset):
    model = NominalWristModel(hand_preset(preset, "serial"), damping=(0.1, 0.2), gravity=(0.5, 1.0, -9.80665))
    eps = 1e-6
    xs, us, tremors = random_points(2)
    for x, u, tremor in zip(xs, us, tremors):
        lin = model.linearize(x, u, tremor)
        z = np.concatenate([x, u])
        numeric = np.empty((4, 6))
        for i in range(6):
            dz = np.zeros(6)
            dz[i] = eps
            plus, minus = z + dz, z - dz
            numeric[:, i] = (model.dynamics(plus[:4], plus[4:], tremor)
                             - model.dynamics(minus[:4], minus[4:], tremor)) / (2 * eps)
        analytic = np.hstack([lin.A, lin.B])
        relative = np.abs(analytic - numeric).max() / np.abs(analytic).max()
        assert relative < LINEARISATION_RELATIVE_TOLERANCE
        # the affine term reproduces f at the linearisation point
        assert_allclose(lin.A @ x + lin.B @ (u + tremor) + lin.K, model.dynamics(x, u, tremor),
                        rtol=1e-12, atol=1e-10)


def test_euler_discretisation_is_eq_3_9b():
    model = nominal_model_from_settings(ControllerSettings())
    x, u = np.array([0.1, -0.4, 0.5, 1.5]), np.array([0.2, -0.1])
    lin = model.linearize(x, u)
    euler = model.discretize(x, u, H, "euler")
    assert_allclose(euler.A, np.eye(4) + lin.A * H, rtol=1e-14)
    assert_allclose(euler.B, lin.B * H, rtol=1e-14)
    assert_allclose(euler.K, lin.K * H, rtol=1e-14)


def test_zoh_discretisation_is_exact_for_the_linearised_model():
    model = nominal_model_from_settings(ControllerSettings())
    x, u = np.array([0.1, -0.4, 0.5, 1.5]), np.array([0.2, -0.1])
    lin = model.linearize(x, u)
    zoh = model.discretize(x, u, H, "zoh")
    y, steps = x.copy(), 500  # RK4 of the affine ODE, error ~ (h/500)^4
    dt = H / steps
    rhs = lambda y: lin.A @ y + lin.B @ u + lin.K  # noqa: E731
    for _ in range(steps):
        k1 = rhs(y); k2 = rhs(y + dt / 2 * k1); k3 = rhs(y + dt / 2 * k2); k4 = rhs(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert_allclose(zoh.A @ x + zoh.B @ u + zoh.K, y, rtol=0, atol=1e-13)


def test_unknown_discretisation_is_rejected():
    model = nominal_model_from_settings(ControllerSettings())
    with pytest.raises(ValueError, match="discretisation must be one of 'euler', 'zoh', got 'rk4'"):
        model.discretize(np.zeros(4), np.zeros(2), H, "rk4")


def rk4(model, x, u, h, steps, tremor=(0.0, 0.0)):
    dt = h / steps
    for _ in range(steps):
        k1 = model.dynamics(x, u, tremor)
        k2 = model.dynamics(x + dt / 2 * k1, u, tremor)
        k3 = model.dynamics(x + dt / 2 * k2, u, tremor)
        k4 = model.dynamics(x + dt * k3, u, tremor)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.mark.parametrize("kinematics", ["split", "serial"])
@pytest.mark.parametrize("preset", ["cad", "mannequin", "p95_male"])
def test_one_predicted_step_matches_the_plant(preset, kinematics):
    """The nominal dynamics, integrated as the plant does (RK4 at 1 ms), predict one 5 ms
    plant step within 1e-6 rad (measured: about 1e-15 rad on the serial wrist;
    the split wrist's plant, generalized-alpha here at 0.1 ms, holds its Euler-rate damping
    at the step's predicted midpoint configuration: 1e-6 rad, 1e-3 rad/s at these
    accelerations of up to 2000 rad/s^2). The linearised
    prediction is not held to that bound: it misses the bilinear term u dM^-1/dq dq, up to
    1e-4 rad over 5 ms for 3 N*m on the light mannequin."""
    from plant_exudyn import PlantSettings, WristPlantSimulator

    model = nominal_model_from_settings(ControllerSettings(nominal_preset=preset,
                                                           nominal_wrist_kinematics=kinematics))
    xs, us, tremors = random_points(3, n=4)
    for x, u, tremor in zip(xs, us, tremors):
        x = np.clip(x, [-0.7, -1.2, -1.0, -1.0], [0.4, 1.2, 1.0, 1.0])
        plant = WristPlantSimulator(PlantSettings(hand_preset=preset, wrist_kinematics=kinematics,
                                                  q0_rud=x[0], q0_fe=x[1], dq0_rud=x[2], dq0_fe=x[3],
                                                  exo_internal_step=1e-4))
        measured = plant.make_step(plant.time + H, u, tremor)
        predicted = rk4(model, x, u, H, 5, tremor)
        serial = kinematics == "serial"
        assert np.abs(predicted[:2] - measured[:2]).max() < (ONE_STEP_TOLERANCE if serial else 3e-6)
        assert_allclose(predicted[2:], measured[2:], rtol=0, atol=1e-6 if serial else 2e-3)
