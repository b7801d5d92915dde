"""The controller's TAWE model (controller_fmu.tawe_model): the Chebyshev surrogate against
the exact reduced model, its analytic Jacobians, the TAWE settings, and the MPC driving the
closed-chain plant through the actuators."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu import ControllerSettings, MpcCore
from controller_fmu.nominal_model import nominal_model_from_settings
from controller_fmu.tawe_model import TaweNominalModel
from plant_exudyn import PlantSettings, WristPlantSimulator
from wrist_model import hand_preset
from wrist_model.tawe import assemble

H = 0.005
# accelerations, relative to their largest component; measured over 150 random states in the
# range of motion: median 8e-7, 95 % below 2e-5, max 3.5e-4 near full extension with radial
# deviation (the linkage's nearest singularity); max 3.4e-5 where |q_fe| <= 1 rad
SURROGATE_RELATIVE_TOLERANCE = 1e-3
SURROGATE_MEDIAN_TOLERANCE = 1e-5
LINEARISATION_RELATIVE_TOLERANCE = 1e-6   # analytic Jacobians against central differences
ROM_LOWER, ROM_UPPER = (bound[:2] for bound in ControllerSettings().state_bounds)  # the thesis's range of motion


@pytest.fixture(scope="module")
def model():
    return nominal_model_from_settings(ControllerSettings(with_exoskeleton=True))


def random_states(seed, n):
    rng = np.random.default_rng(seed)
    return (np.column_stack([rng.uniform(ROM_LOWER, ROM_UPPER, (n, 2)), rng.uniform(-4.7, 4.7, (n, 2))]),
            rng.uniform(-5.0, 5.0, (n, 2)), rng.uniform(-0.5, 0.5, (n, 2)))


def test_settings_pick_the_tawe_model(model):
    assert isinstance(model, TaweNominalModel)
    assert ControllerSettings(with_exoskeleton=True, nominal_exo_damping=-1.0).validate() == [
        "nominal_exo_damping must be in [0, 10] N*m*s/rad, got -1.0"]
    problems = ControllerSettings(with_exoskeleton=True, tremor_model="bmflc_naive").validate()
    assert len(problems) == 1 and problems[0].startswith("tremor_model = 'bmflc_naive' needs with_exoskeleton = false")
    assert ControllerSettings(with_exoskeleton="yes").validate() != []


def test_surrogate_accelerations_match_the_exact_reduced_model(model):
    xs, us, taus = random_states(0, 30)
    errors = []
    for x, u, tau in zip(xs, us, taus):
        w = assemble(model.hand, x[:2])
        exact = model.exact.accelerations(x[:2], x[2:], w, tau, u)
        errors.append(np.abs(model.dynamics(x, u, tau)[2:] - exact).max() / np.abs(exact).max())
    assert max(errors) < SURROGATE_RELATIVE_TOLERANCE and np.median(errors) < SURROGATE_MEDIAN_TOLERANCE, \
        (max(errors), np.median(errors))


def test_linearisation_matches_central_differences(model):
    eps = 1e-6
    xs, us, taus = random_states(1, 6)
    for x, u, tau in zip(xs, us, taus):
        lin = model.linearize(x, u, tau)
        z = np.concatenate([x, u, tau])
        numeric = np.empty((4, 8))
        for i in range(8):
            plus, minus = z.copy(), z.copy()
            plus[i] += eps
            minus[i] -= eps
            numeric[:, i] = (model.dynamics(plus[:4], plus[4:6], plus[6:])
                             - model.dynamics(minus[:4], minus[4:6], minus[6:])) / (2 * eps)
        analytic = np.hstack([lin.A, lin.B, lin.E])
        assert np.abs(analytic - numeric).max() / np.abs(analytic).max() < LINEARISATION_RELATIVE_TOLERANCE
        assert_allclose(lin.A @ x + lin.B @ u + lin.E @ tau + lin.K, model.dynamics(x, u, tau),
                        rtol=1e-12, atol=1e-10)


def test_actuators_act_through_the_linkage(model):
    """B maps the actuator torques at w1, w2, E the wrist torques: B = E J_u^T, with J_u^T
    of the exact model (virtual work of the loop)."""
    q = np.array([0.2, -0.5])
    lin = model.linearize(np.array([*q, 0.0, 0.0]), np.zeros(2))
    _, _, J_uT = model.exact.reduced(q, np.zeros(2), assemble(model.hand, q))
    # E maps the tremor's body torques: E = M_r^-1 B, B = M_r^-1 J_u^T, so B = E B^-1 J_u^T
    B_wrist = model.hand.input_map(q)
    assert_allclose(lin.B, lin.E @ np.linalg.solve(B_wrist, J_uT), rtol=0, atol=1e-4 * np.abs(lin.B).max())
    assert np.abs(lin.B - lin.E).max() > 0.1 * np.abs(lin.E).max()   # not the forearm's map


def test_gravity_feedforward_holds_the_linkage(model):
    for q in ([0.0, 0.0], [0.3, -1.0], [-0.6, 1.2]):
        x = np.array([*q, 0.0, 0.0])
        acc = model.dynamics(x, -model.gravity_torque(q))[2:]
        free = model.dynamics(x, np.zeros(2))[2:]
        assert np.abs(acc).max() < 1e-4 * np.abs(free).max()


def test_velocity_terms_conserve_the_kinetic_energy():
    """With no gravity, damping or torque the surrogate's Christoffel terms keep
    1/2 q'^T M_r q' constant (a check of the Coriolis terms independent of the exact model;
    a coarse table suffices, the identity holds for any tabulated M_r)."""
    model = TaweNominalModel(hand_preset("cad", "serial"), damping=(0.0, 0.0, 0.0), gravity=(0.0, 0.0, 0.0),
                             exo_damping=0.0, points=5, edges_deg=((-52.0, 32.0), (-82.0, 77.0)))
    x = np.array([0.05, -0.1, 1.5, -2.0])
    energy = lambda x: 0.5 * x[2:] @ model.mass_matrix(x[:2]) @ x[2:]  # noqa: E731
    energy0, dt = energy(x), 1e-3
    for _ in range(200):
        k1 = model.dynamics(x, np.zeros(2))
        k2 = model.dynamics(x + dt / 2 * k1, np.zeros(2))
        k3 = model.dynamics(x + dt / 2 * k2, np.zeros(2))
        k4 = model.dynamics(x + dt * k3, np.zeros(2))
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(energy(x) - energy0) < 1e-9 * energy0


def hold_posture(controller, plant, steps, tremor=np.zeros(2), preview=None):
    x = plant.state
    for _ in range(steps):
        step = controller.make_step(plant.time, x, np.zeros((20, 4)), preview)
        assert not step.fallback_active
        lower, upper = controller.settings.torque_bounds
        assert np.all(step.u >= lower) and np.all(step.u <= upper)
        x = plant.make_step(plant.time + H, step.u, tremor)
    return x


def test_mpc_with_the_tawe_model_holds_the_closed_chain_plant():
    """MPC on the TAWE model, commands at w1/w2 of the Exudyn closed chain: from a
    displaced pose to the zero reference within 0.5 s, and a constant wrist torque (a
    tremor stand-in) is compensated when the preview carries it: the preview enters
    through E, the wrist-torque map, not through the actuator map B."""
    settings = ControllerSettings(with_exoskeleton=True, time_budget=10.0)
    plant_settings = PlantSettings(with_exoskeleton=True, q0_rud=0.1, q0_fe=0.2)
    x = hold_posture(MpcCore(settings), WristPlantSimulator(plant_settings), 100)
    assert np.abs(x[:2]).max() < 2e-4 and np.abs(x[2:]).max() < 1e-3
    disturbance = np.array([0.4, -0.3])
    blind = hold_posture(MpcCore(settings), WristPlantSimulator(plant_settings), 100, disturbance)
    informed = hold_posture(MpcCore(settings), WristPlantSimulator(plant_settings), 100, disturbance,
                            np.tile(disturbance, (20, 1)))
    assert np.abs(informed[:2]).max() < 0.1 * np.abs(blind[:2]).max()
