"""The facade's per-step paths (``cosim_common.fmi_facade``) against the PD law and the gain
they wrap, called in-process: the set path that keeps the names of a repeated reference list
follows a master that changes its list, the Real get that keeps a getter per reference list
returns what each list names, and the Integer and Boolean gets name a bad reference as the
checked path does."""
import math

import pytest

from cosim_common.contract import STATE_NAMES
from tests.cosim_test_fmus import facades   # (module access: pytest would try to collect Test* classes)


def stepping(facade_class):
    facade = facade_class(instance_name="fast-paths", resources=None)
    messages = []
    facade.log = lambda message, *args, **kwargs: messages.append(message)
    facade.setup_experiment(0.0, None, None)
    facade.enter_initialization_mode()
    facade.exit_initialization_mode()
    refs = {v.name: vr for vr, v in facade.vars.items()}
    return facade, refs, messages


def test_set_real_follows_a_master_that_changes_its_reference_list():
    facade, refs, messages = stepping(facades.TestPdControllerFacade)
    law = facades.PdLaw()
    state = dict.fromkeys(STATE_NAMES, 0.0)
    batches = [{"q_rud": 0.1, "q_fe": -0.2}, {"dq_rud": 0.5}, {"q_rud": 0.3, "q_fe": 0.05},
               {"q_fe": 0.4, "q_rud": -0.1}, {"dq_fe": -1.0, "dq_rud": 0.0}]
    for k, batch in enumerate(batches * 2):
        facade.set_real([refs[n] for n in batch], list(batch.values()))
        state.update(batch)
        tau = facade.get_real([refs["tau_exo_rud"], refs["tau_exo_fe"]])
        assert tau == pytest.approx(law.make_step(0.0, [state[n] for n in STATE_NAMES]), rel=0, abs=1e-15)
        assert facade.do_step(k * 0.005, 0.005)
    assert not messages
    # an output among the references takes the checked path, which names it; the names kept
    # for the last list are not disturbed
    facade.set_real([refs["q_rud"], refs["tau_exo_rud"]], [0.2, 1.0])
    assert any("tau_exo_rud is an output" in m for m in messages)
    facade.set_real([refs["dq_fe"], refs["dq_rud"]], [0.25, 0.5])
    assert (facade.values["q_rud"], facade.values["dq_fe"], facade.values["dq_rud"]) == (0.2, 0.25, 0.5)


def test_integer_and_boolean_gets_return_the_values_and_name_a_bad_reference():
    facade, refs, messages = stepping(facades.TestGainFacade)
    facade.set_real([refs["u"]], [-2.0])
    assert facade.get_boolean([refs["negative"]]) == [True]
    assert facade.do_step(0.0, 0.005) and facade.do_step(0.005, 0.005)
    assert facade.get_integer([refs["steps"]]) == [2]
    assert not messages
    assert facade.get_integer([refs["steps"], refs["y"]]) == [2, 0]   # y is a Real: placeholder
    assert any("y (value reference" in m and "not a Integer" in m for m in messages)
    assert facade.get_boolean([refs["negative"], 12345]) == [True, False]
    assert any("value reference 12345 does not exist" in m for m in messages)
    assert math.isfinite(facade.get_real([refs["y"]])[0])


def test_real_gets_follow_any_reference_list_and_name_a_bad_reference():
    facade, refs, messages = stepping(facades.TestPdControllerFacade)
    facade.set_real([refs["q_rud"], refs["q_fe"]], [0.1, -0.2])
    names = ["tau_exo_rud", "tau_exo_fe", "q_rud"]
    lists = [names, names[1:], names[:1], [], names[::-1], names * 2] * 2   # repeated: the kept getters
    for chosen in lists:
        assert facade.get_real([refs[n] for n in chosen]) == [facade.values[n] for n in chosen]
    assert not messages
    assert facade.get_real([refs["q_rud"], 12345])[0] == 0.1   # a bad reference: NaN in its place, named
    assert any("value reference 12345 does not exist" in m for m in messages)
