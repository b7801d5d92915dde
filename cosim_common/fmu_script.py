"""The class a PythonFMU script hands to PythonFMU's binary, made once per process.

PythonFMU 0.7's binary (``findClass`` in its PySlaveInstance.cpp) executes the FMU's script
again at every fmi2Instantiate, in the module's namespace with fresh locals, and then

* lists the method resolution order of every class bound in those locals into a Python
  list and never releases it, so each class the script defines anew stays alive for the
  life of the process (about 5 KiB each, plus a repr string per base class);
* releases one reference to the module's namespace dict that it never took.

A script therefore binds, at each execution, the class it bound the first time
(``fmu_class``), and this module takes one reference to the namespace per execution, which
balances the release (without it the namespace is freed after a few instances and the host
crashes).
"""
from __future__ import annotations

# one entry per execution of a script: the references PythonFMU's binary gives back
_NAMESPACES: list[dict] = []


def fmu_class(namespace: dict, facade: type, name: str) -> type:
    """The FMU class ``name``: a subclass of ``facade`` (its real implementation) with no
    body, made at the script's first execution and returned again at every later one.

    Parameters
    ----------
    namespace : dict
        The script's ``globals()``.
    facade : type
        The facade class (a ``CosimFacade`` subclass, or ``unavailable_facade``'s class).
    name : str
        The FMU's model identifier, the name the script binds the class to.
    """
    _NAMESPACES.append(namespace)
    existing = namespace.get(name)
    if isinstance(existing, type) and existing.__bases__ == (facade,):
        return existing
    return type(name, (facade,), {"__module__": namespace["__name__"],
                                  "__doc__": f"{name}.fmu (see {facade.__module__}.{facade.__qualname__})."})
